"""The MAVLink connection to one firmware: socket and signing, sending, the reader thread and the GCS heartbeat.

The reader thread takes every message into the :class:`~gcs.inbox.Inbox`
(and the tlog, and the listeners), answers nothing, and sends the GCS
``HEARTBEAT`` once a second of wall time and every 0.5 s of vehicle time, so a
lockstep run faster than real time never looks like a lost ground station to
the firmware.
"""
from __future__ import annotations

import threading
from typing import Any, Callable

from prunefc.wallclock import SYSTEM, WallClock

from .errors import GcsError
from .inbox import Inbox
from .wire import GCS_COMPID, GCS_SYSID
from .wire import m as _m


class Link:
    """One mavutil connection feeding ``inbox``; ``signing_key`` signs what is sent and accepts only signed frames."""

    def __init__(self, url: str, inbox: Inbox, sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 tlog: str | None = None, signing_key: bytes | None = None, signing_link_id: int = 0,
                 wall: WallClock = SYSTEM) -> None:
        from pymavlink import mavutil

        self.wall = wall
        self.url = url
        self.inbox = inbox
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

    def send(self, msg: Any) -> None:
        """Send one message (thread-safe), recording it in the tlog."""
        with self._send_lock:
            if self.signed:
                sg = self.conn.mav.signing           # follow the wall clock (a restart stays monotonic)
                sg.timestamp = max(sg.timestamp, self._signing_now())
            self.conn.mav.send(msg)
            if self._tlog is not None:
                self._tlog.write(msg.get_msgbuf())

    def add_listener(self, fn: Callable[[Any], None]) -> None:
        """Call ``fn(msg)`` for every message received (from the reader thread)."""
        self._listeners.append(fn)

    def wait_heartbeat(self, timeout: float | None = None) -> tuple[int, int]:
        """Wait for the autopilot's HEARTBEAT; returns (system, component), which the inbox targets from now on."""
        inbox = self.inbox
        timeout = inbox.timeout if timeout is None else timeout
        deadline = self.wall.monotonic() + timeout
        while not inbox.target_system:
            # the firmware's heartbeat runs on its own clock, which stands still while a lockstep plant
            # holds: ask for one (broadcast target) rather than wait for it
            self.send(_m.MAVLink_command_long_message(0, 0, _m.MAV_CMD_REQUEST_MESSAGE, 0,
                                                      _m.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))
            try:
                inbox.wait_until(lambda: inbox.target_system, min(0.5, max(0.0, deadline - self.wall.monotonic())),
                                 "the vehicle's HEARTBEAT")
            except GcsError:
                if self.wall.monotonic() >= deadline:
                    raise GcsError(f"no HEARTBEAT from a vehicle on {self.url} within {timeout:g} s "
                                   f"(is the firmware running?)") from None
        return inbox.target_system, inbox.target_component

    def _heartbeat(self) -> None:
        self._last_hb_wall = self.wall.monotonic()
        self._last_hb_vehicle_ms = self.inbox.time_boot_ms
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
            if now - self._last_hb_wall >= 1.0 or self.inbox.time_boot_ms - self._last_hb_vehicle_ms >= 500:
                try:
                    self._heartbeat()
                except OSError:
                    pass

    def _on_message(self, msg: Any) -> None:
        if msg.get_type() == "BAD_DATA":
            return
        if self._tlog is not None:
            self._tlog.write(msg.get_msgbuf())
        self.inbox.record(msg)
        for fn in list(self._listeners):
            fn(msg)
