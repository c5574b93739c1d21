"""Readings of the latest telemetry: armed, position, landed state, and a one-line status to print or watch."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from prunefc.wallclock import SYSTEM, WallClock

from .inbox import Inbox
from .wire import m as _m


def print_line(line: str) -> None:
    """Print one status line at once (a watch is read live)."""
    print(line, flush=True)


class Telemetry:
    """What the latest messages in ``inbox`` say about the vehicle."""

    def __init__(self, inbox: Inbox, wall: WallClock = SYSTEM) -> None:
        self.inbox = inbox
        self.wall = wall

    @property
    def armed(self) -> bool:
        """Whether the last HEARTBEAT says armed."""
        hb = self.inbox.latest.get("HEARTBEAT")
        return bool(hb is not None and hb.base_mode & _m.MAV_MODE_FLAG_SAFETY_ARMED)

    def position(self) -> np.ndarray | None:
        """Latest ``LOCAL_POSITION_NED`` position (m), or None."""
        lp = self.inbox.latest.get("LOCAL_POSITION_NED")
        return None if lp is None else np.array([lp.x, lp.y, lp.z])

    def landed_state(self) -> int | None:
        """``MAV_LANDED_STATE`` of the last ``EXTENDED_SYS_STATE``, or None."""
        msg = self.inbox.latest.get("EXTENDED_SYS_STATE")
        return None if msg is None else msg.landed_state

    def status_line(self) -> str:
        """One line of the latest telemetry: time, armed, position, attitude, arms, load."""
        latest = self.inbox.latest
        lp = latest.get("LOCAL_POSITION_NED")
        att = latest.get("ATTITUDE")
        ds = latest.get("PRUNEFC_DEFORM_STATUS")
        ss = latest.get("SYS_STATUS")
        parts = [f"t={self.inbox.time_boot_ms / 1000:8.3f}s", "ARMED" if self.armed else "disarmed"]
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
              out: Callable[[str], None] = print_line) -> None:
        """Print :meth:`status_line` ``rate`` times a wall second, for ``duration`` s (None: until Ctrl-C)."""
        end = None if duration is None else self.wall.monotonic() + duration
        while end is None or self.wall.monotonic() < end:
            out(self.status_line())
            self.wall.sleep(1.0 / max(rate, 0.1))
