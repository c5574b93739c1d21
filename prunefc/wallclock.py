"""The host's wall clocks behind one injectable object.

Every piece of prunefc that reads the real time (timeouts, failsafes that also
require wall time, rate limits, the signing timestamp, benchmarks, waits on a
deadline) asks a :class:`WallClock` for it instead of calling :mod:`time`
directly.  Production code uses :data:`SYSTEM`; a test that needs wall time to
pass hands in a :class:`ManualClock` and moves it explicitly, so its verdict
never depends on how fast the machine runs.

This is not the firmware's time base (HIL time in lockstep); see
``firmware_py.clock``, which builds its real-time clock on top of this one.
"""
from __future__ import annotations

import threading
import time


class WallClock:
    """The real clocks of the host (monotonic, high-resolution and epoch), and sleeping."""

    def monotonic(self) -> float:
        """Seconds on a clock that never steps back (deadlines, timeouts)."""
        return time.monotonic()

    def monotonic_ns(self) -> int:
        """Nanoseconds on the monotonic clock."""
        return time.monotonic_ns()

    def perf_counter(self) -> float:
        """Seconds on the highest-resolution clock (measuring durations)."""
        return time.perf_counter()

    def perf_counter_ns(self) -> int:
        """Nanoseconds on the highest-resolution clock."""
        return time.perf_counter_ns()

    def time(self) -> float:
        """Seconds since the Unix epoch (may step: only for stamps, never for durations)."""
        return time.time()

    def time_ns(self) -> int:
        """Nanoseconds since the Unix epoch."""
        return time.time_ns()

    def sleep(self, seconds: float) -> None:
        """Block for ``seconds``."""
        if seconds > 0:
            time.sleep(seconds)


#: the process's real clock: the default of every component that takes a ``wall`` argument
SYSTEM = WallClock()
# The readings the 1 kHz paths take several times a tick go straight to :mod:`time` on the
# real clock: the same functions without a Python frame each (the methods stay the interface,
# and the one a ManualClock overrides).
SYSTEM.monotonic = time.monotonic               # type: ignore[method-assign]
SYSTEM.perf_counter_ns = time.perf_counter_ns   # type: ignore[method-assign]


class ManualClock(WallClock):
    """A wall clock that moves only when told to (tests).

    All readings derive from one integer nanosecond counter, so monotonic,
    perf_counter and epoch time move together. :meth:`sleep` advances the clock
    instead of blocking, so code that sleeps in a loop runs through at once.
    Thread-safe: a test thread may advance it while a firmware thread reads it.
    """

    def __init__(self, start_s: float = 1000.0, epoch_s: float = 1_767_225_600.0) -> None:
        self._ns = int(round(start_s * 1e9))
        self._epoch_ns = int(round(epoch_s * 1e9)) - self._ns
        self._lock = threading.Lock()

    def advance(self, seconds: float) -> None:
        """Move the clock forward by ``seconds`` (never backwards)."""
        self.advance_ns(int(round(seconds * 1e9)))

    def advance_ns(self, ns: int) -> None:
        """Move the clock forward by exactly ``ns`` nanoseconds."""
        if ns < 0:
            raise ValueError("a wall clock does not run backwards")
        with self._lock:
            self._ns += int(ns)

    def monotonic(self) -> float:
        return self._ns / 1e9

    def monotonic_ns(self) -> int:
        return self._ns

    def perf_counter(self) -> float:
        return self._ns / 1e9

    def perf_counter_ns(self) -> int:
        return self._ns

    def time(self) -> float:
        return (self._ns + self._epoch_ns) / 1e9

    def time_ns(self) -> int:
        return self._ns + self._epoch_ns

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.advance(seconds)
