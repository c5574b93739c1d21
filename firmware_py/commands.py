"""What the firmware does with each message a ground station sends.

:class:`GcsHandler` takes one decoded message and the link it came on, and
answers on that link: ``COMMAND_LONG``/``COMMAND_INT`` -> ``COMMAND_ACK`` with a
``MAV_RESULT`` (and a ``STATUSTEXT`` naming the reason of any refusal), the
parameter protocol (every ``PARAM_SET`` answered by ``PARAM_VALUE``, the old
value when refused), mode changes (``MAV_CMD_DO_SET_MODE``, the ``SET_MODE``
message, in the link's custom-mode convention: :mod:`firmware_py.modes`; the MAVLink standard modes:
``AVAILABLE_MODES`` on request in the link's convention, ``MAV_CMD_DO_SET_STANDARD_MODE``, and the user's
intended mode that ``CURRENT_MODE`` reports),
offboard setpoints in the local, body and global frames, ``TIMESYNC``, and what ground stations
probe on connect: ``PING``, MAVLink-FTP (a NAK at once, :mod:`firmware_py.ftp`),
the version messages; the mission protocol (upload, download, clear, set current:
the items and their checks are :mod:`firmware_py.mission`).  The vehicle-state
decisions themselves are in :mod:`firmware_py.vehicle`; this module maps
messages onto them and results onto replies (table in docs/mavlink.md).  It
reaches the firmware only through :class:`FirmwarePort`.
"""
from __future__ import annotations

import math
from typing import Any, Protocol

from prunefc.conventions import TABLE_PX4, available_modes
from prunefc.dialect import mavlink
from prunefc.geodesy import geodetic, ned_from_geodetic
from prunefc.wallclock import WallClock

from . import ftp
from . import mission as MS
from . import modes as M
from . import vehicle as V
from .paramstore import ParamStore
from .telemetry import available_modes_messages

_m = mavlink()

CMD_ARM = _m.MAV_CMD_COMPONENT_ARM_DISARM
CMD_TAKEOFF = _m.MAV_CMD_NAV_TAKEOFF
CMD_LAND = _m.MAV_CMD_NAV_LAND
CMD_DEFORM = _m.MAV_CMD_PRUNEFC_DEFORM
CMD_SET_CONTROLLER = _m.MAV_CMD_PRUNEFC_SET_CONTROLLER
CMD_REQUEST_MESSAGE = _m.MAV_CMD_REQUEST_MESSAGE
CMD_REQUEST_CAPS = _m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
CMD_SET_INTERVAL = _m.MAV_CMD_SET_MESSAGE_INTERVAL
CMD_REQUEST_PROTOCOL = _m.MAV_CMD_REQUEST_PROTOCOL_VERSION
CMD_GET_HOME = _m.MAV_CMD_GET_HOME_POSITION
CMD_SET_HOME = _m.MAV_CMD_DO_SET_HOME
CMD_SET_MODE = _m.MAV_CMD_DO_SET_MODE
CMD_RTL = _m.MAV_CMD_NAV_RETURN_TO_LAUNCH
CMD_REPOSITION = _m.MAV_CMD_DO_REPOSITION
CMD_LAND_START = _m.MAV_CMD_DO_LAND_START
CMD_MISSION_START = _m.MAV_CMD_MISSION_START
CMD_SET_STANDARD_MODE = _m.MAV_CMD_DO_SET_STANDARD_MODE
#: commands by which the user asks for a mode: CURRENT_MODE's intended mode (arming and disarming, which ask
#: for the hold, are handled apart)
_MODE_COMMANDS = frozenset((CMD_TAKEOFF, CMD_LAND, CMD_LAND_START, CMD_RTL, CMD_SET_MODE,
                            CMD_SET_STANDARD_MODE, CMD_REPOSITION, CMD_MISSION_START))
#: the SET_MODE message is acknowledged as ArduPilot does: a COMMAND_ACK whose command is its message id
MSG_SET_MODE = _m.MAVLINK_MSG_ID_SET_MODE
#: DO_REPOSITION param2 bit: switch to the guided mode (OFFBOARD here) to fly there
REPOSITION_CHANGE_MODE = 1

MSG_HOME_POSITION = _m.MAVLINK_MSG_ID_HOME_POSITION
MSG_PROTOCOL_VERSION = _m.MAVLINK_MSG_ID_PROTOCOL_VERSION
#: what QGroundControl and MAVSDK ask for to find component metadata files (no files here: UNSUPPORTED,
#: so they move on at once); not in pymavlink's bundled common.xml, hence the numbers
MSG_COMPONENT_INFORMATION = 395
MSG_COMPONENT_METADATA = 397
#: what QGroundControl asks every vehicle for on connect and this firmware does not implement: a camera's
#: description.  UNSUPPORTED says "not here" (QGroundControl moves on: no camera); DENIED would say the
#: request itself was malformed
MSG_CAMERA_INFORMATION = _m.MAVLINK_MSG_ID_CAMERA_INFORMATION
_NOT_IMPLEMENTED = {MSG_COMPONENT_INFORMATION: "no component metadata", MSG_COMPONENT_METADATA: "no component metadata",
                    MSG_CAMERA_INFORMATION: "no camera"}
#: the standard-modes list: REQUEST_MESSAGE param2 is the 1-based mode index, 0 for all (QGroundControl asks for
#: index 1 on connect, then each next one until mode_index reaches number_modes)
MSG_AVAILABLE_MODES = _m.MAVLINK_MSG_ID_AVAILABLE_MODES
MSG_CURRENT_MODE = _m.MAVLINK_MSG_ID_CURRENT_MODE

#: COMMAND_INT frames of DO_SET_HOME: altitude above mean sea level, or relative to the current home
_FRAMES_AMSL = (_m.MAV_FRAME_GLOBAL, _m.MAV_FRAME_GLOBAL_INT)
_FRAMES_RELATIVE = (_m.MAV_FRAME_GLOBAL_RELATIVE_ALT, _m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
#: a home farther than this from the local origin is refused: the flat-earth conversion (prunefc.geodesy)
#: is good to centimetres within kilometres, not beyond
HOME_MAX_OFFSET_M = 10_000.0

#: type_mask bits of SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT (POSITION_TARGET_TYPEMASK)
PT_IGNORE_X, PT_IGNORE_Y, PT_IGNORE_Z = 1, 2, 4
PT_IGNORE_VX, PT_IGNORE_VY, PT_IGNORE_VZ = 8, 16, 32
PT_IGNORE_YAW = 1024
PT_IGNORE_YAW_RATE = 2048
#: local frames of SET_POSITION_TARGET_LOCAL_NED: positions in BODY_* and LOCAL_OFFSET_NED are offsets from
#: the vehicle's position (BODY_*: x forward, y right, rotated by the heading), velocities in BODY_* are
#: rotated by the heading too
FRAME_LOCAL_NED = _m.MAV_FRAME_LOCAL_NED
FRAME_LOCAL_OFFSET_NED = _m.MAV_FRAME_LOCAL_OFFSET_NED
FRAMES_BODY = (_m.MAV_FRAME_BODY_NED, _m.MAV_FRAME_BODY_OFFSET_NED, _m.MAV_FRAME_BODY_FRD)
FRAMES_LOCAL = (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, *FRAMES_BODY)
#: type_mask bits of SET_ATTITUDE_TARGET (ATTITUDE_TARGET_TYPEMASK)
AT_IGNORE_THRUST = 64
AT_IGNORE_ATTITUDE = 128

SEV_INFO = _m.MAV_SEVERITY_INFO
SEV_WARNING = _m.MAV_SEVERITY_WARNING
SEV_ERROR = _m.MAV_SEVERITY_ERROR

#: setpoint streams repeat: say why they are refused at most this often (wall seconds) per message type
_STREAM_NOTICE_S = 1.0


class FirmwarePort(Protocol):
    """What the GCS handler may use of the firmware: who it is, what it commands, and its outputs.

    ``vehicle`` takes the flight requests (arm, takeoff, setpoints ...); ``params`` is read
    here and changed only through :meth:`set_param`.  Links, scheduler, core and plant
    state stay out of reach.
    """

    sysid: int
    compid: int
    vehicle: V.Vehicle
    params: ParamStore

    def now_us(self) -> int:
        """The firmware clock."""
        ...

    def set_param(self, name: str, value: float) -> tuple[bool, str]:
        """PARAM_SET under the firmware's policy: (applied, reason)."""
        ...

    def set_controller(self, controller: float, kernels: float) -> V.Outcome:
        """MAV_CMD_PRUNEFC_SET_CONTROLLER."""
        ...

    def queue_param_list(self, link: Any) -> None:
        """Stream every PARAM_VALUE to ``link``."""
        ...

    def set_interval(self, msg_id: int, interval_us: float) -> tuple[bool, str]:
        """SET_MESSAGE_INTERVAL of one stream."""
        ...

    def request(self, msg_id: int) -> list | None:
        """Message ``msg_id`` built now, reflecting everything handled so far (None: no such message)."""
        ...

    def statustext(self, text: str, severity: int = SEV_INFO, link: Any = None) -> None:
        """STATUSTEXT to every GCS."""
        ...

    def broadcast(self, msg: Any) -> None:
        """Send ``msg`` on every GCS link."""
        ...

    def broadcast_message(self, msg_id: int) -> None:
        """Build message ``msg_id`` now and send it on every GCS link (nothing if it has no content yet)."""
        ...

    def for_link(self, link: Any, msg: Any) -> Any:
        """``msg`` as ``link`` speaks it (a HEARTBEAT carries the mode in the link's custom-mode convention)."""
        ...


def _f(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


class GcsHandler:
    """Dispatches GCS messages onto the firmware; ``wall`` paces the notices of refused setpoint streams."""

    def __init__(self, fw: FirmwarePort, wall: WallClock) -> None:
        self.fw = fw
        self._wall = wall
        self.refused_setpoints = 0
        self.commands_handled = 0
        self.notice_interval_s = _STREAM_NOTICE_S
        self._last_notice: dict[str, float] = {}
        self._upload_link: Any = None
        self._upload_peer: tuple[int, int] = (0, 0)
        #: (the mode the user last commanded, the vehicle's failsafe count then): CURRENT_MODE's intention
        self._intent: tuple[int, int] | None = None
        self._intent_asked = False
        self._handlers = {
            "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int,
            "PARAM_REQUEST_LIST": self._param_request_list,
            "PARAM_REQUEST_READ": self._param_request_read,
            "PARAM_SET": self._param_set,
            "SET_POSITION_TARGET_LOCAL_NED": self._set_position_target,
            "SET_POSITION_TARGET_GLOBAL_INT": self._set_position_target_global,
            "SET_ATTITUDE_TARGET": self._set_attitude_target,
            "SET_MODE": self._set_mode_message,
            "PRUNEFC_DEFORM_SETPOINT": self._deform_setpoint,
            "TIMESYNC": self._timesync,
            "HEARTBEAT": self._heartbeat,
            "PING": self._ping,
            "FILE_TRANSFER_PROTOCOL": self._file_transfer,
            "MISSION_REQUEST_LIST": self._mission_request_list,
            "MISSION_COUNT": self._mission_count,
            "MISSION_ITEM_INT": self._mission_item_int,
            "MISSION_ITEM": self._mission_item,
            "MISSION_REQUEST_INT": self._mission_request,
            "MISSION_REQUEST": self._mission_request,
            "MISSION_CLEAR_ALL": self._mission_clear_all,
            "MISSION_SET_CURRENT": self._mission_set_current,
            "MISSION_ACK": self._mission_ack_received,
            # REQUEST_DATA_STREAM (MAVProxy sends it on connect) is ignored on purpose: it has no answer in
            # the protocol, and its rate groups would change every client's streams; SET_MESSAGE_INTERVAL does
        }

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.fw.sysid) and tc in (0, self.fw.compid)

    def handle(self, link, msg) -> None:
        """Act on one message from ``link``; unknown types are ignored (they are valid MAVLink).

        A mode the message changed (or a mode request it carried) is what the user intends; every GCS hears
        the new CURRENT_MODE at once."""
        fn = self._handlers.get(msg.get_type())
        if fn is None or not self._for_us(msg):
            return
        veh = self.fw.vehicle
        before = veh.mode
        fn(link, msg)
        if veh.mode != before or self._intent_asked:
            self._intent_asked = False
            intended = self.intended_mode()
            self._intent = (veh.mode, veh.failsafes)
            if veh.mode != before or intended != veh.mode:
                self.fw.broadcast_message(MSG_CURRENT_MODE)

    def intended_mode(self) -> int:
        """The mode the user last commanded (CURRENT_MODE.intended_custom_mode), in the firmware's numbers.

        The vehicle's own mode unless a failsafe has acted since that command: a takeoff that ends in a hold
        or a landing that ends disarmed is what was asked for, a failsafe hold or landing is not."""
        veh = self.fw.vehicle
        if self._intent is None or veh.failsafes == self._intent[1]:
            return veh.mode
        return self._intent[0]

    # --- replies -----------------------------------------------------------------------------------
    def _ack(self, link, msg, result: int, reason: str = "") -> None:
        if reason:
            self.fw.statustext(reason, SEV_WARNING if result != V.ACCEPTED else SEV_INFO, link)
        link.send(_m.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                 msg.get_srcComponent()))

    def _stream_notice(self, kind: str, reason: str, link) -> None:
        self.refused_setpoints += 1
        now = self._wall.monotonic()
        if now - self._last_notice.get(kind, -1e9) >= self.notice_interval_s:
            self._last_notice[kind] = now
            self.fw.statustext(reason, SEV_WARNING, link)

    # --- commands ----------------------------------------------------------------------------------
    def _command_long(self, link, msg) -> None:
        p = [_f(msg.param1), _f(msg.param2), _f(msg.param3), _f(msg.param4), _f(msg.param5), _f(msg.param6),
             _f(msg.param7)]
        self._command(link, msg, p)

    def _command_int(self, link, msg) -> None:
        # x, y are latitude and longitude in degE7 in COMMAND_INT (DO_SET_HOME reads them so), z is param7
        p = [_f(msg.param1), _f(msg.param2), _f(msg.param3), _f(msg.param4), float(msg.x) * 1e-7,
             float(msg.y) * 1e-7, _f(msg.z)]
        self._command(link, msg, p, frame=int(msg.frame))

    def _command(self, link, msg, p: list[float], frame: int | None = None) -> None:
        self.commands_handled += 1
        cmd = msg.command
        veh = self.fw.vehicle
        if cmd == CMD_ARM:
            if p[0] == 1.0:
                out = veh.arm(force=(p[1] == V.FORCE_DISARM_MAGIC))
            elif p[0] == 0.0:
                out = veh.disarm(force=(p[1] == V.FORCE_DISARM_MAGIC))
            else:
                out = V.Outcome(V.DENIED, f"arm/disarm: param1 must be 1 or 0, got {p[0]:g}")
            self._intent_asked = out.ok          # armed or disarmed, the user asks for the hold (IDLE)
            self._ack(link, msg, out.result, out.reason if not out.ok or "forced" in out.reason else "")
            return
        if cmd == CMD_TAKEOFF:
            out = veh.takeoff(p[6], p[3])
        elif cmd in (CMD_LAND, CMD_LAND_START):
            # DO_LAND_START (MAVProxy's `land`) jumps to a mission's landing; with no missions: land here
            out = veh.land(self.fw.now_us())
        elif cmd == CMD_RTL:
            out = veh.return_to_launch(self.fw.now_us())
        elif cmd == CMD_SET_MODE:
            mode, why = M.decode_do_set_mode(getattr(link, "mode_table", TABLE_PX4), p[0], p[1], p[2])
            out = V.Outcome(V.DENIED, why) if mode is None else veh.set_mode(mode, self.fw.now_us())
        elif cmd == CMD_SET_STANDARD_MODE:
            mode, result, why = M.decode_standard_mode(p[0])
            out = V.Outcome(result, why) if mode is None else veh.set_mode(mode, self.fw.now_us())
        elif cmd == CMD_REPOSITION:
            out = self._reposition(p, frame)
        elif cmd == CMD_MISSION_START:
            out = self._mission_start(p)
        elif cmd == CMD_DEFORM:
            out = veh.deform(p[0], p[1], p[2])
        elif cmd == CMD_SET_CONTROLLER:
            # kernels NaN: unchanged, as -1 (MAVSDK sends NaN for every parameter it does not set)
            out = self.fw.set_controller(p[0], -1.0 if math.isnan(p[1]) else p[1])
        elif cmd == CMD_REQUEST_MESSAGE:
            out = self._request_message(link, p[0], p[1])
        elif cmd == CMD_REQUEST_CAPS:
            # param1 is "1: request autopilot version"; NaN (unset) asks the same
            out = self._request_message(link, float(_m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)) \
                if p[0] == 1.0 or math.isnan(p[0]) else V.Outcome(V.ACCEPTED)
        elif cmd == CMD_REQUEST_PROTOCOL:
            out = self._request_message(link, float(MSG_PROTOCOL_VERSION))
        elif cmd == CMD_GET_HOME:
            out = self._request_message(link, float(MSG_HOME_POSITION))
        elif cmd == CMD_SET_HOME:
            out = self._set_home(p, frame)
            if out.ok:
                self.fw.broadcast_message(MSG_HOME_POSITION)   # every GCS sees the new home at once
        elif cmd == CMD_SET_INTERVAL:
            if not math.isfinite(p[0]) or not math.isfinite(p[1]):
                out = V.Outcome(V.DENIED, "set interval: non-finite parameter")
            elif p[0] != round(p[0]) or p[0] < 0:
                # int() would truncate 30.5 to a real stream id: a non-integer id names no message
                out = V.Outcome(V.DENIED, f"set interval: message id {p[0]:g} is not an integer")
            else:
                ok, reason = self.fw.set_interval(int(p[0]), p[1])
                out = V.Outcome(V.ACCEPTED if ok else V.DENIED, "" if ok else f"set interval refused: {reason}")
        else:
            out = V.Outcome(V.UNSUPPORTED, f"command {cmd} unsupported")
        if out.ok and cmd in _MODE_COMMANDS:
            self._intent_asked = True
        self._ack(link, msg, out.result, out.reason if not out.ok else "")

    def _request_message(self, link, msg_id: float, param2: float = 0.0) -> V.Outcome:
        if not math.isfinite(msg_id) or msg_id != round(msg_id) or msg_id < 0:
            return V.Outcome(V.DENIED, f"request message: bad id {msg_id:g}")
        if int(msg_id) == MSG_AVAILABLE_MODES:
            return self._available_modes(link, param2)
        if int(msg_id) in _NOT_IMPLEMENTED:
            return V.Outcome(V.UNSUPPORTED, f"request message: {int(msg_id)} unsupported "
                                            f"({_NOT_IMPLEMENTED[int(msg_id)]})")
        msgs = self.fw.request(int(msg_id))
        if msgs is None:
            return V.Outcome(V.DENIED, f"request message: {int(msg_id)} not available")
        if not msgs:
            # a message of this firmware that has no content yet (no plant state, no home, no fix)
            return V.Outcome(V.TEMPORARILY_REJECTED, f"request message: {int(msg_id)} not known yet")
        for m in msgs:
            link.send(self.fw.for_link(link, m))
        return V.Outcome(V.ACCEPTED)

    def _available_modes(self, link, index: float) -> V.Outcome:
        """REQUEST_MESSAGE(AVAILABLE_MODES, index): mode ``index`` (1-based) or all (0) as ``link`` numbers them.

        Each link lists its modes in its own custom-mode convention, the one its HEARTBEAT speaks
        (prunefc.conventions.available_modes).  NaN is "not given" (MAVSDK's unused parameters): all."""
        table = getattr(link, "mode_table", TABLE_PX4)
        n = len(available_modes(table))
        if math.isnan(index):
            index = 0.0
        if math.isinf(index) or index != round(index) or index < 0:
            return V.Outcome(V.DENIED, f"request AVAILABLE_MODES: mode index {index:g} is no index "
                                       f"(1..{n}, or 0 for all)")
        if index > n:
            return V.Outcome(V.DENIED, f"request AVAILABLE_MODES: no mode {int(index)} (this link has "
                                       f"{n}: 1..{n}, or 0 for all)")
        for m in available_modes_messages(table, int(index)):
            link.send(m)
        return V.Outcome(V.ACCEPTED)

    def _global_to_local(self, lat: float | None, lon: float | None, alt: float | None,
                         frame: int | None) -> tuple[tuple, str]:
        """Latitude/longitude (deg) and altitude (m; AMSL, or above home in a RELATIVE_ALT frame) -> local NED.

        A None stays None (that axis is not given); the reason is non-empty when the point is refused."""
        veh = self.fw.vehicle
        if frame is not None and frame in _FRAMES_RELATIVE and alt is not None:
            alt = alt + geodetic(*veh.home)[2]
        elif frame is not None and frame not in _FRAMES_AMSL and frame not in _FRAMES_RELATIVE:
            return (None, None, None), f"frame {frame} unsupported (GLOBAL, GLOBAL_RELATIVE_ALT and their _INT)"
        for v in (lat, lon, alt):
            if v is not None and not math.isfinite(v):
                return (None, None, None), "non-finite field"
        if (lat is not None and not -90.0 <= lat <= 90.0) or (lon is not None and not -180.0 <= lon <= 180.0):
            return (None, None, None), f"{lat}, {lon} is no latitude, longitude"
        n, e, d = ned_from_geodetic(0.0 if lat is None else lat, 0.0 if lon is None else lon,
                                    0.0 if alt is None else alt)
        out = (None if lat is None else n, None if lon is None else e, None if alt is None else d)
        if any(v is not None and abs(v) > HOME_MAX_OFFSET_M for v in out):
            return (None, None, None), f"beyond {HOME_MAX_OFFSET_M / 1000:g} km from the local origin"
        return out, ""

    def _reposition(self, p: list[float], frame: int | None) -> V.Outcome:
        """MAV_CMD_DO_REPOSITION (MAVProxy's `guided`): fly to lat (p5), lon (p6), alt (p7), yaw p4 deg (NaN: keep).

        NaN latitude, longitude or altitude keeps that coordinate (COMMAND_LONG: altitude above mean sea level)."""
        veh = self.fw.vehicle
        flags = p[1]
        if not math.isfinite(flags) or flags != round(flags) or flags < 0:
            return V.Outcome(V.DENIED, f"reposition refused: param2 flags {flags:g} are not a bit mask")
        if math.isinf(p[3]):
            return V.Outcome(V.DENIED, "reposition refused: yaw not finite")
        given = [None if math.isnan(v) else v for v in (p[4], p[5], p[6])]
        (x, y, z), why = self._global_to_local(*given, frame)
        if why:
            return V.Outcome(V.DENIED, "reposition refused: " + why)
        yaw = None if math.isnan(p[3]) else math.radians(p[3])
        return veh.reposition((x, y, z), yaw, bool(int(flags) & REPOSITION_CHANGE_MODE), self.fw.now_us())

    def _mission_start(self, p: list[float]) -> V.Outcome:
        """MAV_CMD_MISSION_START: fly the mission from item param1 (NaN: the current item); param2 is not read."""
        veh = self.fw.vehicle
        first = p[0]
        if math.isinf(first) or (not math.isnan(first) and (first != round(first) or first < 0)):
            return V.Outcome(V.DENIED, f"mission start refused: first item {first:g} is no item number")
        if not len(self.missions):
            return V.Outcome(V.TEMPORARILY_REJECTED, "mission start refused: no mission")
        if not math.isnan(first) and first >= len(self.missions):
            return V.Outcome(V.DENIED, f"mission start refused: first item {first:g} is not in the mission "
                                       f"of {len(self.missions)} items")
        before = self.missions.current
        if not math.isnan(first):
            self.missions.current = int(first)
        out = veh.set_mode(M.MODE_MISSION, self.fw.now_us())
        if out.ok and out.reason.startswith("already"):
            out = veh.start_mission(self.fw.now_us())    # already flying it: start again from the item
        if not out.ok:
            self.missions.current = before
        return out

    def _set_home(self, p: list[float], frame: int | None) -> V.Outcome:
        """MAV_CMD_DO_SET_HOME: param1 1 = here; else latitude, longitude (params 5, 6) and altitude (param 7)."""
        veh = self.fw.vehicle
        if p[0] == 1.0:
            return veh.set_home(None)
        if p[0] != 0.0:
            return V.Outcome(V.DENIED, f"set home: param1 must be 1 (here) or 0 (the given point), got {p[0]:g}")
        lat, lon, alt = p[4], p[5], p[6]
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)):
            return V.Outcome(V.DENIED, "set home: latitude, longitude and altitude are required")
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return V.Outcome(V.DENIED, f"set home: {lat:g}, {lon:g} is no latitude, longitude")
        if frame is not None and frame in _FRAMES_RELATIVE:
            alt += geodetic(*veh.home)[2]
        elif frame is not None and frame not in _FRAMES_AMSL:
            return V.Outcome(V.DENIED, f"set home: frame {frame} unsupported (GLOBAL or GLOBAL_RELATIVE_ALT)")
        north, east, down = ned_from_geodetic(lat, lon, alt)
        # a longitude difference across the antimeridian, or a point half the earth away, is not "near"
        if math.hypot(north, east) > HOME_MAX_OFFSET_M or abs(down) > HOME_MAX_OFFSET_M:
            return V.Outcome(V.DENIED, f"set home: {math.hypot(north, east) / 1000:.0f} km from the local origin, "
                                       f"beyond {HOME_MAX_OFFSET_M / 1000:g} km")
        return veh.set_home((north, east, down))

    # --- parameters --------------------------------------------------------------------------------
    def param_value(self, name: str):
        """The PARAM_VALUE message of one parameter (live value, float32 on the wire)."""
        store = self.fw.params
        return _m.MAVLink_param_value_message(name.encode(), store.get(name), store.mav_type(name), len(store),
                                              store.index(name))

    def _param_request_list(self, link, msg) -> None:
        self.fw.queue_param_list(link)

    def _param_request_read(self, link, msg) -> None:
        store = self.fw.params
        if msg.param_index >= 0:
            name = store.name_at(msg.param_index)
        else:
            name = _param_name(msg.param_id)
            name = name if name in store else None
        if name is None:
            self._param_error(link, msg, msg.param_index, _m.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                              f"param read: no parameter {_param_name(msg.param_id) or msg.param_index}")
            return
        link.send(self.param_value(name))

    def _param_set(self, link, msg) -> None:
        store = self.fw.params
        name = _param_name(msg.param_id)
        if name not in store:
            self._param_error(link, msg, -1, _m.MAV_PARAM_ERROR_DOES_NOT_EXIST, f"param set: no parameter {name}")
            return
        ok, reason = self.fw.set_param(name, _f(msg.param_value))
        if reason:
            # refused (warning), or applied but not persisted (error: it will not survive a restart)
            self.fw.statustext(reason, SEV_WARNING if not ok else SEV_ERROR, link)
        # always answer with the value now in force (the old one when refused), to every GCS
        self.fw.broadcast(self.param_value(name))

    def _param_error(self, link, msg, index: int, error: int, reason: str) -> None:
        self.fw.statustext(reason, SEV_WARNING, link)
        link.send(_m.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                 bytes(msg.param_id, "ascii", "replace")[:16]
                                                 if isinstance(msg.param_id, str) else bytes(msg.param_id)[:16],
                                                 index, error))

    # --- setpoints ---------------------------------------------------------------------------------
    def _set_position_target(self, link, msg) -> None:
        frame = msg.coordinate_frame
        if frame not in FRAMES_LOCAL:
            self._stream_notice("pos", f"setpoint rejected: frame {frame} unsupported (LOCAL_NED 1, LOCAL_OFFSET_NED 7, "
                                       f"BODY_NED 8, BODY_OFFSET_NED 9, BODY_FRD 12)", link)
            return
        mask = msg.type_mask
        pos = _masked(mask, (PT_IGNORE_X, PT_IGNORE_Y, PT_IGNORE_Z), (msg.x, msg.y, msg.z))
        vel = _masked(mask, (PT_IGNORE_VX, PT_IGNORE_VY, PT_IGNORE_VZ), (msg.vx, msg.vy, msg.vz))
        (yaw,) = _masked(mask, (PT_IGNORE_YAW,), (msg.yaw,))
        (yaw_rate,) = _masked(mask, (PT_IGNORE_YAW_RATE,), (msg.yaw_rate,))
        veh = self.fw.vehicle
        if frame != FRAME_LOCAL_NED:
            pos, vel, yaw = _local_from_frame(frame, pos, vel, yaw, veh.pos, veh.yaw)
        self._offboard(link, pos, vel, yaw, yaw_rate)

    def _set_position_target_global(self, link, msg) -> None:
        mask = msg.type_mask
        lat, lon, alt = _masked(mask, (PT_IGNORE_X, PT_IGNORE_Y, PT_IGNORE_Z),
                                (msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt))
        pos, why = self._global_to_local(lat, lon, alt, int(msg.coordinate_frame))
        if why:
            self._stream_notice("pos", "setpoint rejected: " + why, link)
            return
        vel = _masked(mask, (PT_IGNORE_VX, PT_IGNORE_VY, PT_IGNORE_VZ), (msg.vx, msg.vy, msg.vz))
        (yaw,) = _masked(mask, (PT_IGNORE_YAW,), (msg.yaw,))
        (yaw_rate,) = _masked(mask, (PT_IGNORE_YAW_RATE,), (msg.yaw_rate,))
        self._offboard(link, pos, vel, yaw, yaw_rate)

    def _offboard(self, link, pos, vel, yaw, yaw_rate) -> None:
        veh = self.fw.vehicle
        before = (veh.target_pos, veh.target_yaw, veh.mode, veh.target_vel)
        out = veh.offboard_setpoint(pos, vel, yaw, yaw_rate, self.fw.now_us())
        if not out.ok:
            self._stream_notice("pos", out.reason, link)
        elif (veh.target_pos, veh.target_yaw, veh.mode, veh.target_vel) != before:
            self._echo(link, _m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)

    def _set_mode_message(self, link, msg) -> None:
        """SET_MODE (deprecated but still sent by some clients): the full custom_mode, acknowledged as ArduPilot does."""
        mode, why = M.decode_set_mode(msg.base_mode, msg.custom_mode)
        veh = self.fw.vehicle
        out = V.Outcome(V.DENIED, why) if mode is None else veh.set_mode(mode, self.fw.now_us())
        if not out.ok:
            self.fw.statustext(out.reason, SEV_WARNING, link)
        else:
            self._intent_asked = True
        link.send(_m.MAVLink_command_ack_message(MSG_SET_MODE, out.result, 0, 0, msg.get_srcSystem(),
                                                 msg.get_srcComponent()))

    def _set_attitude_target(self, link, msg) -> None:
        mask = msg.type_mask
        if mask & AT_IGNORE_ATTITUDE:
            self._stream_notice("att", "attitude target rejected: body-rate targets unsupported", link)
            return
        veh = self.fw.vehicle
        thrust = veh.hover_thrust_fraction() if mask & AT_IGNORE_THRUST else _f(msg.thrust)
        before = (veh.target_att, veh.mode)
        out = veh.attitude_setpoint([_f(v) for v in msg.q], thrust, self.fw.params.get("FC_TILT_MAX"),
                                    self.fw.now_us())
        if not out.ok:
            self._stream_notice("att", out.reason, link)
        elif (veh.target_att, veh.mode) != before:
            self._echo(link, _m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)   # ATTITUDE_TARGET in attitude mode

    def _deform_setpoint(self, link, msg) -> None:
        out = self.fw.vehicle.deform_setpoint(int(msg.arm_mask), [_f(v) for v in msg.length],
                                              [_f(v) for v in msg.fold])
        if not out.ok:
            # a stream like the other setpoints: say why at most once per second, count every refusal
            # (one STATUSTEXT per refused datagram would let a flood multiply itself on every link)
            self._stream_notice("deform", out.reason, link)
        else:
            self._echo(link, _m.MAVLINK_MSG_ID_PRUNEFC_DEFORM_STATUS)

    def _echo(self, link, msg_id: int) -> None:
        """Report an accepted, changed target at once on the sender's link.

        Telemetry runs on plant time, so while the plant holds (a runner applying
        an event at a defined tick) nothing periodic is sent; the echo tells the
        runner its setpoint is in force before it releases the plant.
        """
        for m in self.fw.request(msg_id) or []:
            link.send(self.fw.for_link(link, m))

    def _heartbeat(self, link, msg) -> None:
        # a ground station's heartbeat (not another autopilot's): the GCS-lost failsafe watches these
        if msg.get_srcSystem() != self.fw.sysid and msg.type in (_m.MAV_TYPE_GCS, _m.MAV_TYPE_ONBOARD_CONTROLLER):
            self.fw.vehicle.gcs_heartbeat(self.fw.now_us())

    # --- what clients probe on connect ------------------------------------------------------------
    def _ping(self, link, msg) -> None:
        # a request has target 0/0; anything else is an answer to somebody's ping
        if msg.target_system != 0 or msg.target_component != 0:
            return
        link.send(_m.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def _file_transfer(self, link, msg) -> None:
        payload = ftp.reply(msg.payload)
        if payload is not None:
            link.send(_m.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                payload))

    # --- missions --------------------------------------------------------------------------------
    def mission_limits(self) -> MS.Limits:
        """What a deform item may ask of this airframe, and how far from home a point may be."""
        af = self.fw.vehicle.airframe
        return MS.Limits(af.arm_length_min, af.arm_length_max, af.fold_min_deg, af.fold_max_deg, HOME_MAX_OFFSET_M)

    @property
    def missions(self) -> MS.MissionStore:
        """The mission in force and the upload in progress (the vehicle's: it flies it)."""
        return self.fw.vehicle.missions

    def mission_to_local(self, lat: float, lon: float, alt: float, relative: bool) -> tuple[float, float, float]:
        """A mission item's global point -> local NED (relative altitudes are above home)."""
        return self.fw.vehicle.mission_to_local(lat, lon, alt, relative)

    def _mission_ack(self, link, msg, result: int, mission_type: int = MS.TYPE_MISSION, reason: str = "") -> None:
        """MISSION_ACK ``result`` to the sender of ``msg``, with a STATUSTEXT of ``reason`` when given."""
        if reason:
            self.fw.statustext(reason, SEV_INFO if result == MS.ACCEPTED else SEV_WARNING, link)
        link.send(_m.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result, mission_type))

    def _other_type(self, link, msg, what: str) -> bool:
        """Fence and rally lists are not stored: True (and refused, or counted empty) when ``msg`` is about them."""
        mt = int(getattr(msg, "mission_type", MS.TYPE_MISSION))
        if mt == MS.TYPE_MISSION:
            return False
        if what == "list":
            # an empty fence or rally list is an answer a client accepts, where a refusal reads as a failure
            link.send(_m.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0, mt))
        elif what == "clear" and mt == MS.TYPE_ALL:
            return False                       # "clear everything": the mission is all there is
        else:
            self._mission_ack(link, msg, MS.UNSUPPORTED, mt, f"mission type {mt} unsupported (missions only)")
        return True

    def _mission_request_list(self, link, msg) -> None:
        if self._other_type(link, msg, "list"):
            return
        link.send(_m.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                   len(self.missions), MS.TYPE_MISSION))

    def _mission_request(self, link, msg) -> None:
        """MISSION_REQUEST_INT, and the legacy MISSION_REQUEST, answered with MISSION_ITEM_INT as PX4 does."""
        if self._other_type(link, msg, "request"):
            return
        item = self.missions.item(int(msg.seq))
        if item is None:
            self._mission_ack(link, msg, MS.INVALID_SEQUENCE, reason=f"mission request: no item {msg.seq} "
                                                                     f"(mission of {len(self.missions)})")
            return
        link.send(_m.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), item.seq, item.frame, item.command, item.current,
            item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
            MS.TYPE_MISSION))

    def _mission_count(self, link, msg) -> None:
        if self._other_type(link, msg, "count"):
            return
        if self.fw.vehicle.mode == M.MODE_MISSION:
            # the mission being flown is not replaced under the vehicle: switch mode, then upload
            self._mission_ack(link, msg, MS.DENIED, reason="mission upload refused while flying the mission")
            return
        if self.missions.upload is not None:
            self.fw.statustext("mission upload restarted: the previous one is abandoned", SEV_WARNING, link)
        self._upload_link, self._upload_peer = link, (msg.get_srcSystem(), msg.get_srcComponent())
        reply = self.missions.begin_upload(int(msg.count), self.mission_to_local, self.mission_limits(),
                                           self._wall.monotonic())
        self._mission_reply(link, reply)

    def _mission_item_int(self, link, msg) -> None:
        self._mission_item_in(link, msg, int(msg.x), int(msg.y))

    def _mission_item(self, link, msg) -> None:
        """The legacy float MISSION_ITEM: its x, y as MISSION_ITEM_INT would carry them."""
        scale = MS.LOCAL_SCALE if msg.frame == MS.FRAME_LOCAL_NED else 1e7
        x, y = _f(msg.x) * scale, _f(msg.y) * scale
        if not (math.isfinite(x) and math.isfinite(y)) or abs(x) >= 2 ** 31 or abs(y) >= 2 ** 31:
            self._mission_item_bad(link, msg, MS.invalid_param(5), "x or y not finite or out of range")
            return
        self._mission_item_in(link, msg, int(round(x)), int(round(y)))

    def _mission_item_bad(self, link, msg, result: int, why: str) -> None:
        if self.missions.upload is None:
            return
        self.missions.upload = None
        self._mission_ack(link, msg, result, reason=f"mission item {msg.seq} refused: {why}")

    def _mission_item_in(self, link, msg, x: int, y: int) -> None:
        if self._other_type(link, msg, "item"):
            return
        if self.missions.upload is None or link is not self._upload_link:
            return      # not asked for (a late duplicate, or another GCS): the protocol ignores it
        item = MS.MissionItem(int(msg.seq), int(msg.frame), int(msg.command), int(msg.current),
                              int(msg.autocontinue), _f(msg.param1), _f(msg.param2), _f(msg.param3),
                              _f(msg.param4), x, y, _f(msg.z))
        self._mission_reply(link, self.missions.on_item(item, self._wall.monotonic()))

    def _mission_reply(self, link, reply: MS.Reply | None) -> None:
        if reply is None:
            return
        ts, tc = self._upload_peer
        if reply.request_seq is not None:
            if reply.reason:
                # a duplicate or skipped item: said at most once a second, as GCS retransmissions come in bursts
                self._stream_notice("mission", reply.reason, link)
            link.send(_m.MAVLink_mission_request_int_message(ts, tc, reply.request_seq, MS.TYPE_MISSION))
        if reply.ack is not None:
            if reply.reason:
                self.fw.statustext(reply.reason, SEV_INFO if reply.ack == MS.ACCEPTED else SEV_WARNING, link)
            link.send(_m.MAVLink_mission_ack_message(ts, tc, reply.ack, MS.TYPE_MISSION))
            if reply.ack == MS.ACCEPTED:
                self._mission_current(None)

    def poll_missions(self) -> None:
        """Re-request a lost upload item after the protocol's timeout (called on every GCS service)."""
        if self.missions.upload is not None:
            self._mission_reply(self._upload_link, self.missions.poll(self._wall.monotonic()))

    def _mission_clear_all(self, link, msg) -> None:
        if self._other_type(link, msg, "clear"):
            return
        if self.fw.vehicle.mode == M.MODE_MISSION:
            self._mission_ack(link, msg, MS.DENIED, reason="mission clear refused while flying the mission")
            return
        self.missions.upload = None
        self.missions.clear()
        self._mission_ack(link, msg, MS.ACCEPTED)
        self._mission_current(None)

    def _mission_set_current(self, link, msg) -> None:
        ok, why = self.missions.set_current(int(msg.seq))
        if not ok:
            self.fw.statustext(why, SEV_WARNING, link)
            self._mission_current(link)        # the current item as it stands: what the GCS must show
            return
        veh = self.fw.vehicle
        if veh.mode == M.MODE_MISSION:
            veh.start_mission(self.fw.now_us())    # flying: go on from the new item at once
        self._mission_current(None)

    def _mission_current(self, link) -> None:
        """MISSION_CURRENT now: to ``link``, or to every GCS when None."""
        msg = self.mission_current_message()
        if link is None:
            self.fw.broadcast(msg)
        else:
            link.send(msg)

    def mission_current_message(self):
        """MISSION_CURRENT of the mission in force (telemetry streams it)."""
        return _m.MAVLink_mission_current_message(self.missions.current, len(self.missions))

    def _mission_ack_received(self, link, msg) -> None:
        # a GCS's MISSION_ACK ends its download: the vehicle keeps no download state, so nothing to do
        return

    # --- time --------------------------------------------------------------------------------------
    def _timesync(self, link, msg) -> None:
        if msg.tc1 != 0:
            return  # a reply to someone else's request
        now_ns = self.fw.now_us() * 1000
        link.send(_m.MAVLink_timesync_message(now_ns, msg.ts1))


def _masked(mask: int, bits: tuple[int, ...], values) -> tuple:
    """Each value whose ignore bit is clear in ``mask`` (as a float), else None."""
    return tuple(None if mask & b else _f(v) for b, v in zip(bits, values))


def _local_from_frame(frame: int, pos, vel, yaw, here, heading: float) -> tuple[tuple, tuple, float | None]:
    """A target in LOCAL_OFFSET_NED or a BODY_* frame -> local NED, about position ``here`` and ``heading``.

    Positions are offsets from where the vehicle is; in the body frames x is forward and y right, turned by
    the heading only (roll and pitch are small in position flight), and yaw is relative to the heading."""
    if frame == FRAME_LOCAL_OFFSET_NED:
        return tuple(None if p is None else h + p for p, h in zip(pos, here)), vel, yaw
    c, s = math.cos(heading), math.sin(heading)

    def turn(v):
        if v[0] is None and v[1] is None:
            return v
        fx, fy = v[0] or 0.0, v[1] or 0.0          # one horizontal axis given: the other is 0 in the body
        return (c * fx - s * fy, s * fx + c * fy, v[2])

    pn = turn(pos)
    pos_ned = tuple(None if p is None else h + p for p, h in zip(pn, here))
    return pos_ned, turn(vel), None if yaw is None else heading + yaw


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
