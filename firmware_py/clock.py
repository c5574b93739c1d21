"""The firmware's time base: HIL time in lockstep, the monotonic wall clock in real time.

Both clocks count integer microseconds since boot, as an MCU's timer would.  The
scheduler reads only :meth:`now_us`; the application decides which clock drives it.
"""
from __future__ import annotations

from prunefc.wallclock import SYSTEM, WallClock


class MonotonicClock:
    """Wall-clock time since construction, integer microseconds (real-time mode)."""

    def __init__(self, wall: WallClock = SYSTEM) -> None:
        self._wall = wall
        self._t0 = wall.monotonic_ns()

    def now_us(self) -> int:
        """Microseconds since boot."""
        return (self._wall.monotonic_ns() - self._t0) // 1000


class HilClock:
    """Time set by the plant: the ``time_usec`` of the last state received (lockstep mode).

    It never runs backwards: a plant that restarts from zero is reported by
    :meth:`set` returning ``False`` and the clock keeps counting from where it was
    (``offset_us`` absorbs the jump), so task releases stay ordered.
    """

    def __init__(self) -> None:
        self._now = 0
        self._offset = 0
        self._last_plant = None

    def set(self, plant_time_us: int) -> bool:
        """Advance to the plant's time; returns False when the plant's time went backwards."""
        ok = True
        if self._last_plant is not None and plant_time_us < self._last_plant:
            # the plant restarted: keep our own time monotonic
            self._offset = self._now - plant_time_us
            ok = False
        self._last_plant = plant_time_us
        self._now = plant_time_us + self._offset
        return ok

    def now_us(self) -> int:
        """Microseconds since boot, in plant time."""
        return self._now
