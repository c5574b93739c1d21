"""Numbers that several parts must agree on, defined once and importable without any build.

- **Kernel output flags**: the bits of ``pfc_output_t.flags`` that the C kernels set
  (``cext/include/pfc.h``, ``PFC_FLAG_*``; a test reads the header and compares) and that
  the firmware reports (``PRUNEFC_DEFORM_STATUS`` saturation, the flight core's flags).
- **Setpoint kinds** of the control core: what ``sp`` means (``PFC_MODE_*``).
- **Flight modes**: the firmware's ``HEARTBEAT.custom_mode`` values, which the ground
  station reads back (docs/mavlink.md).
"""
from __future__ import annotations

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
