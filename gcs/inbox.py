"""What the vehicle has said, kept for the waits: the latest of each message, texts, ACKs, parameters, its clock."""
from __future__ import annotations

import threading
from collections import deque
from typing import Any, Callable, Iterable

from prunefc.wallclock import SYSTEM, WallClock

from .errors import GcsError
from .statustext import StatusTextAssembler
from .waiting import wait_on_condition
from .wire import m as _m
from .wire import text as _text


class Inbox:
    """The bookkeeping of received messages, and blocking waits on it.

    :meth:`record` (called from the reader thread) updates everything under
    :attr:`cond` and notifies it; :meth:`wait_until` re-checks a predicate on
    every notify.  ``timeout`` is the session's default wait (wall seconds).
    """

    def __init__(self, timeout: float = 10.0, log: Callable[[str], None] | None = None,
                 wall: WallClock = SYSTEM) -> None:
        self.wall = wall
        self.timeout = timeout
        self.log = log or (lambda text: None)
        self.cond = threading.Condition()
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
        self.acks: deque[Any] = deque(maxlen=64)            # recent COMMAND_ACKs not yet claimed

    def record(self, msg: Any) -> None:
        """Take one received message (not ``BAD_DATA``) into the bookkeeping and wake the waits."""
        mtype = msg.get_type()
        with self.cond:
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
                self.acks.append(msg)
            elif mtype == "PARAM_VALUE":
                name = _text(msg.param_id)
                self.params[name] = (float(msg.param_value), int(msg.param_type))
                self.param_index[int(msg.param_index)] = name
                self.param_count = int(msg.param_count)
            self.cond.notify_all()

    def wait_until(self, predicate: Callable[[], Any], timeout: float | None = None, what: str = "condition") -> Any:
        """Block until ``predicate()`` is truthy (checked on every message); GcsError on timeout."""
        seconds = self.timeout if timeout is None else timeout
        value = wait_on_condition(self.cond, predicate, seconds, self.wall)
        if not value:
            raise GcsError(f"timed out after {seconds:g} s waiting for {what}")
        return value

    def wait_message(self, mtype: str, timeout: float | None = None, newer_than: Any = None) -> Any:
        """The next ``mtype`` message (a newer one than ``newer_than`` if given)."""
        with self.cond:
            start = self.counts.get(mtype, 0)

        def fresh():
            msg = self.latest.get(mtype)
            return msg if self.counts.get(mtype, 0) > start and msg is not newer_than else None
        return self.wait_until(fresh, timeout, mtype)

    def statustexts_since(self, t_wall: float) -> list[str]:
        """Texts the vehicle sent since wall time ``t_wall`` (``self.wall.monotonic()``)."""
        with self.cond:
            return [text for t, _, text in self.statustexts if t >= t_wall]

    def refusal_since(self, t_wall: float, words: Iterable[str]) -> str | None:
        """The first text since wall time ``t_wall`` containing any of ``words`` (a refusal's reason), or None."""
        for text in self.statustexts_since(t_wall):
            if any(w in text for w in words):
                return text
        return None
