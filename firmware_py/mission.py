"""Mission storage and the MAVLink mission protocol's state machines, as pure code (no I/O, no clock).

A mission is a list of :class:`MissionItem` kept exactly as a ground station sent
it (so a download returns what was uploaded, bit for bit).  :func:`check_item`
decides whether an item can be flown and names the ``MAV_MISSION_RESULT`` of a
refusal; :class:`Upload` follows the upload's sequence
(https://mavlink.io/en/services/mission.html) one message at a time and returns
what to send, the caller passing the time in seconds, so that the retry of a
lost item request is decided here but clocked and sent by the caller
(:mod:`firmware_py.commands`).  A download needs no state on the vehicle: each
request is answered from the store.  :class:`MissionStore` holds the mission in
force; an upload replaces it only when its last item was accepted, so a
refused or abandoned upload leaves the old mission as it was.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from prunefc.dialect import mavlink

_m = mavlink()

# --- MAV_MISSION_RESULT -------------------------------------------------------------------------------
ACCEPTED = _m.MAV_MISSION_ACCEPTED
ERROR = _m.MAV_MISSION_ERROR
UNSUPPORTED_FRAME = _m.MAV_MISSION_UNSUPPORTED_FRAME
UNSUPPORTED = _m.MAV_MISSION_UNSUPPORTED
NO_SPACE = _m.MAV_MISSION_NO_SPACE
INVALID = _m.MAV_MISSION_INVALID
INVALID_SEQUENCE = _m.MAV_MISSION_INVALID_SEQUENCE
DENIED = _m.MAV_MISSION_DENIED
CANCELLED = _m.MAV_MISSION_OPERATION_CANCELLED


def invalid_param(index: int) -> int:
    """MAV_MISSION_INVALID_PARAM1..7 of 1-based parameter ``index`` (5, 6, 7 are x, y, z)."""
    return _m.MAV_MISSION_INVALID_PARAM1 + index - 1


TYPE_MISSION = _m.MAV_MISSION_TYPE_MISSION
TYPE_ALL = _m.MAV_MISSION_TYPE_ALL

# --- commands flown as items ---------------------------------------------------------------------------
NAV_WAYPOINT = _m.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_TIME = _m.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = _m.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = _m.MAV_CMD_NAV_LAND
NAV_TAKEOFF = _m.MAV_CMD_NAV_TAKEOFF
DO_CHANGE_SPEED = _m.MAV_CMD_DO_CHANGE_SPEED
PRUNEFC_DEFORM = _m.MAV_CMD_PRUNEFC_DEFORM
SUPPORTED_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED,
                      PRUNEFC_DEFORM)
#: commands whose x, y, z are a position (the others ignore them and their frame)
POSITIONAL = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF)

# --- frames -------------------------------------------------------------------------------------------
FRAME_GLOBAL = _m.MAV_FRAME_GLOBAL
FRAME_GLOBAL_INT = _m.MAV_FRAME_GLOBAL_INT
FRAME_GLOBAL_REL = _m.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_GLOBAL_REL_INT = _m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FRAME_LOCAL_NED = _m.MAV_FRAME_LOCAL_NED
FRAME_MISSION = _m.MAV_FRAME_MISSION
FRAMES_GLOBAL = (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT)
FRAMES_RELATIVE = (FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT)
FRAMES_POSITION = (*FRAMES_GLOBAL, FRAME_LOCAL_NED)

#: the most items stored: a pruning mission has tens; the bound keeps a hostile count from costing memory
MAX_ITEMS = 500
#: MISSION_ITEM_INT carries a LOCAL_NED x, y in metres times 1e4 (the message's definition)
LOCAL_SCALE = 1e4
#: the protocol's default item timeout and retries (mavlink.io mission service): a GCS waits that long too
ITEM_TIMEOUT_S = 1.5
ITEM_RETRIES = 5
#: hold and loiter times beyond an hour are no pruning mission: a typo, refused
MAX_HOLD_S = 3600.0
#: acceptance radius bounds (m): beyond 100 m a waypoint is no waypoint
MAX_ACCEPT_RADIUS_M = 100.0
#: DO_CHANGE_SPEED: at most this (m/s); -1 (and NaN) mean "no change"
MAX_SPEED_MS = 20.0
#: a point farther than this from home is refused (the flat-earth conversion of prunefc.geodesy holds within it)
MAX_OFFSET_M = 10_000.0


@dataclass(frozen=True)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it: x, y are degE7 (global frames) or m*1e4 (LOCAL_NED)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0

    @property
    def params(self) -> tuple[float, float, float, float]:
        """param1..param4."""
        return (self.param1, self.param2, self.param3, self.param4)


@dataclass(frozen=True)
class Limits:
    """What the airframe allows a deform item (from the airframe file) and how far from home points may be."""

    length_min: float = 0.15
    length_max: float = 0.25
    fold_min_deg: float = -45.0
    fold_max_deg: float = 45.0
    max_offset_m: float = MAX_OFFSET_M


#: global point (lat deg, lon deg, alt m, relative?) -> local NED about the firmware's origin
ToLocal = Callable[[float, float, float, bool], tuple[float, float, float]]


def local_position(item: MissionItem, to_local: ToLocal) -> tuple[float, float, float]:
    """The item's x, y, z as local NED metres (LOCAL_NED: as given; global frames: through ``to_local``)."""
    if item.frame == FRAME_LOCAL_NED:
        return (item.x / LOCAL_SCALE, item.y / LOCAL_SCALE, float(item.z))
    return to_local(item.x * 1e-7, item.y * 1e-7, float(item.z), item.frame in FRAMES_RELATIVE)


def _bad(v: float) -> bool:
    return not math.isfinite(v)


def check_item(item: MissionItem, to_local: ToLocal, limits: Limits = Limits()) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for one item: ACCEPTED and "" when it can be flown.

    NaN means "default" where the command's definition says so (a waypoint's acceptance radius and yaw, a
    deform item's length or fold); an infinity is never a value."""
    cmd = item.command
    if cmd not in SUPPORTED_COMMANDS:
        return UNSUPPORTED, f"command {cmd} unsupported in a mission"
    p1, p2, p3, p4 = item.params
    if any(math.isinf(v) for v in item.params):
        i = next(i for i, v in enumerate(item.params) if math.isinf(v))
        return invalid_param(i + 1), f"param{i + 1} is infinite"
    if cmd in POSITIONAL:
        why = _check_position(item, to_local, limits)
        if why:
            return why
        if _bad(p4) and not math.isnan(p4):
            return invalid_param(4), "yaw is not finite"
    if cmd == NAV_WAYPOINT:
        if not math.isnan(p1) and not 0.0 <= p1 <= MAX_HOLD_S:
            return invalid_param(1), f"hold time {p1:g} s outside [0, {MAX_HOLD_S:g}]"
        if not math.isnan(p2) and not 0.0 <= p2 <= MAX_ACCEPT_RADIUS_M:
            return invalid_param(2), f"acceptance radius {p2:g} m outside [0, {MAX_ACCEPT_RADIUS_M:g}]"
    elif cmd == NAV_LOITER_TIME:
        if not 0.0 <= p1 <= MAX_HOLD_S:       # NaN fails too: the time is the item's point
            return invalid_param(1), f"loiter time {p1:g} s outside [0, {MAX_HOLD_S:g}]"
    elif cmd == DO_CHANGE_SPEED:
        if not (math.isnan(p2) or p2 == -1.0 or 0.0 < p2 <= MAX_SPEED_MS):
            return invalid_param(2), f"speed {p2:g} m/s outside (0, {MAX_SPEED_MS:g}] (-1: no change)"
    elif cmd == PRUNEFC_DEFORM:
        if not (math.isfinite(p1) and p1 == round(p1) and 0 <= p1 <= 4):
            return invalid_param(1), f"arm {p1:g} is not 0 (all) or 1..4"
        if math.isnan(p2) and math.isnan(p3):
            return invalid_param(2), "deform item sets neither length nor fold"
        if not math.isnan(p2) and not limits.length_min <= p2 <= limits.length_max:
            return invalid_param(2), f"length {p2:g} m outside [{limits.length_min:g}, {limits.length_max:g}]"
        if not math.isnan(p3) and not limits.fold_min_deg <= p3 <= limits.fold_max_deg:
            return invalid_param(3), f"fold {p3:g} deg outside [{limits.fold_min_deg:g}, {limits.fold_max_deg:g}]"
    return ACCEPTED, ""


def _check_position(item: MissionItem, to_local: ToLocal, limits: Limits) -> tuple[int, str] | None:
    if item.frame not in FRAMES_POSITION:
        return UNSUPPORTED_FRAME, f"frame {item.frame} unsupported (GLOBAL, GLOBAL_RELATIVE_ALT (_INT), LOCAL_NED)"
    if not math.isfinite(item.z):
        return invalid_param(7), "altitude is not finite"
    if item.frame in FRAMES_GLOBAL:
        # 0, 0 in a land or takeoff item means "here" (PX4 and ArduPilot read it so)
        if not -90e7 <= item.x <= 90e7:
            return invalid_param(5), f"latitude {item.x * 1e-7:g} outside [-90, 90]"
        if not -180e7 <= item.y <= 180e7:
            return invalid_param(6), f"longitude {item.y * 1e-7:g} outside [-180, 180]"
    if item.x == 0 and item.y == 0 and item.command in (NAV_LAND, NAV_TAKEOFF):
        return None
    n, e, d = local_position(item, to_local)
    if math.hypot(n, e) > limits.max_offset_m:
        return invalid_param(5), f"point {math.hypot(n, e) / 1000:.1f} km from home, beyond " \
                                 f"{limits.max_offset_m / 1000:g} km"
    if abs(d) > limits.max_offset_m:
        return invalid_param(7), f"altitude {-d:g} m from home beyond {limits.max_offset_m / 1000:g} km"
    return None


@dataclass
class Reply:
    """What the protocol says to send now: an item request, an acknowledgement, or nothing; and why."""

    request_seq: int | None = None
    ack: int | None = None
    reason: str = ""
    done: bool = False               # the transfer ended (acknowledged either way, or given up)


class Upload:
    """GCS -> vehicle: MISSION_COUNT, then MISSION_REQUEST_INT for each seq until the last item is acknowledged."""

    def __init__(self, count: int, to_local: ToLocal, limits: Limits, now_s: float) -> None:
        self.count = count
        self.items: list[MissionItem] = []
        self._to_local = to_local
        self._limits = limits
        self._sent_s = now_s
        self.retries = 0

    @property
    def expected(self) -> int:
        """The seq the vehicle is waiting for."""
        return len(self.items)

    def start(self) -> Reply:
        """The first request (a count of 0 was handled by the caller: nothing to request)."""
        return Reply(request_seq=0)

    def on_item(self, item: MissionItem, now_s: float) -> Reply:
        """One MISSION_ITEM(_INT): store it and ask for the next, or finish, or refuse the whole upload."""
        if item.seq != self.expected:
            # a duplicate or a jump: ignore it and ask again for the one we need (the protocol's rule)
            self._sent_s = now_s
            return Reply(request_seq=self.expected,
                         reason=f"mission item {item.seq} out of sequence, expected {self.expected}")
        result, why = check_item(item, self._to_local, self._limits)
        if result != ACCEPTED:
            return Reply(ack=result, reason=f"mission item {item.seq} refused: {why}", done=True)
        self.items.append(item)
        self.retries = 0
        self._sent_s = now_s
        if self.expected == self.count:
            return Reply(ack=ACCEPTED, reason=f"mission of {self.count} items accepted", done=True)
        return Reply(request_seq=self.expected)

    def poll(self, now_s: float) -> Reply:
        """Re-request a missing item after the timeout; give up (OPERATION_CANCELLED) after the retries."""
        if now_s - self._sent_s < ITEM_TIMEOUT_S:
            return Reply()
        if self.retries >= ITEM_RETRIES:
            return Reply(ack=CANCELLED, reason=f"mission upload abandoned: item {self.expected} never came",
                         done=True)
        self.retries += 1
        self._sent_s = now_s
        return Reply(request_seq=self.expected)


class MissionStore:
    """The mission in force, its current item, and at most one upload in progress (per store)."""

    def __init__(self) -> None:
        self.items: tuple[MissionItem, ...] = ()
        self.current = 0
        self.upload: Upload | None = None
        #: changes with every accepted mission or clear (what a GCS compares to know it is up to date)
        self.version = 0

    def __len__(self) -> int:
        return len(self.items)

    def begin_upload(self, count: int, to_local: ToLocal, limits: Limits, now_s: float) -> Reply:
        """MISSION_COUNT: an empty mission clears at once; too many items is NO_SPACE; else the first request."""
        if count > MAX_ITEMS:
            return Reply(ack=NO_SPACE, reason=f"mission of {count} items refused: at most {MAX_ITEMS}", done=True)
        if count == 0:
            self.upload = None
            self.clear()
            return Reply(ack=ACCEPTED, reason="mission cleared", done=True)
        self.upload = Upload(count, to_local, limits, now_s)
        return self.upload.start()

    def on_item(self, item: MissionItem, now_s: float) -> Reply | None:
        """An item of the upload in progress (None: no upload, the item is not asked for)."""
        if self.upload is None:
            return None
        reply = self.upload.on_item(item, now_s)
        self._finish(reply)
        return reply

    def poll(self, now_s: float) -> Reply | None:
        """Retries of the upload in progress (None: none)."""
        if self.upload is None:
            return None
        reply = self.upload.poll(now_s)
        self._finish(reply)
        return reply

    def _finish(self, reply: Reply) -> None:
        if not reply.done:
            return
        up, self.upload = self.upload, None
        if reply.ack == ACCEPTED and up is not None:
            self.items = tuple(up.items)
            self.current = next((i.seq for i in self.items if i.current), 0)
            self.version += 1

    def clear(self) -> None:
        """MISSION_CLEAR_ALL (or an empty upload)."""
        self.items = ()
        self.current = 0
        self.version += 1

    def set_current(self, seq: int) -> tuple[bool, str]:
        """MISSION_SET_CURRENT: (done, reason of a refusal)."""
        if not 0 <= seq < len(self.items):
            return False, f"set current: item {seq} is not in the mission of {len(self.items)} items"
        self.current = seq
        return True, ""

    def item(self, seq: int) -> MissionItem | None:
        """Item ``seq`` (None: no such item), its ``current`` flag as the mission stands."""
        if not 0 <= seq < len(self.items):
            return None
        it = self.items[seq]
        return MissionItem(**{**it.__dict__, "current": int(seq == self.current)})
