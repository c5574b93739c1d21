"""The build-free conventions agree with the C header the kernels are compiled from.

Oracle: ``cext/include/pfc.h`` itself, read as text (``#define PFC_FLAG_*`` and
``PFC_MODE_*``), and the compiled module's exports when it is built.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from prunefc import conventions as C

HEADER = Path(__file__).resolve().parents[2] / "cext" / "include" / "pfc.h"


def _defines(prefix: str) -> dict[str, int]:
    out = {}
    for name, value in re.findall(rf"#define\s+({prefix}\w+)\s+(0x[0-9A-Fa-f]+|\d+)u?\b", HEADER.read_text()):
        out[name[len(prefix):]] = int(value, 0)
    return out


def test_flag_bits_equal_the_header():
    flags = _defines("PFC_FLAG_")
    assert flags, "no PFC_FLAG_ in pfc.h"
    assert {f"FLAG_{k}": v for k, v in flags.items()} == {
        k: getattr(C, k) for k in dir(C) if k.startswith("FLAG_") and k != "FLAG_SATURATED"}
    assert C.FLAG_SATURATED == C.FLAG_SAT_YAW | C.FLAG_SAT_RP | C.FLAG_SAT_THRUST


def test_setpoint_kinds_equal_the_header():
    assert _defines("PFC_MODE_") == {"POSITION": C.SETPOINT_POSITION, "ATTITUDE": C.SETPOINT_ATTITUDE}


def test_flight_modes_are_distinct_and_named():
    modes = [C.MODE_IDLE, C.MODE_TAKEOFF, C.MODE_POSITION, C.MODE_ATTITUDE, C.MODE_LAND, C.MODE_OFFBOARD, C.MODE_RTL,
             C.MODE_MISSION]
    assert len(set(modes)) == len(modes) and set(C.MODE_NAMES) == set(modes)
    assert set(C.MODE_PX4) == set(modes) and set(C.MODE_COPTER) == set(modes)


def test_custom_modes_read_back_in_either_convention():
    """Every mode encodes in both conventions and decodes back (IDLE reads as POSITION, ArduCopter's
    GUIDED as OFFBOARD: one number each), and the two conventions never share a number."""
    px4 = {C.custom_mode_of(mode, C.TABLE_PX4) for mode in C.MODE_NAMES}
    copter = {C.custom_mode_of(mode, C.TABLE_COPTER) for mode in C.MODE_NAMES}
    assert not px4 & copter and min(px4) >= 1 << 16 and max(copter) < 1 << 16
    alias = {C.MODE_IDLE: C.MODE_POSITION}
    for mode in C.MODE_NAMES:
        assert C.mode_of_custom_mode(C.custom_mode_of(mode, C.TABLE_PX4)) == alias.get(mode, mode)
        want = alias.get(mode, C.MODE_OFFBOARD if mode == C.MODE_TAKEOFF else mode)
        assert C.mode_of_custom_mode(C.custom_mode_of(mode, C.TABLE_COPTER)) == want
    # PX4's px4_custom_mode.h and pymavlink's ArduCopter table, by name
    assert C.custom_mode_of(C.MODE_LAND, C.TABLE_PX4) == (4 << 16) | (6 << 24)
    assert C.custom_mode_of(C.MODE_OFFBOARD, C.TABLE_PX4) == 6 << 16
    from pymavlink import mavutil
    acm = mavutil.mode_mapping_acm
    assert [acm[C.custom_mode_of(mode, C.TABLE_COPTER)] for mode in (C.MODE_LAND, C.MODE_RTL, C.MODE_OFFBOARD,
                                                                   C.MODE_POSITION, C.MODE_ATTITUDE, C.MODE_MISSION)] \
        == ["LAND", "RTL", "GUIDED", "POSHOLD", "STABILIZE", "AUTO"]
    assert [mavutil.interpret_px4_mode(0, C.custom_mode_of(mode, C.TABLE_PX4))
            for mode in (C.MODE_LAND, C.MODE_RTL, C.MODE_OFFBOARD, C.MODE_POSITION, C.MODE_ATTITUDE,
                         C.MODE_MISSION, C.MODE_TAKEOFF)] \
        == ["LAND", "RTL", "OFFBOARD", "POSCTL", "STABILIZED", "MISSION", "TAKEOFF"]
    assert C.mode_of_custom_mode(12345) is None and C.mode_of_custom_mode(99 << 16) is None


def test_the_compiled_kernels_export_the_same_numbers():
    K = pytest.importorskip("cext._kernels")
    for name in ("FLAG_SAT_YAW", "FLAG_SAT_RP", "FLAG_SAT_THRUST", "FLAG_ALLOC_REFUSE", "FLAG_TILT_LIMIT",
                 "FLAG_DISARMED", "FLAG_SATURATED"):
        assert getattr(K, name) == getattr(C, name), name
    assert (K.MODE_POSITION, K.MODE_ATTITUDE) == (C.SETPOINT_POSITION, C.SETPOINT_ATTITUDE)
