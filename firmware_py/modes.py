"""Flight modes as a state machine: which mode change is allowed from which state, and what a setpoint may do.

Pure logic, no I/O: :func:`transition` judges a mode request against the
current mode and a few facts about the vehicle (:class:`Facts`) and returns a
``MAV_RESULT`` with the reason of a refusal; :func:`setpoint_mode` says what a
setpoint stream does in the current mode; :func:`decode_do_set_mode` and
:func:`decode_set_mode` turn what clients send (``MAV_CMD_DO_SET_MODE``, the
``SET_MODE`` message) into one of the firmware's modes, :func:`decode_standard_mode`
``MAV_CMD_DO_SET_STANDARD_MODE``'s MAVLink standard mode.  Carrying a change out
(hold here, land, return) is :class:`firmware_py.vehicle.Vehicle`'s job.

The modes (numbers in :mod:`prunefc.conventions`, tables in docs/ground-stations.md):

- IDLE: disarmed, or armed and holding where it armed; not requestable.
- TAKEOFF: climbing to the takeoff height (``NAV_TAKEOFF``, or PX4's AUTO.TAKEOFF).
- POSITION: position hold where the vehicle is when the mode is entered.
- OFFBOARD: flies the position / velocity setpoints of a ground station or
  companion (PX4's OFFBOARD, ArduCopter's GUIDED).
- ATTITUDE: flies an attitude-target stream; entered by the stream itself
  (a request without a stream cannot be honoured: there is nothing to fly).
- LAND, RTL: descend where it is; climb to ``RTL_ALT``, fly home, land.
  Neither is cancelled by a setpoint stream, only by an explicit mode change.
- MISSION: flies the stored mission (firmware_py.auto); armed, a mission stored, and on the
  ground only when its current item takes off.
"""
from __future__ import annotations

from dataclasses import dataclass

from prunefc.conventions import (
    COPTER_ALT_HOLD,
    COPTER_BRAKE,
    COPTER_LOITER,
    MODE_ATTITUDE,
    MODE_COPTER,
    MODE_IDLE,
    MODE_LAND,
    MODE_MISSION,
    MODE_NAMES,
    MODE_OFFBOARD,
    MODE_POSITION,
    MODE_PX4,
    MODE_RTL,
    MODE_TAKEOFF,
    PX4_MAIN_ALTCTL,
    PX4_MAIN_AUTO,
    PX4_SUB_LOITER,
    STANDARD_NAMES,
    STANDARD_TO_MODE,
    STD_NON_STANDARD,
    TABLE_PX4,
)

# MAV_RESULT (common.xml)
ACCEPTED = 0
TEMPORARILY_REJECTED = 1
DENIED = 2
FAILED = 4

#: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: DO_SET_MODE / SET_MODE carry a custom mode only with this bit
CUSTOM_MODE_ENABLED = 1

#: modes a request may name (IDLE is where the vehicle is, not a place to go)
REQUESTABLE = (MODE_TAKEOFF, MODE_POSITION, MODE_OFFBOARD, MODE_ATTITUDE, MODE_LAND, MODE_RTL, MODE_MISSION)
#: modes in which the firmware flies a plan of its own: a setpoint stream must not take over
AUTONOMOUS = (MODE_LAND, MODE_RTL, MODE_MISSION)

#: what else a client may ask for that means one of ours: PX4's AUTO.LOITER (MAVSDK's hold) and ALTCTL hold
#: position, as do ArduCopter's LOITER, ALT_HOLD and BRAKE (this firmware has no pilot sticks)
_PX4_ALIASES = {(PX4_MAIN_AUTO, PX4_SUB_LOITER): MODE_POSITION, (PX4_MAIN_ALTCTL, 0): MODE_POSITION}
_COPTER_ALIASES = {COPTER_LOITER: MODE_POSITION, COPTER_ALT_HOLD: MODE_POSITION, COPTER_BRAKE: MODE_POSITION}


@dataclass(frozen=True)
class Facts:
    """What the mode machine needs to know about the vehicle at the moment of a request."""

    armed: bool
    on_ground: bool               # the land detector: near the ground and still
    attitude_stream: bool = False  # an attitude target arrived within FS_SP_TIMEOUT
    has_mission: bool = False


@dataclass(frozen=True)
class Decision:
    """A mode request judged: ``result`` (MAV_RESULT), ``reason`` for the STATUSTEXT, ``change`` to carry out."""

    result: int
    reason: str = ""
    change: bool = False          # True: enter the requested mode (False with ACCEPTED: already in it)

    @property
    def ok(self) -> bool:
        return self.result == ACCEPTED


def name(mode: int) -> str:
    """The firmware's name of ``mode``."""
    return MODE_NAMES.get(mode, f"mode {mode}")


def transition(current: int, requested: int, facts: Facts) -> Decision:
    """May the vehicle go from ``current`` to ``requested`` now?  Refusals say why."""
    want = name(requested)
    if requested not in REQUESTABLE:
        return Decision(DENIED, f"mode {want} cannot be requested")
    if requested == current:
        return Decision(ACCEPTED, f"already in {want}")
    if not facts.armed:
        if requested == MODE_POSITION and current == MODE_IDLE:
            # disarmed is a position hold on the ground already (and reads so): MAVSDK's offboard.stop()
            # after a landing asks for it
            return Decision(ACCEPTED, "disarmed: holding on the ground")
        return Decision(TEMPORARILY_REJECTED, f"mode {want} refused: disarmed (arm first)")
    if requested == MODE_MISSION and not facts.has_mission:
        return Decision(TEMPORARILY_REJECTED, "mode MISSION refused: no mission")
    if requested == MODE_ATTITUDE and not facts.attitude_stream:
        # the mode flies SET_ATTITUDE_TARGET; with no stream it would fall back to a hold at once
        return Decision(TEMPORARILY_REJECTED, "mode ATTITUDE refused: no attitude target stream "
                                              "(the stream itself selects the mode)")
    if requested == MODE_TAKEOFF and (not facts.on_ground or current in (MODE_LAND, MODE_RTL)):
        return Decision(TEMPORARILY_REJECTED, "mode TAKEOFF refused: already flying")
    if requested == MODE_RTL and facts.on_ground and current != MODE_TAKEOFF:
        return Decision(TEMPORARILY_REJECTED, "mode RTL refused: on the ground")
    return Decision(ACCEPTED, change=True)


def setpoint_mode(current: int, kind: str) -> tuple[int | None, str]:
    """The mode a setpoint of ``kind`` ("position" or "attitude") puts the vehicle in, or (None, reason).

    A stream that starts in a mode without a plan of its own takes over: position / velocity targets
    select OFFBOARD (a takeoff in progress keeps its mode, as before modes existed), attitude targets
    ATTITUDE.  This keeps scripts that stream setpoints without asking for a mode first working.  In
    LAND, RTL and MISSION the firmware flies its own plan: the setpoint is refused.
    """
    if current in AUTONOMOUS:
        return None, f"{kind} setpoint ignored in {name(current)} (request OFFBOARD to take over)"
    if kind == "attitude":
        return MODE_ATTITUDE, ""
    return (MODE_TAKEOFF if current == MODE_TAKEOFF else MODE_OFFBOARD), ""


def decode_do_set_mode(table: str, base_mode: float, custom: float, sub: float) -> tuple[int | None, str]:
    """``MAV_CMD_DO_SET_MODE`` param1-3 as a client of convention ``table`` sends them -> (mode, '') or (None, why).

    PX4 clients (MAVSDK) send main mode in param2 and sub mode in param3; ArduPilot-style clients
    (MAVProxy on a non-PX4 vehicle) the ArduCopter number in param2.  Both use small numbers in
    param2, so the link's convention decides (docs/ground-stations.md).  On a PX4 link a param2 of 2^16 or
    more (with param3 0) is the whole custom_mode, as AVAILABLE_MODES lists it."""
    vals = (base_mode, custom, sub)
    if not all(v == v and abs(v) != float("inf") for v in vals):
        return None, "set mode: parameters must be finite"
    if any(v != int(v) or v < 0 for v in vals):
        return None, f"set mode: {base_mode:g} {custom:g} {sub:g} are not mode numbers"
    base, main, subm = int(base_mode), int(custom), int(sub)
    if not base & CUSTOM_MODE_ENABLED:
        return None, f"set mode: base mode {base} without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED names no mode here"
    if table == TABLE_PX4:
        if main >= 1 << 16 and subm == 0 and main < 1 << 32:
            # the whole 32-bit custom_mode in param2: what a client that knows only the numbers of HEARTBEAT and
            # AVAILABLE_MODES sends (the standard-modes service sets a listed custom mode so).  PX4 main modes
            # are below 256, so this is no main mode; and the value is exact in a float32 (16 significant bits)
            return decode_set_mode(base, main)
        return _px4_mode(main, subm)
    return _copter_mode(main) if subm == 0 else (None, f"set mode: ArduCopter mode {main} has no sub mode {subm}")


def decode_set_mode(base_mode: int, custom_mode: int) -> tuple[int | None, str]:
    """The ``SET_MODE`` message (full 32-bit custom_mode): unambiguous, in either convention."""
    if not int(base_mode) & CUSTOM_MODE_ENABLED:
        return None, f"set mode: base mode {int(base_mode)} without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED names no mode here"
    custom_mode = int(custom_mode)
    if custom_mode >= 1 << 16:
        return _px4_mode((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
    return _copter_mode(custom_mode)


def decode_standard_mode(standard_mode: float) -> tuple[int | None, int, str]:
    """``MAV_CMD_DO_SET_STANDARD_MODE`` param1 -> (mode, ACCEPTED, '') or (None, MAV_RESULT, why).

    A standard mode this firmware has not (ORBIT, CRUISE, ALTITUDE_HOLD, or one added to the standard later)
    gets FAILED, as the command's definition asks; a value that is no standard mode at all (NaN, infinite,
    negative, not an integer, NON_STANDARD, beyond a uint8) is an invalid parameter: DENIED."""
    v = standard_mode
    if not (v == v and abs(v) != float("inf")) or v != int(v) or not 0 <= v <= 255:
        return None, DENIED, f"set standard mode: {v:g} is no MAV_STANDARD_MODE"
    std = int(v)
    if std == STD_NON_STANDARD:
        return None, DENIED, "set standard mode: NON_STANDARD names no mode (use DO_SET_MODE for custom modes)"
    mode = STANDARD_TO_MODE.get(std)
    if mode is None:
        return None, FAILED, (f"set standard mode: {STANDARD_NAMES.get(std, str(std))} unsupported "
                              f"(POSITION_HOLD, TAKEOFF, LAND, SAFE_RECOVERY, MISSION)")
    return mode, ACCEPTED, ""


def _px4_mode(main: int, sub: int) -> tuple[int | None, str]:
    pair = (main, sub)
    if pair in _PX4_ALIASES:
        return _PX4_ALIASES[pair], ""
    for mode in REQUESTABLE:
        if MODE_PX4[mode] == pair:
            return mode, ""
    return None, f"set mode: PX4 mode {main}.{sub} unsupported (POSCTL, OFFBOARD, AUTO.LAND, AUTO.RTL ...)"


def _copter_mode(number: int) -> tuple[int | None, str]:
    if number in _COPTER_ALIASES:
        return _COPTER_ALIASES[number], ""
    # GUIDED is both OFFBOARD and (as reported) TAKEOFF: a request for it means OFFBOARD
    for mode in (MODE_OFFBOARD, MODE_POSITION, MODE_ATTITUDE, MODE_LAND, MODE_RTL, MODE_MISSION):
        if MODE_COPTER[mode] == number:
            return mode, ""
    return None, f"set mode: ArduCopter mode {number} unsupported (GUIDED, POSHOLD, LOITER, LAND, RTL ...)"


__all__ = ["ACCEPTED", "AUTONOMOUS", "DENIED", "FAILED", "Decision", "Facts", "MODE_IDLE", "REQUESTABLE",
           "TEMPORARILY_REJECTED", "decode_do_set_mode", "decode_set_mode", "decode_standard_mode", "name",
           "setpoint_mode", "transition"]
