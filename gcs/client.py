"""The ground-station library: one :class:`Vehicle` per MAVLink connection to a prunefc firmware.

Everything goes over MAVLink with standard messages (plus the prunefc dialect
for deformation), so anything done here can be done from MAVProxy or
QGroundControl with the same messages.  Every command waits for its
acknowledgement and raises :class:`GcsError` (with the reason the firmware gave
in its ``STATUSTEXT``) on refusal or timeout::

    from gcs import Vehicle
    with Vehicle("udpout:127.0.0.1:14580") as v:
        v.wait_heartbeat()
        v.arm()
        v.takeoff(2.0)
        v.goto(2, 4, -6)                 # NED: 6 m up is z = -6
        v.deform(1, fold_deg=30)         # arm 1 (users count arms 1..4)
        v.land()

A background thread reads every message (keeping the latest of each type),
answers nothing, and sends the GCS ``HEARTBEAT`` once a second of wall time
and every 0.5 s of vehicle time, so a lockstep run faster than real time never
looks like a lost ground station to the firmware.

Timeouts are wall-clock seconds; waits on the vehicle's motion (``goto``,
``land``, :meth:`Vehicle.sleep`) are in vehicle time where it matters, read
from ``time_boot_ms`` of the firmware's telemetry (the HIL time in lockstep).
"""
from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any, Callable, Iterable

import numpy as np

from prunefc.attitude import quaternion_from_euler
from prunefc.dialect import use_with_mavutil
from prunefc.wallclock import SYSTEM, WallClock

_m = use_with_mavutil()

GCS_SYSID = 255
GCS_COMPID = _m.MAV_COMP_ID_MISSIONPLANNER   # 190, what QGC/MAVProxy use

#: type_mask for SET_POSITION_TARGET_LOCAL_NED: position + yaw, ignore velocity, acceleration, yaw rate
POSITION_YAW_MASK = 0b0000100111111000
POSITION_NO_YAW_MASK = POSITION_YAW_MASK | 1024
#: ATTITUDE_TARGET_TYPEMASK: ignore body rates (bits 0-2)
ATTITUDE_ONLY_MASK = 0b00000111
#: HEARTBEAT.custom_mode of the firmware in attitude mode (firmware_py.vehicle.MODE_ATTITUDE)
MODE_ATTITUDE = 3


class GcsError(RuntimeError):
    """A command was refused or timed out; the message says which, and why."""

    def __init__(self, message: str, result: int | None = None):
        super().__init__(message)
        self.result = result


def result_name(result: int) -> str:
    """``MAV_RESULT`` value -> its name without the prefix (``DENIED``)."""
    entry = _m.enums["MAV_RESULT"].get(result)
    return entry.name.replace("MAV_RESULT_", "") if entry else str(result)


def command_name(command: int) -> str:
    """``MAV_CMD`` value -> its name (``MAV_CMD_NAV_TAKEOFF``)."""
    entry = _m.enums["MAV_CMD"].get(command)
    return entry.name if entry else f"command {command}"


def wait_on_condition(cond: threading.Condition, predicate: Callable[[], Any], seconds: float,
                      wall: WallClock = SYSTEM) -> Any:
    """``predicate()``'s first truthy value, re-checked whenever ``cond`` is notified; None after ``seconds``.

    Each wait is capped at 0.1 s, so a predicate that turns true without a notify is still seen.
    """
    deadline = wall.monotonic() + seconds
    with cond:
        while True:
            value = predicate()
            if value:
                return value
            left = deadline - wall.monotonic()
            if left <= 0:
                return None
            cond.wait(min(left, 0.1))


def f32(x: float) -> float:
    """Round to float32, as the value crosses the wire."""
    return float(np.float32(x))


class StatusTextAssembler:
    """Joins chunked ``STATUSTEXT`` (MAVLink 2 ``id`` + ``chunk_seq``) back into whole texts.

    A text of more than 50 characters arrives as chunks of 50 sharing one
    non-zero ``id``; the last chunk is shorter than 50 (an empty one if the text
    fills its chunks exactly).  Chunks are kept per sender and id; a text is
    complete when its last chunk and every chunk before it have arrived, in any
    order.  Duplicate chunks are ignored (also late ones, for ``max_age_s``).  A text whose chunks stop coming (a lost
    datagram) is given out after ``max_age_s`` with ``[...]`` where chunks are
    missing, so a reason is never silently dropped; at most ``max_pending``
    texts are kept (the oldest is flushed).
    """

    CHUNK = 50

    def __init__(self, max_age_s: float = 2.0, max_pending: int = 32, wall: WallClock = SYSTEM) -> None:
        self._wall = wall
        self.max_age_s = max_age_s
        self.max_pending = max_pending
        self._pending: dict[tuple, dict] = {}
        self._done: dict[tuple, float] = {}     # texts given out recently: late duplicate chunks are ignored

    def feed(self, msg, now: float | None = None) -> list[tuple[int, str]]:
        """Take one STATUSTEXT; returns the (severity, text) now complete (also stale ones flushed)."""
        now = self._wall.monotonic() if now is None else now
        out = self.flush_stale(now)
        text = _text(msg.text)
        msg_id = int(getattr(msg, "id", 0) or 0)
        if not msg_id:
            out.append((int(msg.severity), text))
            return out
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg_id)
        if key in self._done:
            return out
        entry = self._pending.get(key)
        if entry is None:
            if len(self._pending) >= self.max_pending:
                oldest = min(self._pending, key=lambda k: self._pending[k]["t"])
                out.append(self._join(self._pending.pop(oldest)))
            entry = self._pending[key] = {"t": now, "sev": int(msg.severity), "parts": {}, "last": None}
        seq = int(getattr(msg, "chunk_seq", 0) or 0)
        entry["parts"].setdefault(seq, text)
        if len(text) < self.CHUNK:
            entry["last"] = seq if entry["last"] is None else min(entry["last"], seq)
        last = entry["last"]
        if last is not None and all(i in entry["parts"] for i in range(last + 1)):
            out.append(self._join(self._pending.pop(key)))
            self._done[key] = now
        return out

    def flush_stale(self, now: float | None = None) -> list[tuple[int, str]]:
        """Give out texts whose chunks stopped arriving ``max_age_s`` ago, gaps marked ``[...]``."""
        now = self._wall.monotonic() if now is None else now
        for k in [k for k, t in self._done.items() if now - t >= self.max_age_s]:
            del self._done[k]          # ids are reused after 65535 texts: forget them once stale
        stale = [k for k, e in self._pending.items() if now - e["t"] >= self.max_age_s]
        for k in stale:
            self._done[k] = now
        return [self._join(self._pending.pop(k)) for k in stale]

    @staticmethod
    def _join(entry: dict) -> tuple[int, str]:
        parts = entry["parts"]
        end = entry["last"] if entry["last"] is not None else max(parts)
        text = "".join(parts.get(i, "[...]") for i in range(end + 1))
        if entry["last"] is None:
            text += "[...]"
        return entry["sev"], text


class Vehicle:
    """A MAVLink connection to one prunefc firmware, with blocking, acknowledged commands.

    ``signing_key`` (32 bytes, see ``prunefc.signing.load_signing_key``) signs
    everything sent with MAVLink 2 signing and accepts only frames signed with
    the same key, as the firmware does with ``--signing-key``.
    """

    def __init__(self, url: str = "udpin:127.0.0.1:14540", timeout: float = 10.0, tlog: str | None = None,
                 sysid: int = GCS_SYSID, compid: int = GCS_COMPID, log: Callable[[str], None] | None = None,
                 signing_key: bytes | None = None, signing_link_id: int = 0, wall: WallClock = SYSTEM):
        from pymavlink import mavutil

        self.wall = wall
        self.url = url
        self.timeout = timeout
        self.log = log or (lambda text: None)
        self.conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                               dialect="prunefc", autoreconnect=True)
        self.conn.mav.robust_parsing = True
        self.signed = signing_key is not None
        if self.signed:
            from prunefc.signing import harden_signature_check, signing_timestamp_now
            self._signing_now = lambda: signing_timestamp_now(wall)
            self.conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=lambda *_: False,
                                    initial_timestamp=signing_timestamp_now(wall), link_id=signing_link_id)
            harden_signature_check(self.conn.mav)   # a forged frame must not lock the vehicle's stream out
        self._st = StatusTextAssembler(wall=wall)
        self.target_system = 0
        self.target_component = 0
        self.latest: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.statustexts: deque[tuple[float, int, str]] = deque(maxlen=500)
        self.params: dict[str, tuple[float, int]] = {}       # name -> (value, MAV_PARAM_TYPE)
        self.param_index: dict[int, str] = {}
        self.param_count = -1
        self.time_boot_ms = 0                                # the vehicle's clock (HIL time in lockstep)
        self._acks: deque[Any] = deque(maxlen=64)   # recent COMMAND_ACKs not yet claimed
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()
        self._tlog = None
        if tlog:
            from prunefc.tlog import TlogWriter
            self._tlog = TlogWriter(tlog, wall=wall)
        self._listeners: list[Callable[[Any], None]] = []
        self._stop = threading.Event()
        self._last_hb_wall = 0.0
        self._last_hb_vehicle_ms = -10**9
        self._thread = threading.Thread(target=self._reader, name="gcs-reader", daemon=True)
        self._thread.start()
        self._heartbeat()

    # -- plumbing
    def close(self) -> None:
        """Stop the reader thread, close the socket and the tlog."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001 - closing twice is harmless
            pass
        if self._tlog is not None:
            self._tlog.close()

    def __enter__(self) -> "Vehicle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def send(self, msg) -> None:
        """Send one message (thread-safe), recording it in the tlog."""
        with self._send_lock:
            if self.signed:
                sg = self.conn.mav.signing           # follow the wall clock (a restart stays monotonic)
                sg.timestamp = max(sg.timestamp, self._signing_now())
            self.conn.mav.send(msg)
            if self._tlog is not None:
                self._tlog.write(msg.get_msgbuf())

    def _heartbeat(self) -> None:
        self._last_hb_wall = self.wall.monotonic()
        self._last_hb_vehicle_ms = self.time_boot_ms
        self.send(_m.MAVLink_heartbeat_message(_m.MAV_TYPE_GCS, _m.MAV_AUTOPILOT_INVALID, 0, 0,
                                               _m.MAV_STATE_ACTIVE, 3))

    def _reader(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):   # socket closed under us, or garbage
                msg = None
            if msg is not None:
                self._on_message(msg)
            now = self.wall.monotonic()
            if now - self._last_hb_wall >= 1.0 or self.time_boot_ms - self._last_hb_vehicle_ms >= 500:
                try:
                    self._heartbeat()
                except OSError:
                    pass

    def _on_message(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        if self._tlog is not None:
            self._tlog.write(msg.get_msgbuf())
        with self._cond:
            self.latest[mtype] = msg
            self.counts[mtype] = self.counts.get(mtype, 0) + 1
            t_ms = getattr(msg, "time_boot_ms", None)
            if t_ms is not None:
                self.time_boot_ms = max(self.time_boot_ms, int(t_ms))
            if mtype == "HEARTBEAT" and msg.type != _m.MAV_TYPE_GCS and not self.target_system:
                self.target_system = msg.get_srcSystem()
                self.target_component = msg.get_srcComponent()
            elif mtype == "STATUSTEXT":
                # long texts come in chunks: keep and print them whole
                for severity, text in self._st.feed(msg):
                    self.statustexts.append((self.wall.monotonic(), severity, text))
                    self.log(f"vehicle: {text}")
            elif mtype == "COMMAND_ACK":
                self._acks.append(msg)
            elif mtype == "PARAM_VALUE":
                name = _text(msg.param_id)
                self.params[name] = (float(msg.param_value), int(msg.param_type))
                self.param_index[int(msg.param_index)] = name
                self.param_count = int(msg.param_count)
            self._cond.notify_all()
        for fn in list(self._listeners):
            fn(msg)

    def add_listener(self, fn: Callable[[Any], None]) -> None:
        """Call ``fn(msg)`` for every message received (from the reader thread)."""
        self._listeners.append(fn)

    def wait_until(self, predicate: Callable[[], Any], timeout: float | None = None, what: str = "condition") -> Any:
        """Block until ``predicate()`` is truthy (checked on every message); GcsError on timeout."""
        seconds = self.timeout if timeout is None else timeout
        value = wait_on_condition(self._cond, predicate, seconds, self.wall)
        if not value:
            raise GcsError(f"timed out after {seconds:g} s waiting for {what}")
        return value

    def wait_message(self, mtype: str, timeout: float | None = None, newer_than: Any = None) -> Any:
        """The next ``mtype`` message (a newer one than ``newer_than`` if given)."""
        with self._cond:
            start = self.counts.get(mtype, 0)

        def fresh():
            m = self.latest.get(mtype)
            return m if self.counts.get(mtype, 0) > start and m is not newer_than else None
        return self.wait_until(fresh, timeout, mtype)

    def statustexts_since(self, t_wall: float) -> list[str]:
        """Texts the vehicle sent since wall time ``t_wall`` (``self.wall.monotonic()``)."""
        with self._cond:
            return [text for t, _, text in self.statustexts if t >= t_wall]

    # -- connection
    def wait_heartbeat(self, timeout: float | None = None) -> tuple[int, int]:
        """Wait for the autopilot's HEARTBEAT; returns (system, component) and targets them from now on."""
        timeout = self.timeout if timeout is None else timeout
        deadline = self.wall.monotonic() + timeout
        while not self.target_system:
            # the firmware's heartbeat runs on its own clock, which stands still while a lockstep plant
            # holds: ask for one (broadcast target) rather than wait for it
            self.send(_m.MAVLink_command_long_message(0, 0, _m.MAV_CMD_REQUEST_MESSAGE, 0,
                                                      _m.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))
            try:
                self.wait_until(lambda: self.target_system, min(0.5, max(0.0, deadline - self.wall.monotonic())),
                                "the vehicle's HEARTBEAT")
            except GcsError:
                if self.wall.monotonic() >= deadline:
                    raise GcsError(f"no HEARTBEAT from a vehicle on {self.url} within {timeout:g} s "
                                   f"(is the firmware running?)") from None
        return self.target_system, self.target_component

    # -- commands
    def command(self, command: int, *params: float, timeout: float | None = None, check: bool = True,
                retries: int = 3) -> int:
        """Send ``COMMAND_LONG`` and wait for its ``COMMAND_ACK``; returns the ``MAV_RESULT``.

        Resent (``confirmation`` counting up) if no answer within a share of the
        timeout.  With ``check`` a result other than ACCEPTED raises GcsError
        naming the command, the result and the firmware's reason.
        """
        p = list(params) + [0.0] * (7 - len(params))
        timeout = self.timeout if timeout is None else timeout
        t0 = self.wall.monotonic()
        name = command_name(command)
        with self._cond:
            for stale in [a for a in self._acks if a.command == command]:
                self._acks.remove(stale)
        ack = None
        for attempt in range(retries):
            self.send(_m.MAVLink_command_long_message(self.target_system, self.target_component, command,
                                                      attempt, *p))
            try:
                ack = self.wait_until(lambda: next((a for a in self._acks if a.command == command), None),
                                      timeout / retries, f"COMMAND_ACK of {name}")
                break
            except GcsError:
                continue
        if ack is None:
            raise GcsError(f"{name}: no COMMAND_ACK within {timeout:g} s (is the firmware running?)")
        with self._cond:
            self._acks.remove(ack)
        if check and ack.result != _m.MAV_RESULT_ACCEPTED:
            self.wall.sleep(0.02)   # the reason's STATUSTEXT goes out just before the ACK; let the reader catch up
            reasons = [t for t in self.statustexts_since(t0)]
            why = f": {reasons[-1]}" if reasons else ""
            raise GcsError(f"{name} refused ({result_name(ack.result)}){why}", ack.result)
        return ack.result

    def arm(self) -> None:
        """Arm the motors."""
        self.command(_m.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self, force: bool = False) -> None:
        """Disarm (``force`` also in the air: the robot falls)."""
        self.command(_m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def takeoff(self, altitude: float, wait: bool = True, timeout: float = 120.0) -> None:
        """Climb ``altitude`` metres above home; with ``wait`` until the firmware says the takeoff is complete."""
        self.command(_m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, altitude)
        if wait:
            self.wait_until(lambda: self._landed() == _m.MAV_LANDED_STATE_IN_AIR, timeout,
                            "the takeoff to complete (EXTENDED_SYS_STATE in air)")

    def land(self, wait: bool = True, timeout: float = 180.0) -> None:
        """Land where it is; with ``wait`` until on the ground and disarmed (the firmware disarms after landing)."""
        self.command(_m.MAV_CMD_NAV_LAND)
        if wait:
            self.wait_until(lambda: self._landed() == _m.MAV_LANDED_STATE_ON_GROUND and not self.armed,
                            timeout, "the landing (on ground, disarmed)")

    def _landed(self) -> int | None:
        m = self.latest.get("EXTENDED_SYS_STATE")
        return None if m is None else m.landed_state

    @property
    def armed(self) -> bool:
        """Whether the last HEARTBEAT says armed."""
        hb = self.latest.get("HEARTBEAT")
        return bool(hb is not None and hb.base_mode & _m.MAV_MODE_FLAG_SAFETY_ARMED)

    def position(self) -> np.ndarray | None:
        """Latest ``LOCAL_POSITION_NED`` position (m), or None."""
        lp = self.latest.get("LOCAL_POSITION_NED")
        return None if lp is None else np.array([lp.x, lp.y, lp.z])

    def _setpoint_refusal(self, t0: float, words: Iterable[str]) -> str | None:
        for text in self.statustexts_since(t0):
            if any(w in text for w in words):
                return text
        return None

    def goto(self, x: float, y: float, z: float, yaw: float | None = None, wait: bool = True,
             tolerance: float = 0.05, timeout: float = 120.0, settle_s: float = 0.5) -> None:
        """Fly to ``(x, y, z)`` NED (m), yaw in rad (None: keep).

        Sends ``SET_POSITION_TARGET_LOCAL_NED`` until the firmware echoes the
        target in ``POSITION_TARGET_LOCAL_NED``; a refusal (``STATUSTEXT``)
        raises.  With ``wait``, returns once the position stays within
        ``tolerance`` for ``settle_s`` of vehicle time.
        """
        mask = POSITION_NO_YAW_MASK if yaw is None else POSITION_YAW_MASK
        target = (f32(x), f32(y), f32(z))
        t0 = self.wall.monotonic()
        words = ("setpoint", "rejected", "refused")
        deadline = t0 + self.timeout
        while True:
            with self._cond:
                n_pt = self.counts.get("POSITION_TARGET_LOCAL_NED", 0)
                n_hb = self.counts.get("HEARTBEAT", 0)

            def echoed():
                # an echo received after this send (requested just behind the setpoint, answered in order),
                # with our target, and a heartbeat that no longer says attitude mode
                pt = self.latest.get("POSITION_TARGET_LOCAL_NED")
                hb = self.latest.get("HEARTBEAT")
                return (self.counts.get("POSITION_TARGET_LOCAL_NED", 0) > n_pt and pt is not None
                        and (f32(pt.x), f32(pt.y), f32(pt.z)) == target
                        and self.counts.get("HEARTBEAT", 0) > n_hb and hb.custom_mode != MODE_ATTITUDE)

            self.send(_m.MAVLink_set_position_target_local_ned_message(
                self.time_boot_ms, self.target_system, self.target_component, _m.MAV_FRAME_LOCAL_NED, mask,
                x, y, z, 0, 0, 0, 0, 0, 0, 0.0 if yaw is None else yaw, 0))
            # ask for the echo now: the periodic streams run on vehicle time, which stands still while a
            # lockstep plant holds at an event
            for mid in (_m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, _m.MAVLINK_MSG_ID_HEARTBEAT):
                self.send(_m.MAVLink_command_long_message(
                    self.target_system, self.target_component, _m.MAV_CMD_REQUEST_MESSAGE, 0, mid, 0, 0, 0, 0, 0, 0))
            try:
                self.wait_until(lambda: echoed() or self._setpoint_refusal(t0, words), 1.0, "the setpoint echo")
            except GcsError:
                pass
            if echoed():
                break
            refusal = self._setpoint_refusal(t0, words)
            if refusal:
                raise GcsError(f"goto {x:g} {y:g} {z:g} refused: {refusal}")
            if self.wall.monotonic() > deadline:
                raise GcsError(f"goto {x:g} {y:g} {z:g}: the firmware never echoed the target "
                               f"(POSITION_TARGET_LOCAL_NED) within {self.timeout:g} s")
        if wait:
            self.wait_position(target, tolerance, timeout, settle_s)

    def wait_position(self, target, tolerance: float = 0.05, timeout: float = 120.0, settle_s: float = 0.5) -> float:
        """Wait until within ``tolerance`` of ``target`` for ``settle_s`` of vehicle time; returns the error."""
        inside_since: list[int | None] = [None]

        def settled():
            lp = self.latest.get("LOCAL_POSITION_NED")
            if lp is None:
                return False
            err = math.dist((lp.x, lp.y, lp.z), target)
            if err > tolerance:
                inside_since[0] = None
                return False
            if inside_since[0] is None:
                inside_since[0] = lp.time_boot_ms
            return lp.time_boot_ms - inside_since[0] >= settle_s * 1000 and (err or 1e-12)
        return float(self.wait_until(settled, timeout, f"position within {tolerance:g} m of {tuple(target)}"))

    def attitude(self, roll: float, pitch: float, yaw: float, thrust: float | None = None,
                 timeout: float | None = None, duration: float | None = None) -> None:
        """Attitude mode: ``SET_ATTITUDE_TARGET`` with ZYX angles (rad) and thrust in [0, 1] (None: hover).

        Setpoints have no ACK in MAVLink; this asks for a ``HEARTBEAT`` after
        each send and returns once its ``custom_mode`` says attitude mode
        (``firmware_py.vehicle.MODE_ATTITUDE`` = 3), or raises on a refusal
        ``STATUSTEXT`` or a timeout.  Attitude targets are a stream: the
        firmware holds position when they stop for ``FS_SP_TIMEOUT`` (0.5 s);
        with ``duration`` the target is re-sent every 0.1 s of vehicle time
        for that many seconds of vehicle time before returning.
        """
        t0 = self.wall.monotonic()
        mask = ATTITUDE_ONLY_MASK | (64 if thrust is None else 0)
        deadline = t0 + (self.timeout if timeout is None else timeout)

        def in_mode():
            hb = self.latest.get("HEARTBEAT")
            return hb is not None and hb is not start_hb and hb.custom_mode == MODE_ATTITUDE

        start_hb = self.latest.get("HEARTBEAT")
        while True:
            self.send(_m.MAVLink_set_attitude_target_message(
                self.time_boot_ms, self.target_system, self.target_component, mask,
                quaternion_from_euler(roll, pitch, yaw), 0, 0, 0, 0.0 if thrust is None else thrust))
            self.send(_m.MAVLink_command_long_message(self.target_system, self.target_component,
                                                      _m.MAV_CMD_REQUEST_MESSAGE, 0,
                                                      _m.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))
            words = ("attitude", "rejected", "refused")
            try:
                self.wait_until(lambda: in_mode() or self._setpoint_refusal(t0, words), 0.5, "attitude mode")
            except GcsError:
                pass
            refusal = self._setpoint_refusal(t0, words)
            if refusal:
                raise GcsError(f"attitude refused: {refusal}")
            if in_mode():
                break
            if self.wall.monotonic() > deadline:
                raise GcsError("attitude: the firmware never reported attitude mode (HEARTBEAT custom_mode 3)")
        if duration:
            end_ms = self.time_boot_ms + duration * 1000
            msg = _m.MAVLink_set_attitude_target_message(
                0, self.target_system, self.target_component, mask,
                quaternion_from_euler(roll, pitch, yaw), 0, 0, 0, 0.0 if thrust is None else thrust)
            while self.time_boot_ms < end_ms:
                next_ms = self.time_boot_ms + 100
                self.wait_until(lambda: self.time_boot_ms >= next_ms, max(10.0, duration * 20), "vehicle time")
                msg.time_boot_ms = self.time_boot_ms
                self.send(msg)

    def deform(self, arm: int, length: float | None = None, fold_deg: float | None = None, wait: bool = False,
               timeout: float = 60.0, tolerance: float = 1e-3) -> None:
        """Command arm ``arm`` (1-4, 0 = all) to ``length`` m and ``fold_deg`` deg (None: unchanged).

        ``MAV_CMD_PRUNEFC_DEFORM``, acknowledged; with ``wait``, until
        ``PRUNEFC_DEFORM_STATUS`` shows the measured arm(s) at the command.
        """
        self.command(_m.MAV_CMD_PRUNEFC_DEFORM, arm, math.nan if length is None else length,
                     math.nan if fold_deg is None else fold_deg)
        if wait:
            self.wait_deformed(arm, length, None if fold_deg is None else math.radians(fold_deg), timeout, tolerance)

    def wait_deformed(self, arm: int, length: float | None = None, fold: float | None = None,
                      timeout: float = 60.0, tolerance: float = 1e-3) -> Any:
        """Wait until ``PRUNEFC_DEFORM_STATUS`` shows arm ``arm`` (0 = all) commanded to ``length`` m /
        ``fold`` rad (None: whatever is commanded) and measured at its command, within ``tolerance``."""
        idx = range(4) if arm == 0 else [arm - 1]

        def done():
            st = self.latest.get("PRUNEFC_DEFORM_STATUS")
            if st is None:
                return None
            for i in idx:
                if length is not None and abs(st.length_cmd[i] - length) > tolerance:
                    return None
                if fold is not None and abs(st.fold_cmd[i] - fold) > tolerance:
                    return None
                if abs(st.length_meas[i] - st.length_cmd[i]) > tolerance or \
                        abs(st.fold_meas[i] - st.fold_cmd[i]) > tolerance:
                    return None
            return st
        return self.wait_until(done, timeout, f"arm {arm or 'all'} to reach its command (PRUNEFC_DEFORM_STATUS)")

    def sleep(self, seconds: float, timeout: float | None = None) -> None:
        """Let ``seconds`` of vehicle time pass (lockstep runs may be faster or slower than the wall clock)."""
        start = self.time_boot_ms
        self.wait_until(lambda: self.time_boot_ms - start >= seconds * 1000,
                        timeout if timeout is not None else max(30.0, seconds * 20), f"{seconds:g} s of vehicle time")

    # -- telemetry
    def status_line(self) -> str:
        """One line of the latest telemetry: time, armed, position, attitude, arms, load."""
        lp = self.latest.get("LOCAL_POSITION_NED")
        att = self.latest.get("ATTITUDE")
        ds = self.latest.get("PRUNEFC_DEFORM_STATUS")
        ss = self.latest.get("SYS_STATUS")
        parts = [f"t={self.time_boot_ms / 1000:8.3f}s", "ARMED" if self.armed else "disarmed"]
        if lp is not None:
            parts.append(f"pos=({lp.x:+.3f},{lp.y:+.3f},{lp.z:+.3f})m")
        if att is not None:
            parts.append(f"rpy=({math.degrees(att.roll):+.2f},{math.degrees(att.pitch):+.2f},"
                         f"{math.degrees(att.yaw):+.2f})deg")
        if ds is not None:
            parts.append("arms=" + ",".join(f"{ds.length_meas[i]:.3f}m/{math.degrees(ds.fold_meas[i]):+.1f}deg"
                                            for i in range(4)))
        if ss is not None:
            parts.append(f"load={ss.load / 10:.1f}%")
        return " ".join(parts)

    def watch(self, duration: float | None = None, rate: float = 2.0,
              out: Callable[[str], None] = lambda line: print(line, flush=True)) -> None:
        """Print :meth:`status_line` ``rate`` times a wall second, for ``duration`` s (None: until Ctrl-C)."""
        end = None if duration is None else self.wall.monotonic() + duration
        while end is None or self.wall.monotonic() < end:
            out(self.status_line())
            self.wall.sleep(1.0 / max(rate, 0.1))

    # -- parameters
    def param_get(self, name: str, timeout: float | None = None) -> float:
        """Read one parameter (``PARAM_REQUEST_READ`` -> ``PARAM_VALUE``)."""
        t0 = self.wall.monotonic()
        with self._cond:
            self.params.pop(name, None)
        for _ in range(3):
            self.send(_m.MAVLink_param_request_read_message(self.target_system, self.target_component,
                                                            name.encode(), -1))
            try:
                return self.wait_until(lambda: self.params.get(name), (timeout or self.timeout) / 3,
                                       f"PARAM_VALUE {name}")[0]
            except GcsError:
                refusal = self._setpoint_refusal(t0, ("no parameter",))
                if refusal:
                    raise GcsError(f"param get {name}: {refusal}") from None
        raise GcsError(f"param get {name}: no PARAM_VALUE within {timeout or self.timeout:g} s")

    def param_set(self, name: str, value: float, timeout: float | None = None) -> float:
        """Set one parameter; returns the value now in force; GcsError if the firmware kept another value."""
        if len(name) > 16:
            raise GcsError(f"param set {name}: names have at most 16 characters")
        t0 = self.wall.monotonic()
        ptype = self.params.get(name, (0.0, _m.MAV_PARAM_TYPE_REAL32))[1]
        with self._cond:
            self.params.pop(name, None)
        got = None
        for _ in range(3):
            self.send(_m.MAVLink_param_set_message(self.target_system, self.target_component, name.encode(),
                                                   float(value), ptype))
            try:
                got = self.wait_until(lambda: self.params.get(name), (timeout or self.timeout) / 3,
                                      f"PARAM_VALUE {name}")[0]
                break
            except GcsError:
                if self._setpoint_refusal(t0, ("no parameter",)):
                    break
        if got is None:
            refusal = self._setpoint_refusal(t0, (name, "param"))
            raise GcsError(f"param set {name}: " + (refusal or f"no PARAM_VALUE within {timeout or self.timeout:g} s"))
        if f32(got) != f32(value):
            self.wall.sleep(0.02)
            refusal = self._setpoint_refusal(t0, (name, "param", "refused", "outside"))
            raise GcsError(f"param set {name} = {value:g} refused (value stays {got:g})"
                           + (f": {refusal}" if refusal else ""))
        return got

    def param_list(self, timeout: float | None = None) -> dict[str, float]:
        """Every parameter (``PARAM_REQUEST_LIST``, then the missing indices one by one)."""
        timeout = 30.0 if timeout is None else timeout
        with self._cond:
            self.params.clear()
            self.param_index.clear()
            self.param_count = -1
        self.send(_m.MAVLink_param_request_list_message(self.target_system, self.target_component))
        deadline = self.wall.monotonic() + timeout
        self.wait_until(lambda: self.param_count >= 0, timeout, "the first PARAM_VALUE")
        while True:
            try:
                self.wait_until(lambda: len(self.param_index) >= self.param_count, 1.0, "all PARAM_VALUEs")
                break
            except GcsError:
                if self.wall.monotonic() > deadline:
                    raise GcsError(f"param list: got {len(self.param_index)} of {self.param_count} "
                                   f"parameters in {timeout:g} s") from None
                missing = [i for i in range(self.param_count) if i not in self.param_index]
                for i in missing[:50]:
                    self.send(_m.MAVLink_param_request_read_message(self.target_system, self.target_component,
                                                                    b"", i))
        with self._cond:
            return {self.param_index[i]: self.params[self.param_index[i]][0] for i in sorted(self.param_index)}

    def param_types(self) -> dict[str, int]:
        """``MAV_PARAM_TYPE`` of every parameter seen so far."""
        with self._cond:
            return {name: t for name, (_, t) in self.params.items()}


def _text(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    return str(raw).split("\x00", 1)[0]


def connect(url: str = "udpin:127.0.0.1:14540", timeout: float = 10.0, **kw: Any) -> Vehicle:
    """Open a :class:`Vehicle` on ``url`` and wait for its heartbeat (GcsError if none comes)."""
    v = Vehicle(url, timeout=timeout, **kw)
    try:
        v.wait_heartbeat()
    except GcsError:
        v.close()
        raise
    return v
