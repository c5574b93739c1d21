"""Catalogue of bad commands and setpoints: every input the firmware accepts, each field made bad.

One table (``CASES``) lists, for every command (``COMMAND_LONG`` and, for the
same cases, ``COMMAND_INT``) and every setpoint message (``SET_POSITION_TARGET_LOCAL_NED``,
``SET_POSITION_TARGET_GLOBAL_INT``, ``SET_ATTITUDE_TARGET``, ``PRUNEFC_DEFORM_SETPOINT``, ``PARAM_SET``,
``SET_MODE``) and every mission protocol message (``MISSION_COUNT``, ``MISSION_ITEM_INT``, ``MISSION_ITEM``,
``MISSION_REQUEST_INT``, ``MISSION_REQUEST``, ``MISSION_CLEAR_ALL``, ``MISSION_SET_CURRENT``: bad seq, NaN and
infinite parameters, unknown commands and frames, impossible latitudes and longitudes, too many items), each field
set to NaN, +inf, -inf and out of its documented range, and the wrong-state
requests (arm while falling, takeoff while disarmed or flying, disarm or a
controller change in flight, setpoints beyond the geofence or during a landing
or a return, a mode the vehicle cannot enter now, a singular deformation).  Each case must get the ``MAV_RESULT`` of docs/mavlink.md's table
(commands), a ``STATUSTEXT`` naming the reason, and leave the vehicle's state
exactly as it was (a snapshot of armed/mode/landed state, home, targets, the
core's setpoint, arm commands, controller and every parameter value, and
the telemetry intervals, compared before and after).

The oracle is the documentation's result rule and ranges, not the code: each
row says what a user would expect.  The firmware runs in-process
(``support.bench.Bench``), so the ~240 cases take about two seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from support.bench import Bench, texts
from support.fakes import m

from firmware_py import vehicle as V
from prunefc.conventions import px4_custom_mode
from prunefc.geometry import MIN_SINGULAR_VALUE, min_singular_value, wrench_map_for

NAN, INF = math.nan, math.inf
BAD_FLOATS = (NAN, INF, -INF)
ACC, TMP, DEN, UNS = (m.MAV_RESULT_ACCEPTED, m.MAV_RESULT_TEMPORARILY_REJECTED, m.MAV_RESULT_DENIED,
                      m.MAV_RESULT_UNSUPPORTED)
POS_MASK = 0b0000100111111000      # position + yaw, ignore velocity/acceleration/yaw rate
VEL_MASK = 0b0000110111000111      # velocity only
ATT_MASK = 0b111                   # attitude + thrust, ignore body rates
STATES = ("no_state", "ground", "ground_armed", "airborne", "falling", "folded", "landing", "returning",
          "with_mission")


@dataclass
class Case:
    """One bad input: in ``state``, sending ``kind`` with ``args`` must give ``result`` and a text with ``words``."""

    name: str
    state: str
    kind: str                       # "cmd", "pos", "gpos", "att", "deform", "param", "mode", "mission"
    args: tuple
    result: int | None              # MAV_RESULT for commands and SET_MODE, MAV_MISSION_RESULT of the MISSION_ACK
                                    # for missions; None for setpoints/parameters (and mission inputs without ACK)
    words: tuple[str, ...] = field(default_factory=tuple)   # every one must appear in one STATUSTEXT
    long_only: bool = False         # COMMAND_INT reads the point from x, y, z in its frame: another case

    def __str__(self) -> str:
        return self.name


def _fmt(v) -> str:
    return {True: "nan"}.get(isinstance(v, float) and math.isnan(v), str(v))


def _command_cases() -> list[Case]:
    out: list[Case] = []

    def field_cases(cmd_name, cmd, state, base, index, values, result, words):
        for v in values:
            p = list(base)
            p[index] = v
            out.append(Case(f"{cmd_name}.p{index + 1}={_fmt(v)}", state, "cmd", (cmd, *p), result, words))

    arm = m.MAV_CMD_COMPONENT_ARM_DISARM
    field_cases("arm", arm, "ground", (1, 0), 0, (*BAD_FLOATS, 2.0, -1.0, 0.5), DEN, ("param1", "1 or 0"))
    tko = m.MAV_CMD_NAV_TAKEOFF
    base_tko = (0, 0, 0, NAN, 0, 0, 2.0)
    field_cases("takeoff", tko, "ground_armed", base_tko, 6, (INF, -INF), DEN, ("altitude", "not finite"))
    field_cases("takeoff", tko, "ground_armed", base_tko, 6, (0.1, 31.0, -5.0, 1e30), DEN, ("outside", "GF_ALT_MAX"))
    field_cases("takeoff", tko, "ground_armed", base_tko, 3, (INF, -INF), DEN, ("yaw", "not finite"))
    dfm = m.MAV_CMD_PRUNEFC_DEFORM
    base_dfm = (1, 0.2, 10.0)
    field_cases("deform", dfm, "ground", base_dfm, 0, (*BAD_FLOATS, 5.0, -1.0, 1.5), DEN, ("arm", "1..4"))
    field_cases("deform", dfm, "ground", base_dfm, 1, (INF, -INF), DEN, ("infinite",))
    field_cases("deform", dfm, "ground", base_dfm, 1, (0.1, 0.3, 1e30, -1e30), DEN, ("length", "outside"))
    field_cases("deform", dfm, "ground", base_dfm, 2, (INF, -INF), DEN, ("infinite",))
    field_cases("deform", dfm, "ground", base_dfm, 2, (60.0, -60.0, 1e30), DEN, ("fold", "outside"))
    field_cases("deform", dfm, "airborne", base_dfm, 1, (0.3,), DEN, ("length", "outside"))
    out.append(Case("deform.neither", "ground", "cmd", (dfm, 1, NAN, NAN), DEN, ("neither",)))
    ctl = m.MAV_CMD_PRUNEFC_SET_CONTROLLER
    field_cases("controller", ctl, "ground", (0, -1), 0, (*BAD_FLOATS, 3.0, 0.5, -1.0), DEN, ("is not 0",))
    # kernels NaN means "unchanged" (as -1): test_nan_means_unchanged_where_the_definitions_say_so
    field_cases("controller", ctl, "ground", (0, -1), 1, (INF, -INF, 2.0, 0.5), DEN, ("kernels",))
    req = m.MAV_CMD_REQUEST_MESSAGE
    field_cases("request", req, "ground", (30,), 0, (*BAD_FLOATS, -1.0, 1.5), DEN, ("request message", "bad id"))
    field_cases("request", req, "ground", (30,), 0, (99999.0, 1e30), DEN, ("not available",))
    itv = m.MAV_CMD_SET_MESSAGE_INTERVAL
    base_itv = (m.MAVLINK_MSG_ID_ATTITUDE, 20_000)
    field_cases("interval", itv, "ground", base_itv, 0, BAD_FLOATS, DEN, ("non-finite",))
    field_cases("interval", itv, "ground", base_itv, 0, (30.5, -30.0), DEN, ("not an integer",))
    field_cases("interval", itv, "ground", base_itv, 0, (99999.0,), DEN, ("not a stream",))
    field_cases("interval", itv, "ground", base_itv, 1, BAD_FLOATS, DEN, ("non-finite",))
    field_cases("interval", itv, "ground", base_itv, 1, (5000.0, 61e6, -5.0, 1e30), DEN, ("outside",))
    out.append(Case("unknown-command", "ground", "cmd", (31999,), UNS, ("31999", "unsupported")))
    home = m.MAV_CMD_DO_SET_HOME
    # param1 decides how the rest is read (1 here, 0 the given point), so it is required; the point's own rows
    # (NaN latitude, a point 100 km away...) are COMMAND_LONG-only: tests/firmware_py/test_home.py
    field_cases("set_home", home, "ground", (1,), 0, (*BAD_FLOATS, 2.0, 0.5), DEN, ("set home", "param1"))
    for mid in (395, 397):   # COMPONENT_INFORMATION, COMPONENT_METADATA: no metadata files here
        out.append(Case(f"request.component-metadata-{mid}", "ground", "cmd", (req, mid), UNS, (str(mid), "unsupported")))
    mode = m.MAV_CMD_DO_SET_MODE      # the bench talks on the API link: PX4 main / sub modes in param2 / param3
    base_mode = (1, 6, 0)             # CUSTOM_MODE_ENABLED, OFFBOARD
    for i in range(3):
        field_cases("set_mode", mode, "airborne", base_mode, i, BAD_FLOATS, DEN, ("set mode", "finite"))
    field_cases("set_mode", mode, "airborne", base_mode, 1, (1.5, -6.0), DEN, ("set mode", "not mode numbers"))
    field_cases("set_mode", mode, "airborne", base_mode, 0, (0.0, 128.0), DEN, ("CUSTOM_MODE_ENABLED",))
    field_cases("set_mode", mode, "airborne", base_mode, 1, (1.0, 5.0, 8.0, 99.0), DEN, ("PX4 mode", "unsupported"))
    field_cases("set_mode", mode, "airborne", (1, 4, 0), 2, (0.0, 7.0, 8.0, 99.0), DEN, ("PX4 mode", "unsupported"))
    rpos = m.MAV_CMD_DO_REPOSITION
    base_rpos = (-1, 1, 0, NAN, NAN, NAN, NAN)
    field_cases("reposition", rpos, "airborne", base_rpos, 1, (*BAD_FLOATS, -1.0, 0.5), DEN, ("reposition", "flags"))
    field_cases("reposition", rpos, "airborne", base_rpos, 3, (INF, -INF), DEN, ("reposition", "yaw"))
    rtl = m.MAV_CMD_NAV_RETURN_TO_LAUNCH
    mst = m.MAV_CMD_MISSION_START
    field_cases("mission_start", mst, "with_mission", (0, 0), 0, (INF, -INF, -1.0, 1.5), DEN,
                ("mission start refused", "no item number"))
    field_cases("mission_start", mst, "with_mission", (0, 0), 0, (2.0, 99.0), DEN, ("not in the mission",))
    out += [
        Case("mission_start.no-mission", "ground_armed", "cmd", (mst, NAN, 0), TMP, ("no mission",)),
        Case("mission_start.disarmed", "with_mission", "cmd", (mst, 0, 0), TMP, ("MISSION", "disarmed")),
        Case("set_mode.no-plant-state", "no_state", "cmd", (mode, *base_mode), TMP, ("no finite state",)),
        Case("set_mode.offboard.disarmed", "ground", "cmd", (mode, *base_mode), TMP, ("OFFBOARD", "disarmed")),
        Case("set_mode.land.disarmed", "ground", "cmd", (mode, 1, 4, 6), TMP, ("LAND", "disarmed")),
        Case("set_mode.mission", "airborne", "cmd", (mode, 1, 4, 4), TMP, ("MISSION", "no mission")),
        Case("set_mode.mission.ground", "ground_armed", "cmd", (mode, 1, 4, 4), TMP, ("no mission",)),
        Case("set_mode.attitude-without-stream", "airborne", "cmd", (mode, 1, 7, 0), TMP,
             ("ATTITUDE", "no attitude target stream")),
        Case("set_mode.rtl.ground", "ground_armed", "cmd", (mode, 1, 4, 5), TMP, ("RTL", "on the ground")),
        Case("set_mode.takeoff.airborne", "airborne", "cmd", (mode, 1, 4, 2), TMP, ("TAKEOFF", "already flying")),
        Case("rtl.disarmed", "ground", "cmd", (rtl,), TMP, ("return to launch refused", "disarmed")),
        Case("rtl.ground", "ground_armed", "cmd", (rtl,), TMP, ("return to launch refused", "on the ground")),
        # (COMMAND_INT: the bench's frame LOCAL_NED is no frame for a global point, DENIED before any state)
        Case("reposition.disarmed", "ground", "cmd", (rpos, *base_rpos), TMP, ("reposition refused", "disarmed"),
             long_only=True),
        Case("reposition.ground", "ground_armed", "cmd", (rpos, *base_rpos), TMP,
             ("reposition refused", "on the ground"), long_only=True),
    ]
    # wrong state
    out += [
        Case("arm.no-plant-state", "no_state", "cmd", (arm, 1), TMP, ("arm refused", "no state")),
        Case("arm.while-falling", "falling", "cmd", (arm, 1), TMP, ("arm refused", "not on the ground")),
        Case("takeoff.disarmed", "ground", "cmd", (tko, *base_tko), TMP, ("takeoff refused", "disarmed")),
        Case("takeoff.airborne", "airborne", "cmd", (tko, *base_tko), TMP, ("already flying",)),
        Case("takeoff.airborne-nan", "airborne", "cmd", (tko, 0, 0, 0, NAN, 0, 0, NAN), TMP, ("already flying",)),
        Case("land.disarmed", "ground", "cmd", (m.MAV_CMD_NAV_LAND,), TMP, ("land refused", "disarmed")),
        Case("set_home.here.no-plant-state", "no_state", "cmd", (home, 1), TMP, ("set home refused", "no finite")),
        Case("get_home.no-plant-state", "no_state", "cmd", (m.MAV_CMD_GET_HOME_POSITION,), TMP, ("not known yet",)),
        Case("request.attitude.no-plant-state", "no_state", "cmd", (req, m.MAVLINK_MSG_ID_ATTITUDE), TMP,
             ("not known yet",)),
        Case("disarm.airborne", "airborne", "cmd", (arm, 0), DEN, ("disarm refused in flight", "21196")),
        Case("disarm.airborne-p2=nan", "airborne", "cmd", (arm, 0, NAN), DEN, ("disarm refused in flight",)),
        Case("disarm.airborne-p2=inf", "airborne", "cmd", (arm, 0, INF), DEN, ("disarm refused in flight",)),
        Case("controller.airborne", "airborne", "cmd", (ctl, 1, -1), TMP, ("only on the ground",)),
        # arms 1-3 folded +45/-45/+45: folding arm 4 to -45 makes the wrench map singular (numpy oracle below)
        Case("deform.singular", "folded", "cmd", (dfm, 4, NAN, -45.0), DEN, ("deform refused", "ill-conditioned")),
    ]
    return out


def _setpoint_cases() -> list[Case]:
    out: list[Case] = []
    base_pos = (0.0, 0.0, -2.0, 0.0)
    for i, axis in enumerate(("x", "y", "z", "yaw")):
        for v in BAD_FLOATS:
            p = list(base_pos)
            p[i] = v
            out.append(Case(f"pos.{axis}={_fmt(v)}", "airborne", "pos", (1, POS_MASK, *p), None, ("non-finite",)))
    fence = [("x", 0, 60.0, "GF_RADIUS"), ("x", 0, 1e30, "GF_RADIUS"), ("y", 1, -60.0, "GF_RADIUS"),
             ("xy", None, (36.0, 36.0), "GF_RADIUS"), ("z", 2, 1.0, "below home"), ("z", 2, 0.11, "below home"), ("z", 2, -31.0, "GF_ALT_MAX"),
             ("z", 2, -1e30, "GF_ALT_MAX")]
    for axis, i, v, word in fence:
        p = list(base_pos)
        if i is None:
            p[0], p[1] = v
        else:
            p[i] = v
        out.append(Case(f"pos.geofence.{axis}={v}", "airborne", "pos", (1, POS_MASK, *p), None, ("geofence", word)
                        if False else (word,)))
    for i, axis in enumerate(("vx", "vy", "vz")):
        for v in BAD_FLOATS:
            vel = [0.0, 0.0, 0.0]
            vel[i] = v
            out.append(Case(f"vel.{axis}={_fmt(v)}", "airborne", "pos", (1, VEL_MASK, 0.0, 0.0, -2.0, 0.0, vel),
                            None, ("non-finite",)))
    for frame in (m.MAV_FRAME_BODY_NED, m.MAV_FRAME_BODY_FRD, m.MAV_FRAME_LOCAL_OFFSET_NED):
        out.append(Case(f"pos.frame={frame}.geofence", "airborne", "pos", (frame, POS_MASK, 60.0, 0.0, 0.0, 0.0), None,
                        ("GF_RADIUS",)))
        out.append(Case(f"pos.frame={frame}.x=nan", "airborne", "pos", (frame, POS_MASK, NAN, 0.0, 0.0, 0.0), None,
                        ("non-finite",)))
    for state, word in (("landing", "ignored in LAND"), ("returning", "ignored in RTL")):
        out.append(Case(f"pos.{state}", state, "pos", (1, POS_MASK, *base_pos), None, (word,)))
        out.append(Case(f"vel.{state}", state, "pos", (1, VEL_MASK, *base_pos, (1.0, 0.0, 0.0)), None, (word,)))
        out.append(Case(f"att.{state}", state, "att", (ATT_MASK, [1.0, 0.0, 0.0, 0.0], 0.5), None, (word,)))
        out.append(Case(f"gpos.{state}", state, "gpos", (6, POS_MASK, 473977420, 85455940, 2.0, 0.0), None, (word,)))
    # SET_POSITION_TARGET_GLOBAL_INT: home is 47.397742, 8.545594 (prunefc.geodesy); altitude above home (frame 6)
    lat0, lon0 = 473977420, 85455940
    for v in BAD_FLOATS:
        out.append(Case(f"gpos.alt={_fmt(v)}", "airborne", "gpos", (6, POS_MASK, lat0, lon0, v, 0.0), None, ("non-finite",)))
        out.append(Case(f"gpos.yaw={_fmt(v)}", "airborne", "gpos", (6, POS_MASK, lat0, lon0, 2.0, v), None, ("non-finite",)))
    out += [
        Case("gpos.frame=TERRAIN", "airborne", "gpos", (11, POS_MASK, lat0, lon0, 2.0, 0.0), None, ("frame", "unsupported")),
        Case("gpos.frame=LOCAL_NED", "airborne", "gpos", (1, POS_MASK, lat0, lon0, 2.0, 0.0), None, ("frame", "unsupported")),
        Case("gpos.lat=100deg", "airborne", "gpos", (6, POS_MASK, 1_000_000_000, lon0, 2.0, 0.0), None, ("no latitude",)),
        Case("gpos.geofence", "airborne", "gpos", (6, POS_MASK, lat0 + 10_000, lon0, 2.0, 0.0), None, ("GF_RADIUS",)),
        Case("gpos.far", "airborne", "gpos", (6, POS_MASK, lat0 + 5_000_000, lon0, 2.0, 0.0), None, ("beyond", "km")),
        Case("gpos.alt-above-fence", "airborne", "gpos", (6, POS_MASK, lat0, lon0, 31.0, 0.0), None, ("GF_ALT_MAX",)),
        Case("gpos.disarmed", "ground", "gpos", (6, POS_MASK, lat0, lon0, 2.0, 0.0), None, ("disarmed",)),
    ]
    # SET_MODE: the full custom_mode, answered by a COMMAND_ACK whose command is SET_MODE's message id (11)
    out += [
        Case("set_mode_msg.base=0", "airborne", "mode", (0, px4_custom_mode(6)), DEN, ("CUSTOM_MODE_ENABLED",)),
        Case("set_mode_msg.px4-manual", "airborne", "mode", (1, px4_custom_mode(1)), DEN, ("PX4 mode", "unsupported")),
        Case("set_mode_msg.px4-auto-99", "airborne", "mode", (1, px4_custom_mode(4, 99)), DEN, ("unsupported",)),
        Case("set_mode_msg.copter-circle", "airborne", "mode", (1, 7), DEN, ("ArduCopter mode", "unsupported")),
        Case("set_mode_msg.disarmed", "ground", "mode", (1, px4_custom_mode(6)), TMP, ("OFFBOARD", "disarmed")),
        Case("set_mode_msg.copter-auto", "airborne", "mode", (1, 3), TMP, ("no mission",)),
    ]
    out += [
        Case("pos.frame=MISSION", "airborne", "pos", (m.MAV_FRAME_MISSION, POS_MASK, *base_pos), None, ("frame",)),
        Case("pos.frame=LOCAL_FLU", "airborne", "pos", (m.MAV_FRAME_LOCAL_FLU, POS_MASK, *base_pos), None, ("frame",)),
        Case("pos.mask-ignores-all", "airborne", "pos", (1, 0xFFFF, *base_pos), None, ("only position",)),
        Case("pos.disarmed", "ground", "pos", (1, POS_MASK, 0.0, 0.0, -2.0, 0.0), None, ("disarmed",)),
    ]
    base_att = ([1.0, 0.0, 0.0, 0.0], 0.5)
    for i in range(4):
        for v in BAD_FLOATS:
            q = list(base_att[0])
            q[i] = v
            out.append(Case(f"att.q{i}={_fmt(v)}", "airborne", "att", (ATT_MASK, q, 0.5), None, ("non-finite",)))
    for v in BAD_FLOATS:
        out.append(Case(f"att.thrust={_fmt(v)}", "airborne", "att", (ATT_MASK, base_att[0], v), None, ("non-finite",)))
    r40 = math.radians(40.0)
    out += [
        Case("att.thrust=-0.5", "airborne", "att", (ATT_MASK, base_att[0], -0.5), None, ("thrust", "outside")),
        Case("att.thrust=1.5", "airborne", "att", (ATT_MASK, base_att[0], 1.5), None, ("thrust", "outside")),
        Case("att.q-norm-2", "airborne", "att", (ATT_MASK, [2.0, 0.0, 0.0, 0.0], 0.5), None, ("norm",)),
        Case("att.q-zero", "airborne", "att", (ATT_MASK, [0.0, 0.0, 0.0, 0.0], 0.5), None, ("norm",)),
        Case("att.roll-40deg", "airborne", "att", (ATT_MASK, [math.cos(r40 / 2), math.sin(r40 / 2), 0.0, 0.0], 0.5),
             None, ("FC_TILT_MAX",)),
        Case("att.body-rates-only", "airborne", "att", (ATT_MASK | 128, base_att[0], 0.5), None, ("body-rate",)),
        Case("att.disarmed", "ground", "att", (ATT_MASK, base_att[0], 0.5), None, ("disarmed",)),
    ]
    L, F = [0.2] * 4, [0.0] * 4
    for mask in (0, 16, 255):
        out.append(Case(f"deform_sp.mask={mask}", "ground", "deform", (mask, L, F), None, ("arm_mask",)))
    for i in (0, 3):
        for v in (*BAD_FLOATS, 0.1, 0.3):
            lengths = list(L)
            lengths[i] = v
            word = "not finite" if not math.isfinite(v) else "length"
            out.append(Case(f"deform_sp.length{i}={_fmt(v)}", "airborne", "deform", (1 << i, lengths, F), None,
                            (f"arm {i + 1}", word)))
        for v in (*BAD_FLOATS, 1.0, -1.0):
            folds = list(F)
            folds[i] = v
            word = "not finite" if not math.isfinite(v) else "fold"
            out.append(Case(f"deform_sp.fold{i}={_fmt(v)}", "airborne", "deform", (1 << i, L, folds), None,
                            (f"arm {i + 1}", word)))
    q45 = math.radians(45.0)
    out.append(Case("deform_sp.singular", "ground", "deform", (15, L, [q45, -q45, q45, -q45]), None,
                    ("deform setpoint refused", "ill-conditioned")))
    # parameters: PARAM_SET answered with the old value and a reason
    for name, ptype, values, word in (
            ("GF_RADIUS", m.MAV_PARAM_TYPE_REAL32, BAD_FLOATS, "not finite"),
            ("GF_RADIUS", m.MAV_PARAM_TYPE_REAL32, (0.5, 20000.0, -1.0, 3.4e38), "outside"),
            ("ADRC_Z_B0", m.MAV_PARAM_TYPE_REAL32, BAD_FLOATS, "not finite"),
            ("ADRC_Z_B0", m.MAV_PARAM_TYPE_REAL32, (0.0, -1.0, 1e9), "outside"),
            ("FS_ACTION", m.MAV_PARAM_TYPE_INT32, (0.5,), "not an integer"),
            ("FS_ACTION", m.MAV_PARAM_TYPE_INT32, (2.0, -1.0), "outside"),
            ("FS_TILT_MAX", m.MAV_PARAM_TYPE_REAL32, (-1.0, 181.0), "outside"),
            ("FC_CONTROLLER", m.MAV_PARAM_TYPE_INT32, (*BAD_FLOATS, 3.0, 0.5), "FC_CONTROLLER")):
        for v in values:
            out.append(Case(f"param.{name}={_fmt(v)}", "ground", "param", (name, v, ptype), None, (name, word)))
    out += [
        Case("param.FC_CONTROLLER.airborne", "airborne", "param", ("FC_CONTROLLER", 1.0, m.MAV_PARAM_TYPE_INT32),
             None, ("FC_CONTROLLER", "only on the ground")),
        Case("param.unknown", "ground", "param", ("NO_SUCH_PARAM", 1.0, m.MAV_PARAM_TYPE_REAL32), None,
             ("no parameter", "NO_SUCH_PARAM")),
    ]
    return out


def _mission_cases() -> list[Case]:
    """Mission protocol inputs made bad, each sent after a MISSION_COUNT of 2 where it is an upload item.

    The bench holds a mission of two items (state ``with_mission``): every refusal must leave it whole."""
    from prunefc.geodesy import HOME_LAT_DEG, HOME_LON_DEG
    lat7, lon7 = int(HOME_LAT_DEG * 1e7), int(HOME_LON_DEG * 1e7)
    rel, msn = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_FRAME_MISSION
    wp, loiter, dfm = m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_PRUNEFC_DEFORM
    count = m.MAVLink_mission_count_message(1, 1, 2, 0)

    def item(seq=0, cmd=wp, frame=rel, p=(0.0, 0.0, 0.0, 0.0), x=lat7 + 100, y=lon7 + 100, z=4.0):
        return m.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, *p, x, y, z, 0)

    out: list[Case] = []

    def add(name, msgs, result, words):
        out.append(Case(f"mission.{name}", "with_mission", "mission", tuple(msgs), result, words))

    inv = m.MAV_MISSION_INVALID_PARAM1
    add("unknown-command", (count, item(cmd=31999)), m.MAV_MISSION_UNSUPPORTED, ("31999", "unsupported"))
    add("frame=8", (count, item(frame=8)), m.MAV_MISSION_UNSUPPORTED_FRAME, ("frame 8",))
    for i in range(4):
        for v in (INF, -INF):
            p = [0.0] * 4
            p[i] = v
            add(f"waypoint.p{i + 1}={_fmt(v)}", (count, item(p=tuple(p))), inv + i, (f"param{i + 1}", "infinite"))
    for v in (NAN, -1.0, 4000.0):
        add(f"loiter.p1={_fmt(v)}", (count, item(cmd=loiter, p=(v, 0, 0, 0))), inv, ("loiter time",))
    for v in (-1.0, 1e6):
        add(f"waypoint.hold={_fmt(v)}", (count, item(p=(v, 0, 0, 0))), inv, ("hold time",))
    for v in BAD_FLOATS:
        add(f"waypoint.z={_fmt(v)}", (count, item(z=v)), inv + 6, ("altitude", "not finite"))
    add("lat=95", (count, item(x=95 * 10 ** 7)), inv + 4, ("latitude", "outside"))
    add("lat=-91", (count, item(x=-91 * 10 ** 7)), inv + 4, ("latitude", "outside"))
    add("lon=190", (count, item(y=190 * 10 ** 7)), inv + 5, ("longitude", "outside"))
    add("point-100km", (count, item(x=lat7 + 9 * 10 ** 6)), inv + 4, ("km from home",))
    for v in (NAN, 5.0, -1.0, 1.5):
        add(f"deform.arm={_fmt(v)}", (count, item(cmd=dfm, frame=msn, p=(v, 0.2, 0, 0))), inv, ("arm",))
    add("deform.length=0.3", (count, item(cmd=dfm, frame=msn, p=(1, 0.3, NAN, 0))), inv + 1, ("length", "outside"))
    add("deform.fold=60", (count, item(cmd=dfm, frame=msn, p=(1, NAN, 60.0, 0))), inv + 2, ("fold", "outside"))
    add("deform.neither", (count, item(cmd=dfm, frame=msn, p=(1, NAN, NAN, 0))), inv + 1, ("neither",))
    add("speed=50", (count, item(cmd=m.MAV_CMD_DO_CHANGE_SPEED, frame=msn, p=(1, 50.0, -1, 0))), inv + 1,
        ("speed", "outside"))
    legacy = m.MAVLink_mission_item_message(1, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, wp, 0, 1, 0, 0, 0, 0, NAN,
                                            HOME_LON_DEG, 4.0)
    add("legacy-item.x=nan", (count, legacy), inv + 4, ("not finite",))
    # the wrong seq is ignored and the expected one asked for again (the protocol's rule): no ACK, a reason
    add("item.seq=1-first", (count, item(seq=1)), None, ("out of sequence", "expected 0"))
    add("item.seq=65535", (count, item(seq=65535)), None, ("out of sequence",))
    add("count-too-large", (m.MAVLink_mission_count_message(1, 1, 65535, 0),), m.MAV_MISSION_NO_SPACE,
        ("65535", "at most"))
    add("count.fence", (m.MAVLink_mission_count_message(1, 1, 2, m.MAV_MISSION_TYPE_FENCE),),
        m.MAV_MISSION_UNSUPPORTED, ("mission type 1",))
    add("clear.rally", (m.MAVLink_mission_clear_all_message(1, 1, m.MAV_MISSION_TYPE_RALLY),),
        m.MAV_MISSION_UNSUPPORTED, ("mission type 2",))
    for kind, make in (("request_int", m.MAVLink_mission_request_int_message),
                       ("request", m.MAVLink_mission_request_message)):
        for seq in (2, 65535):
            add(f"{kind}.seq={seq}", (make(1, 1, seq, 0),), m.MAV_MISSION_INVALID_SEQUENCE, ("no item", str(seq)))
        add(f"{kind}.fence", (make(1, 1, 0, m.MAV_MISSION_TYPE_FENCE),), m.MAV_MISSION_UNSUPPORTED,
            ("mission type 1",))
    for seq in (2, 65535):
        add(f"set_current.seq={seq}", (m.MAVLink_mission_set_current_message(1, 1, seq),), None,
            ("set current", str(seq)))
    return out


COMMAND_CASES = _command_cases()
SETPOINT_CASES = _setpoint_cases()
MISSION_CASES = _mission_cases()


# --- benches, one per state (refusals change nothing, so a bench serves every case of its state) ---------
@pytest.fixture(scope="module")
def benches(tmp_path_factory):
    made: dict[str, Bench] = {}

    def get(state: str) -> Bench:
        if state not in made:
            b = Bench(tmp_path_factory.mktemp(state), name=state)
            {"no_state": lambda: None, "ground": lambda: b.on_ground(armed=False),
             "ground_armed": lambda: b.on_ground(armed=True), "airborne": b.airborne, "falling": b.falling,
             "folded": lambda: _fold_three(b), "landing": lambda: _airborne_then(b, m.MAV_CMD_NAV_LAND),
             "returning": lambda: _airborne_then(b, m.MAV_CMD_NAV_RETURN_TO_LAUNCH),
             "with_mission": lambda: _with_mission(b)}[state]()
            made[state] = b
        return made[state]

    yield get
    for b in made.values():
        b.close()


def _fold_three(b: Bench) -> None:
    b.on_ground(armed=False)
    for arm, fold in ((1, 45.0), (2, -45.0), (3, 45.0)):
        ack, _ = b.command(m.MAV_CMD_PRUNEFC_DEFORM, arm, NAN, fold)
        assert ack.result == ACC


def _airborne_then(b: Bench, cmd: int) -> None:
    b.airborne()
    ack, _ = b.command(cmd)
    assert ack.result == ACC


def _with_mission(b: Bench) -> None:
    from prunefc.geodesy import HOME_LAT_DEG, HOME_LON_DEG
    b.on_ground(armed=False)
    b.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    for seq in (0, 1):
        out = b.send(m.MAVLink_mission_item_int_message(1, 1, seq, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                        m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                                        int(HOME_LAT_DEG * 1e7) + seq, int(HOME_LON_DEG * 1e7), 3.0,
                                                        0))
    assert [a.type for a in out if a.get_type() == "MISSION_ACK"] == [m.MAV_MISSION_ACCEPTED]


def _full_snapshot(b: Bench) -> tuple:
    tel = tuple((k, st.interval_us) for k, st in sorted(b.fw.telemetry.streams.items()))
    ms = b.fw.handler.missions
    return b.snapshot() + (tel, ms.items, ms.current)


def _send_setpoint(b: Bench, case: Case) -> list:
    a = case.args
    if case.kind == "pos":
        frame, mask, x, y, z, yaw, *vel = a
        vx, vy, vz = vel[0] if vel else (0.0, 0.0, 0.0)
        msg = m.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0,
                                                              yaw, 0)
    elif case.kind == "gpos":
        frame, mask, lat, lon, alt, yaw = a
        msg = m.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, mask, lat, lon, alt, 0, 0, 0, 0, 0, 0,
                                                               yaw, 0)
    elif case.kind == "mode":
        base, custom = a
        msg = m.MAVLink_set_mode_message(1, base, custom)
    elif case.kind == "att":
        mask, q, thrust = a
        msg = m.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, 0, 0, 0, thrust)
    elif case.kind == "deform":
        mask, lengths, folds = a
        msg = m.MAVLink_prunefc_deform_setpoint_message(1, 1, mask, lengths, folds)
    else:
        name, value, ptype = a
        msg = m.MAVLink_param_set_message(1, 1, name.encode(), value, ptype)
    return b.send(msg)


def _has_reason(found: list[str], words) -> bool:
    return any(all(w.lower() in t.lower() for w in words) for t in found)


@pytest.mark.parametrize("use_int", [False, True], ids=["COMMAND_LONG", "COMMAND_INT"])
@pytest.mark.parametrize("case", COMMAND_CASES, ids=str)
def test_bad_command_gets_its_result_and_reason_and_changes_nothing(benches, case, use_int):
    if use_int and case.long_only:
        pytest.skip("COMMAND_LONG only")
    b = benches(case.state)
    before = _full_snapshot(b)
    ack, found = b.command(*case.args, use_int=use_int)
    assert ack is not None, "no COMMAND_ACK"
    assert ack.command == case.args[0] and ack.result == case.result, (ack.result, found)
    assert ack.target_system == 255 and ack.target_component == 190
    assert _has_reason(found, case.words), found
    assert _full_snapshot(b) == before
    b.state(pos=b.fw.vehicle.pos if b.fw.vehicle.have_state else (0.0, 0.0, 0.0),
            vel=b.fw.vehicle.vel, n=3) if case.state not in ("no_state",) else None
    assert _full_snapshot(b)[:9] == before[:9], "a refused command took effect on a later tick"


@pytest.mark.parametrize("case", SETPOINT_CASES, ids=str)
def test_bad_setpoint_or_parameter_is_refused_with_its_reason_and_changes_nothing(benches, case):
    b = benches(case.state)
    before = _full_snapshot(b)
    refused0 = b.fw.handler.refused_setpoints
    store = open(b.param_file, "rb").read() if __import__("os").path.exists(b.param_file) else None
    out = _send_setpoint(b, case)
    found = texts(out)
    assert _has_reason(found, case.words), found
    assert _full_snapshot(b) == before
    acks = [x for x in out if x.get_type() == "COMMAND_ACK"]
    if case.kind == "mode":
        assert [(x.command, x.result) for x in acks] == [(m.MAVLINK_MSG_ID_SET_MODE, case.result)]
    else:
        assert not acks
    if case.kind in ("pos", "gpos", "att"):
        assert b.fw.handler.refused_setpoints == refused0 + 1
    if case.kind == "param":
        name = case.args[0]
        if name in b.fw.params:
            pv = [x for x in out if x.get_type() == "PARAM_VALUE" and x.param_id == name]
            assert pv and pv[0].param_value == np.float32(b.fw.params.get(name)), "PARAM_VALUE must carry the old value"
        else:
            assert [x for x in out if x.get_type() == "PARAM_ERROR"]
        now = open(b.param_file, "rb").read() if __import__("os").path.exists(b.param_file) else None
        assert now == store, "a refused PARAM_SET rewrote the store"
    if case.kind == "deform":
        assert b.fw.vehicle.deform_refused      # DEFORM_STATUS says REFUSED


@pytest.mark.parametrize("case", MISSION_CASES, ids=str)
def test_bad_mission_input_is_refused_with_its_result_and_reason_and_keeps_the_mission(benches, case):
    b = benches(case.state)
    before = _full_snapshot(b)
    out = []
    for msg in case.args:
        out += b.send(msg)
    found = texts(out)
    assert _has_reason(found, case.words), found
    acks = [x for x in out if x.get_type() == "MISSION_ACK"]
    if case.result is None:
        assert not acks
    else:
        assert [x.type for x in acks] == [case.result], (acks, found)
        assert acks[0].target_system == 255 and acks[0].target_component == 190
    assert not [x for x in out if x.get_type() == "COMMAND_ACK"]
    assert _full_snapshot(b) == before
    b.fw.handler.missions.upload = None          # the next case starts without an upload in progress


def test_the_catalogue_covers_every_input_the_firmware_acts_on(benches):
    """Each message type the handler acts on, and each command it implements, has bad-input rows."""
    # no state, no fields to abuse; the FTP server's junk payloads are tests/firmware_py/test_connect.py's
    acted_on = set(benches("ground").fw.handler._handlers) - {"HEARTBEAT", "TIMESYNC", "PARAM_REQUEST_LIST",
                                                               "PARAM_REQUEST_READ", "PING", "MISSION_REQUEST_LIST",
                                                               "FILE_TRANSFER_PROTOCOL",
                                                               # a GCS's MISSION_ACK ends a download: no fields
                                                               # acted on
                                                               "MISSION_ACK"}
    covered = {"COMMAND_LONG", "COMMAND_INT"} | {{"pos": "SET_POSITION_TARGET_LOCAL_NED",
                                                  "gpos": "SET_POSITION_TARGET_GLOBAL_INT",
                                                  "att": "SET_ATTITUDE_TARGET", "deform": "PRUNEFC_DEFORM_SETPOINT",
                                                  "param": "PARAM_SET", "mode": "SET_MODE"}[c.kind]
                                                 for c in SETPOINT_CASES}
    covered |= {x.get_type() for c in MISSION_CASES for x in c.args}
    assert acted_on == covered
    cmds = {c.args[0] for c in COMMAND_CASES}
    assert {m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND, m.MAV_CMD_PRUNEFC_DEFORM,
            m.MAV_CMD_PRUNEFC_SET_CONTROLLER, m.MAV_CMD_REQUEST_MESSAGE, m.MAV_CMD_SET_MESSAGE_INTERVAL,
            m.MAV_CMD_DO_SET_MODE, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_CMD_DO_REPOSITION,
            m.MAV_CMD_MISSION_START} <= cmds
    assert len(COMMAND_CASES) * 2 + len(SETPOINT_CASES) >= 240


def test_singular_cases_are_singular_by_the_numpy_oracle():
    """The catalogue's singular deformations really are (numpy SVD of the normalised wrench map)."""
    from prunefc.airframe import load_airframe
    af = load_airframe("paper")
    q45 = math.radians(45.0)
    sv = min_singular_value(wrench_map_for(af, np.full(4, 0.2), np.array([q45, -q45, q45, -q45])),
                            af.arm_length_nominal)
    assert sv < MIN_SINGULAR_VALUE
    ok = min_singular_value(wrench_map_for(af, np.full(4, 0.2), np.array([q45, -q45, q45, 0.0])),
                            af.arm_length_nominal)
    assert ok >= MIN_SINGULAR_VALUE            # the "folded" state the catalogue starts from is flyable
    assert min_singular_value(wrench_map_for(af, np.full(4, 0.2), np.full(4, q45)), af.arm_length_nominal) \
        >= MIN_SINGULAR_VALUE                  # (all four folded alike is not singular: accepted, not a case)


def test_addressed_to_another_vehicle_is_ignored(benches):
    b = benches("ground")
    before = _full_snapshot(b)
    ack, found = b.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(42, 1))
    assert ack is None and not found and _full_snapshot(b) == before
    ack, _ = b.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 77))
    assert ack is None and _full_snapshot(b) == before


def test_documented_nan_defaults_are_accepted(tmp_path):
    """NaN means "default / unchanged" where docs/mavlink.md says so: those are accepted, with that meaning."""
    b = Bench(tmp_path).on_ground(armed=True)
    try:
        veh = b.fw.vehicle
        ack, _ = b.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, NAN)
        assert ack.result == ACC
        assert math.isclose(veh.home[2] - veh.target_pos[2], V.FIRMWARE_PARAMS["TKO_ALT"].default)
        ack, _ = b.command(m.MAV_CMD_PRUNEFC_DEFORM, 2, NAN, 10.0)      # length NaN: unchanged
        assert ack.result == ACC
        lc, fc = b.fw.core.deform_command()
        assert math.isclose(lc[1], 0.2, rel_tol=1e-6) and math.isclose(fc[1], math.radians(10.0), rel_tol=1e-6)
        b.state(pos=(0.0, 0.0, -2.5), n=10)
        before = _full_snapshot(b)
        ack, found = b.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)         # arm while armed in the air: no-op
        assert ack.result == ACC and _full_snapshot(b) == before
    finally:
        b.close()


def test_a_flood_of_bad_setpoints_is_counted_but_reported_once_per_second_per_kind(tmp_path):
    """Setpoints are streams: a refused stream says why once a second, so a flood cannot multiply itself."""
    b = Bench(tmp_path).airborne()
    try:
        b.fw.handler.notice_interval_s = 1.0
        before = _full_snapshot(b)
        n0, r0 = len(b.sent), b.fw.handler.refused_setpoints
        bad = [m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, POS_MASK, NAN, 0, -2, 0, 0, 0, 0, 0, 0,
                                                               0, 0),
               m.MAVLink_set_attitude_target_message(0, 1, 1, ATT_MASK, [NAN, 0, 0, 0], 0, 0, 0, 0.5),
               m.MAVLink_prunefc_deform_setpoint_message(1, 1, 1, [INF, 0.2, 0.2, 0.2], [0.0] * 4)]
        for i in range(900):
            b.send(bad[i % 3])
        found = texts(b.sent[n0:])
        assert b.fw.handler.refused_setpoints - r0 == 900
        assert len(found) == 3 and len(texts(b.sent_gcs)) >= 3, found     # one per kind (on each link)
        assert _full_snapshot(b) == before
    finally:
        b.close()
