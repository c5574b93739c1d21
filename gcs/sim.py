"""The runner's handle on the plant simulator's control port (hold-at-event, plant truth).

``prunefc sim`` listens on a UDP control port (4561 by default).  A runner
that needs a GCS command to take effect at an exact tick asks the plant to
hold there (``--hold-at T`` or :meth:`SimControl.hold_at`), waits until it is
held (:meth:`wait_held`), sends the command to the firmware and waits for its
``COMMAND_ACK`` (the firmware is then waiting for the state of that tick, so
the command applies to it), then :meth:`resume`\\ s.  See docs/gcs.md.
"""
from __future__ import annotations

import math
import socket
import threading
from typing import Any

from prunefc.dialect import mavlink
from prunefc.wallclock import SYSTEM, WallClock

from .errors import GcsError
from .statustext import StatusTextAssembler
from .waiting import wait_on_condition

_m = mavlink()


class SimControl:
    """A UDP client of the simulator's control port."""

    def __init__(self, host: str = "127.0.0.1", port: int = 4561, timeout: float = 10.0,
                 wall: WallClock = SYSTEM) -> None:
        self.wall = wall
        self.addr = (host, port)
        self.timeout = timeout
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = _m.MAVLink(None, srcSystem=250, srcComponent=_m.MAV_COMP_ID_MISSIONPLANNER)
        self.mav.robust_parsing = True
        self.latest: dict[str, Any] = {}
        self.statustexts: list[str] = []
        self._st = StatusTextAssembler(wall=wall)
        self._acks: list[Any] = []
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._reader, name="sim-control", daemon=True)
        self._thread.start()
        self._send(_m.MAVLink_heartbeat_message(_m.MAV_TYPE_GCS, _m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def _send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def _reader(self) -> None:
        self.sock.settimeout(0.1)
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65536)
            except (socket.timeout, OSError):
                continue
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a bad datagram is dropped
                continue
            with self._cond:
                for msg in msgs:
                    t = msg.get_type()
                    self.latest[t] = msg
                    if t == "COMMAND_ACK":
                        self._acks.append(msg)
                    elif t == "STATUSTEXT":
                        self.statustexts.extend(text for _, text in self._st.feed(msg))   # chunks joined
                self._cond.notify_all()

    def close(self) -> None:
        """Stop the reader and close the socket."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.sock.close()

    def __enter__(self) -> "SimControl":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _wait(self, predicate, timeout: float | None, what: str):
        value = wait_on_condition(self._cond, predicate, self.timeout if timeout is None else timeout, self.wall)
        if not value:
            raise GcsError(f"sim control: timed out waiting for {what}")
        return value

    def _command(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        with self._cond:
            self._acks.clear()
        self._send(_m.MAVLink_command_long_message(1, 25, command, 0, *p))
        ack = self._wait(lambda: next((a for a in self._acks if a.command == command), None), None,
                         f"the sim's COMMAND_ACK of {command}")
        return ack.result

    @property
    def held(self) -> bool:
        """Whether the last HEARTBEAT from the sim said it is held (MAV_STATE_STANDBY)."""
        hb = self.latest.get("HEARTBEAT")
        return hb is not None and hb.system_status == _m.MAV_STATE_STANDBY

    def plant_time_usec(self) -> int | None:
        """Plant time of the last PRUNEFC_HIL_STATE received."""
        st = self.latest.get("PRUNEFC_HIL_STATE")
        return None if st is None else st.time_usec

    def refresh(self) -> None:
        """Ask for the sim's HEARTBEAT and state now (``MAV_CMD_REQUEST_MESSAGE``)."""
        self._command(_m.MAV_CMD_REQUEST_MESSAGE, _m.MAVLINK_MSG_ID_HEARTBEAT)

    def wait_held(self, t_s: float | None = None, timeout: float | None = None) -> int:
        """Wait until the plant is held (at ``t_s`` if given); returns the plant time in microseconds."""
        want = None if t_s is None else int(round(t_s * 1e6))

        def ok():
            st = self.latest.get("PRUNEFC_HIL_STATE")
            if not self.held or st is None:
                return None
            if want is not None and st.time_usec != want:
                return None
            return st.time_usec or -1
        try:
            t = self._wait(ok, min(0.5, timeout or self.timeout), "a hold")
        except GcsError:
            self.refresh()
            t = self._wait(ok, timeout, f"the plant to hold{'' if t_s is None else f' at {t_s:g} s'}")
        return max(int(t), 0)

    def hold_at(self, t_s: float | None = None) -> None:
        """Schedule a hold at plant time ``t_s`` (None: the next tick not yet sent)."""
        result = self._command(_m.MAV_CMD_DO_PAUSE_CONTINUE, 0, math.nan if t_s is None else t_s)
        if result != _m.MAV_RESULT_ACCEPTED:
            raise GcsError(f"sim refused a hold at {t_s} s (plant already past it?)", result)

    def resume(self) -> None:
        """Release the current hold."""
        with self._cond:
            self.latest.pop("HEARTBEAT", None)
        result = self._command(_m.MAV_CMD_DO_PAUSE_CONTINUE, 1)
        if result != _m.MAV_RESULT_ACCEPTED:
            raise GcsError("sim refused to resume: it is not held", result)
