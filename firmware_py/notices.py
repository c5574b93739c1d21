"""STATUSTEXT without storms: the same warning at most once per interval on each channel.

A ground station that repeats a request the firmware refuses (a poll every
two seconds, a script in a loop) would otherwise get one identical
``STATUSTEXT`` per request on every link, and a console fills with nothing
else.  :class:`RepeatLimiter` lets a text through on a channel (a GCS link, the
firmware's stderr) when that channel has not carried it for ``interval_s`` of
wall time; the repeats in between are counted, and the next time the text goes
out it says how many were left out.  Wall time, because the point is what a
person reads: in lockstep the plant's clock can run many times faster.
"""
from __future__ import annotations

from prunefc.wallclock import WallClock

#: wall seconds during which an identical warning is not repeated on one channel
REPEAT_INTERVAL_S = 10.0
#: texts remembered per limiter before the stale ones are forgotten (bounds the memory a flood can take)
MAX_REMEMBERED = 256


class RepeatLimiter:
    """Decides, per (channel, text), whether a text goes out now, and what it says about the repeats."""

    def __init__(self, wall: WallClock, interval_s: float = REPEAT_INTERVAL_S,
                 max_remembered: int = MAX_REMEMBERED) -> None:
        self._wall = wall
        self.interval_s = float(interval_s)
        self._max = int(max_remembered)
        # (channel, text) -> [wall time it last went out, repeats left out since]
        self._seen: dict[tuple[str, str], list] = {}
        self.suppressed = 0          # repeats left out since boot, every channel

    def admit(self, channel: str, text: str) -> str | None:
        """The text to send on ``channel`` now (with a count of left-out repeats), or None to leave it out."""
        now = self._wall.monotonic()
        key = (channel, text)
        entry = self._seen.get(key)
        if entry is not None and now - entry[0] < self.interval_s:
            entry[1] += 1
            self.suppressed += 1
            return None
        left_out = entry[1] if entry is not None else 0
        if entry is None and len(self._seen) >= self._max:
            self._forget_stale(now)
        self._seen[key] = [now, 0]
        if left_out:
            return f"{text} ({left_out} repeat{'s' if left_out != 1 else ''} not shown)"
        return text

    def _forget_stale(self, now: float) -> None:
        """Drop texts not sent for an interval (their repeat counts go with them); the oldest half if none is."""
        stale = [k for k, (t, _) in self._seen.items() if now - t >= self.interval_s]
        if not stale:
            stale = sorted(self._seen, key=lambda k: self._seen[k][0])[: self._max // 2]
        for k in stale:
            del self._seen[k]
