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
    modes = [C.MODE_IDLE, C.MODE_TAKEOFF, C.MODE_POSITION, C.MODE_ATTITUDE, C.MODE_LAND]
    assert len(set(modes)) == len(modes) and set(C.MODE_NAMES) == set(modes)


def test_the_compiled_kernels_export_the_same_numbers():
    K = pytest.importorskip("cext._kernels")
    for name in ("FLAG_SAT_YAW", "FLAG_SAT_RP", "FLAG_SAT_THRUST", "FLAG_ALLOC_REFUSE", "FLAG_TILT_LIMIT",
                 "FLAG_DISARMED", "FLAG_SATURATED"):
        assert getattr(K, name) == getattr(C, name), name
    assert (K.MODE_POSITION, K.MODE_ATTITUDE) == (C.SETPOINT_POSITION, C.SETPOINT_ATTITUDE)
