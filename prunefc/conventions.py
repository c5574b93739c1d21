"""Numbers that several parts must agree on, defined once and importable without any build.

- **Kernel output flags**: the bits of ``pfc_output_t.flags`` that the C kernels set
  (``cext/include/pfc.h``, ``PFC_FLAG_*``; a test reads the header and compares) and that
  the firmware reports (``PRUNEFC_DEFORM_STATUS`` saturation, the flight core's flags).
- **Setpoint kinds** of the control core: what ``sp`` means (``PFC_MODE_*``).
- **Flight modes**: the firmware's ``HEARTBEAT.custom_mode`` values, which the ground
  station reads back (docs/mavlink.md), and the MAVLink standard modes they are
  (``AVAILABLE_MODES``, ``CURRENT_MODE``, ``MAV_CMD_DO_SET_STANDARD_MODE``;
  docs/ground-stations.md "Standard modes").
"""
from __future__ import annotations

from typing import NamedTuple

# --- kernel output flags (pfc.h PFC_FLAG_*) ------------------------------------------------------
FLAG_SAT_YAW = 0x01        # yaw moment scaled down
FLAG_SAT_RP = 0x02         # roll/pitch moments scaled down
FLAG_SAT_THRUST = 0x04     # thrust scaled / speeds clipped
FLAG_ALLOC_REFUSE = 0x08   # map ill-conditioned: last good inverse used
FLAG_TILT_LIMIT = 0x10     # eq. 30 tilt / minimum-thrust limit active
FLAG_DISARMED = 0x20
FLAG_SATURATED = FLAG_SAT_YAW | FLAG_SAT_RP | FLAG_SAT_THRUST

# --- what the control core's setpoint holds (pfc.h PFC_MODE_*) -----------------------------------
SETPOINT_POSITION = 0      # sp = [x, y, z, yaw] NED
SETPOINT_ATTITUDE = 1      # sp = [roll, pitch, yaw, thrust N]

# --- flight modes ---------------------------------------------------------------------------------
# The firmware's own mode numbers (the vehicle logic, the status snapshot).  On the wire HEARTBEAT.custom_mode
# carries them in one of two client conventions (below), chosen per link (docs/ground-stations.md).
MODE_IDLE = 0        # disarmed, or armed and holding where it armed (nothing commanded yet)
MODE_TAKEOFF = 1
MODE_POSITION = 2    # position hold
MODE_ATTITUDE = 3    # offboard attitude target (stabilised)
MODE_LAND = 4
MODE_OFFBOARD = 5    # offboard / guided position and velocity targets
MODE_RTL = 6         # return to launch: climb, fly home, land
MODE_MISSION = 7     # auto mission
MODE_NAMES = {MODE_IDLE: "IDLE", MODE_TAKEOFF: "TAKEOFF", MODE_POSITION: "POSITION",
              MODE_ATTITUDE: "ATTITUDE", MODE_LAND: "LAND", MODE_OFFBOARD: "OFFBOARD", MODE_RTL: "RTL",
              MODE_MISSION: "MISSION"}

# PX4's custom_mode (px4_custom_mode.h): main mode in bits 16-23, sub mode in bits 24-31.  MAVSDK decodes the
# custom_mode of any autopilot that is not ArduPilot so.
PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 5, 6, 7
PX4_SUB_READY, PX4_SUB_TAKEOFF, PX4_SUB_LOITER, PX4_SUB_MISSION, PX4_SUB_RTL, PX4_SUB_LAND = 1, 2, 3, 4, 5, 6


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's 32-bit custom_mode of a (main, sub) mode pair."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


#: the firmware's modes as PX4 (main, sub) pairs; IDLE holds position, so it reads as POSCTL
MODE_PX4 = {MODE_IDLE: (PX4_MAIN_POSCTL, 0), MODE_TAKEOFF: (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF),
            MODE_POSITION: (PX4_MAIN_POSCTL, 0), MODE_ATTITUDE: (PX4_MAIN_STABILIZED, 0),
            MODE_LAND: (PX4_MAIN_AUTO, PX4_SUB_LAND), MODE_OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
            MODE_RTL: (PX4_MAIN_AUTO, PX4_SUB_RTL), MODE_MISSION: (PX4_MAIN_AUTO, PX4_SUB_MISSION)}

# ArduCopter's mode numbers, which MAVProxy (pymavlink's mode_mapping_acm) applies to the custom_mode of any
# quadrotor whose autopilot is not PX4.
COPTER_STABILIZE, COPTER_ALT_HOLD, COPTER_AUTO, COPTER_GUIDED, COPTER_LOITER = 0, 2, 3, 4, 5
COPTER_RTL, COPTER_LAND, COPTER_POSHOLD, COPTER_BRAKE = 6, 9, 16, 17
#: the firmware's modes as ArduCopter numbers (ArduCopter takes off in GUIDED, so TAKEOFF reads GUIDED)
MODE_COPTER = {MODE_IDLE: COPTER_POSHOLD, MODE_TAKEOFF: COPTER_GUIDED, MODE_POSITION: COPTER_POSHOLD,
               MODE_ATTITUDE: COPTER_STABILIZE, MODE_LAND: COPTER_LAND, MODE_OFFBOARD: COPTER_GUIDED,
               MODE_RTL: COPTER_RTL, MODE_MISSION: COPTER_AUTO}

#: the two conventions of HEARTBEAT.custom_mode a link can speak
TABLE_PX4 = "px4"
TABLE_COPTER = "copter"


def custom_mode_of(mode: int, table: str) -> int:
    """HEARTBEAT.custom_mode of firmware mode ``mode`` in convention ``table``."""
    if table == TABLE_PX4:
        return px4_custom_mode(*MODE_PX4[mode])
    return MODE_COPTER[mode]


def mode_of_custom_mode(custom_mode: int) -> int | None:
    """The firmware mode a reported custom_mode names, in either convention (None: not one of ours).

    The two never collide: ArduCopter numbers are below 2**16, every PX4 mode has a main mode in bits
    16-23.  IDLE reads back as POSITION and TAKEOFF's ArduCopter GUIDED as OFFBOARD (one number each)."""
    custom_mode = int(custom_mode)
    if custom_mode >= 1 << 16:
        pair = ((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
        table = MODE_PX4
    else:
        pair, table = custom_mode, MODE_COPTER
    for mode in (MODE_POSITION, MODE_OFFBOARD, MODE_TAKEOFF, MODE_ATTITUDE, MODE_LAND, MODE_RTL, MODE_MISSION):
        if table[mode] == pair:
            return mode
    return None


# --- MAVLink standard modes (common.xml MAV_STANDARD_MODE, MAV_MODE_PROPERTY) ---------------------
# A ground station that knows no autopilot-specific table (QGroundControl's generic plugin) names a mode from the
# vehicle's AVAILABLE_MODES list, keyed by custom_mode; the standard mode lets it use its own name for the modes
# every flight stack has.  Numbers as in MAVLink's common.xml.
STD_NON_STANDARD, STD_POSITION_HOLD, STD_ORBIT, STD_CRUISE, STD_ALTITUDE_HOLD = 0, 1, 2, 3, 4
STD_SAFE_RECOVERY, STD_MISSION, STD_LAND, STD_TAKEOFF = 5, 6, 7, 8
PROP_ADVANCED, PROP_NOT_USER_SELECTABLE, PROP_AUTO_MODE = 1, 2, 4

#: the standard mode each firmware mode is.  POSITION_HOLD is a "manual" mode in the standard (sticks move the
#: held point); ours holds without sticks, which is what it does with the sticks released, so it is that mode.
#: IDLE holds where it armed (and reads as POSCTL / POSHOLD), so it is a position hold too.  RTL climbs, flies
#: home and lands: the standard's SAFE_RECOVERY ("commonly referred to as RTL").  OFFBOARD and ATTITUDE fly a
#: companion's setpoint streams, which no standard mode describes.
MODE_STANDARD = {MODE_IDLE: STD_POSITION_HOLD, MODE_TAKEOFF: STD_TAKEOFF, MODE_POSITION: STD_POSITION_HOLD,
                 MODE_ATTITUDE: STD_NON_STANDARD, MODE_LAND: STD_LAND, MODE_OFFBOARD: STD_NON_STANDARD,
                 MODE_RTL: STD_SAFE_RECOVERY, MODE_MISSION: STD_MISSION}
#: MAV_CMD_DO_SET_STANDARD_MODE param1 -> the firmware mode it enters (ORBIT, CRUISE, ALTITUDE_HOLD: none here)
STANDARD_TO_MODE = {STD_POSITION_HOLD: MODE_POSITION, STD_TAKEOFF: MODE_TAKEOFF, STD_LAND: MODE_LAND,
                    STD_SAFE_RECOVERY: MODE_RTL, STD_MISSION: MODE_MISSION}
STANDARD_NAMES = {STD_NON_STANDARD: "NON_STANDARD", STD_POSITION_HOLD: "POSITION_HOLD", STD_ORBIT: "ORBIT",
                  STD_CRUISE: "CRUISE", STD_ALTITUDE_HOLD: "ALTITUDE_HOLD", STD_SAFE_RECOVERY: "SAFE_RECOVERY",
                  STD_MISSION: "MISSION", STD_LAND: "LAND", STD_TAKEOFF: "TAKEOFF"}

#: the name a non-standard mode carries in AVAILABLE_MODES, per convention: what the other client on that link
#: calls it (MAVProxy's ArduCopter names on the GCS link, PX4's as QGroundControl's PX4 plugin writes them on the
#: API link).  Standard modes carry no name: the standard says to omit it, the ground station has its own.
_NONSTANDARD_NAMES = {TABLE_COPTER: {MODE_OFFBOARD: "GUIDED", MODE_ATTITUDE: "STABILIZE"},
                      TABLE_PX4: {MODE_OFFBOARD: "Offboard", MODE_ATTITUDE: "Stabilized"}}


class AvailableMode(NamedTuple):
    """One entry of a link's AVAILABLE_MODES list."""

    mode: int             # the firmware's mode
    standard_mode: int    # MAV_STANDARD_MODE
    custom_mode: int      # in the link's convention, as its HEARTBEAT says it
    properties: int       # MAV_MODE_PROPERTY bits
    name: str             # empty for a standard mode


def available_modes(table: str) -> tuple[AvailableMode, ...]:
    """The modes a link of convention ``table`` lists in AVAILABLE_MODES, in index order (index 1 first).

    One entry per custom_mode, as the standard asks ("each mode should only be emitted once") and as ground
    stations key the list by it: a mode is listed where its custom_mode reads back as that mode
    (:func:`mode_of_custom_mode`).  So IDLE has no entry (its custom_mode is POSITION's, and it cannot be
    requested), and on the ArduCopter link TAKEOFF has none either (it reads GUIDED there, as MAVProxy shows it,
    the number OFFBOARD has).  ATTITUDE is entered by its setpoint stream only, so it is not user-selectable; the modes in
    which the firmware flies a plan of its own (the ones HEARTBEAT flags AUTO_ENABLED) are auto modes."""
    out = []
    for mode in (MODE_POSITION, MODE_TAKEOFF, MODE_OFFBOARD, MODE_ATTITUDE, MODE_LAND, MODE_RTL, MODE_MISSION):
        custom = custom_mode_of(mode, table)
        if mode_of_custom_mode(custom) != mode:
            continue                  # the number reads back as another mode: that mode's entry names it
        std = MODE_STANDARD[mode]
        props = PROP_AUTO_MODE if mode in (MODE_TAKEOFF, MODE_LAND, MODE_RTL, MODE_MISSION) else 0
        if mode == MODE_ATTITUDE:
            props |= PROP_NOT_USER_SELECTABLE
        name = "" if std != STD_NON_STANDARD else _NONSTANDARD_NAMES[table][mode]
        out.append(AvailableMode(mode, std, custom, props, name))
    return tuple(out)
