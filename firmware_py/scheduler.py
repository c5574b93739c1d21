"""Fixed-rate task scheduler with per-task execution-time accounting.

Each :class:`Task` has a period and a deadline (the period unless given).  The
scheduler is told the time (:meth:`Scheduler.run_due`); it runs, in priority
order, every task whose release time has come, and measures each run on the
host's high-resolution clock.  Time itself comes from outside: the plant's
``time_usec`` in lockstep, the monotonic wall clock in real time
(:mod:`firmware_py.clock`).

What is counted, per task (docs/mavlink.md, "Timing"):

- execution time of every run (host nanoseconds), kept in a preallocated ring of
  the last ``window`` runs for min / median / p99 / max;
- ``lateness``: scheduler time at start minus release time (the release jitter);
- a **deadline miss** when lateness + execution time exceeds the deadline.  In
  lockstep the scheduler's time does not move while a task runs, so this is
  "host execution time exceeded the budget the MCU would have";
- an **overrun** for every release that was skipped because the task was still
  busy or the scheduler came too late (the task runs once and is re-aligned to
  its period grid, never bursts to catch up);
- ``load``: execution time over elapsed period time in the window, in percent.
"""
from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from prunefc.wallclock import SYSTEM, WallClock


@dataclass
class TaskSummary:
    """One task's statistics: execution times in microseconds, counts since boot."""

    name: str
    period_us: int
    runs: int
    deadline_misses: int
    overruns: int
    exec_min_us: float
    exec_p50_us: float
    exec_p99_us: float
    exec_max_us: float
    late_p50_us: float
    late_p99_us: float
    late_max_us: float
    load_percent: float


class TaskStats:
    """Preallocated execution-time record of one task (no allocation per run)."""

    def __init__(self, window: int = 2048) -> None:
        self.window = int(window)
        # array.array: a scalar store per run is several times cheaper than into a numpy array
        self._exec_ns = array("q", bytes(8 * self.window))
        self._late_us = array("q", bytes(8 * self.window))
        self._i = 0
        self._n = 0
        self.runs = 0
        self.deadline_misses = 0
        self.overruns = 0
        self.exec_min_ns = 0
        self.exec_max_ns = 0

    def record(self, exec_ns: int, late_us: int, missed: bool) -> None:
        """Add one run."""
        i = self._i
        self._exec_ns[i] = exec_ns
        self._late_us[i] = late_us
        self._i = i + 1 if i + 1 < self.window else 0
        if self._n < self.window:
            self._n += 1
        if self.runs == 0 or exec_ns < self.exec_min_ns:
            self.exec_min_ns = exec_ns
        if exec_ns > self.exec_max_ns:
            self.exec_max_ns = exec_ns
        self.runs += 1
        if missed:
            self.deadline_misses += 1

    def recent_exec_us(self) -> np.ndarray:
        """Execution times of the runs in the window, microseconds (a copy)."""
        return np.frombuffer(self._exec_ns, dtype=np.int64, count=self._n).astype(np.float64) / 1000.0

    def recent_late_us(self) -> np.ndarray:
        """Release lateness of the runs in the window, microseconds (a copy)."""
        return np.frombuffer(self._late_us, dtype=np.int64, count=self._n).astype(np.float64)


@dataclass
class Task:
    """A periodic job: ``fn(now_us)`` called once per release."""

    name: str
    period_us: int
    fn: Callable[[int], object]
    priority: int = 10           # lower runs first among tasks due at the same time
    deadline_us: int = 0         # 0 -> the period
    task_id: int = 0
    enabled: bool = True
    next_release_us: int = 0
    stats: TaskStats = field(default_factory=TaskStats)

    def __post_init__(self) -> None:
        if self.period_us <= 0:
            raise ValueError(f"task {self.name}: period must be positive, got {self.period_us}")
        if self.deadline_us <= 0:
            self.deadline_us = self.period_us

    def set_period(self, period_us: int, now_us: int) -> None:
        """Change the rate (``SET_MESSAGE_INTERVAL``); the next release is one new period from now."""
        if period_us <= 0:
            raise ValueError("period must be positive")
        self.period_us = int(period_us)
        self.deadline_us = self.period_us
        self.next_release_us = now_us + self.period_us


class Scheduler:
    """Runs :class:`Task` objects at their fixed rates on a clock given by the caller.

    ``wall`` measures the execution times (its high-resolution counter); a test
    passes a :class:`prunefc.wallclock.ManualClock` to make them exact.
    """

    def __init__(self, wall: WallClock = SYSTEM) -> None:
        self._perf_ns = wall.perf_counter_ns
        self.tasks: list[Task] = []
        self._by_name: dict[str, Task] = {}

    def add(self, name: str, period_us: int, fn: Callable[[int], object], priority: int = 10,
            deadline_us: int = 0, start_us: int = 0, window: int = 2048) -> Task:
        """Register a task; its first release is at ``start_us``."""
        if name in self._by_name:
            raise ValueError(f"task {name} already exists")
        task = Task(name=name, period_us=int(period_us), fn=fn, priority=priority, deadline_us=int(deadline_us),
                    task_id=len(self.tasks), next_release_us=int(start_us), stats=TaskStats(window))
        self.tasks.append(task)
        self.tasks.sort(key=lambda t: (t.priority, t.task_id))
        self._by_name[name] = task
        return task

    def task(self, name: str) -> Task:
        """The task called ``name`` (KeyError if none)."""
        return self._by_name[name]

    def run_task(self, task: Task, now_us: int) -> None:
        """Run one task now (an event-triggered release, e.g. the lockstep control tick) and account it.

        Releases of the period grid that passed before ``now_us`` without a run
        count as overruns; the next release is the first grid point after ``now_us``.
        """
        release = task.next_release_us
        late = now_us - release
        period = task.period_us
        if late >= period:
            skipped = late // period
            task.stats.overruns += skipped
            release += skipped * period
            late = now_us - release
        elif late < 0:
            # triggered early (lockstep tick ahead of the grid): account against now
            release = now_us
            late = 0
        perf_ns = self._perf_ns
        t0 = perf_ns()
        task.fn(now_us)
        exec_ns = perf_ns() - t0
        task.stats.record(exec_ns, late, late * 1000 + exec_ns > task.deadline_us * 1000)
        task.next_release_us = release + period

    def run_event(self, task: Task, now_us: int, fn: Callable[[int], object]) -> None:
        """Run ``fn`` as an event-driven job accounted under ``task`` (execution time only, no release grid).

        Used for work released by arrivals (a frame on a link), which has no
        period to be late against; a run longer than the task's deadline still
        counts as a deadline miss.
        """
        perf_ns = self._perf_ns
        t0 = perf_ns()
        fn(now_us)
        exec_ns = perf_ns() - t0
        task.stats.record(exec_ns, 0, exec_ns > task.deadline_us * 1000)

    def run_due(self, now_us: int, skip: Task | None = None) -> int:
        """Run every enabled task whose release time is at or before ``now_us``; returns how many ran."""
        ran = 0
        for task in self.tasks:
            if task is skip or not task.enabled or task.next_release_us > now_us:
                continue
            self.run_task(task, now_us)
            ran += 1
        return ran

    def next_release_us(self) -> int:
        """The earliest release among enabled tasks (for sleeping until it in real time)."""
        return min((t.next_release_us for t in self.tasks if t.enabled), default=0)

    def summary(self, task: Task) -> TaskSummary:
        """Statistics of one task over its window (allocates: call from a background task)."""
        st = task.stats
        ex = st.recent_exec_us()
        late = st.recent_late_us()
        if ex.size:
            p50, p99 = _p50_p99(ex)
            l50, l99 = _p50_p99(late)
            lmax = float(late.max())
            load = _load_percent(ex, task.period_us)
        else:
            p50 = p99 = l50 = l99 = lmax = load = 0.0
        return TaskSummary(name=task.name, period_us=task.period_us, runs=st.runs,
                           deadline_misses=st.deadline_misses, overruns=st.overruns,
                           exec_min_us=st.exec_min_ns / 1000.0, exec_p50_us=float(p50), exec_p99_us=float(p99),
                           exec_max_us=st.exec_max_ns / 1000.0, late_p50_us=float(l50), late_p99_us=float(l99),
                           late_max_us=lmax, load_percent=load)

    def load_percent(self, task: Task) -> float:
        """The task's ``load_percent`` of :meth:`summary` (its window's time over its periods), without the
        percentiles (SYS_STATUS reads only this, twice a second)."""
        return _load_percent(task.stats.recent_exec_us(), task.period_us)

    def summaries(self) -> list[TaskSummary]:
        """:meth:`summary` of every task, in registration order."""
        return [self.summary(t) for t in sorted(self.tasks, key=lambda t: t.task_id)]


def _load_percent(exec_us: np.ndarray, period_us: int) -> float:
    """The window's execution time over as many periods, in percent (0 for an empty window)."""
    return 100.0 * float(exec_us.sum()) / (exec_us.size * period_us) if exec_us.size else 0.0


def _p50_p99(a: np.ndarray) -> tuple[float, float]:
    """``np.percentile(a, [50, 99])`` (its default, linear interpolation, the same arithmetic) from one
    partial sort: numpy's general path cost ~40 us a call, and the timing report makes a dozen a second."""
    n = a.size
    idx = []
    for p in (50.0, 99.0):
        v = p / 100.0 * (n - 1)
        lo = int(math.floor(v))
        idx.append((lo, min(lo + 1, n - 1), v - lo))
    part = np.partition(a, sorted({k for lo, hi, _ in idx for k in (lo, hi)}))
    out = []
    for lo, hi, t in idx:
        x, y = float(part[lo]), float(part[hi])
        d = y - x
        # numpy's _lerp: from the nearer end, so that t = 1 gives y exactly
        out.append(y - d * (1.0 - t) if t >= 0.5 else x + d * t)
    return out[0], out[1]


def percent_to_sys_status_load(load_percent: float) -> int:
    """``SYS_STATUS.load`` is in units of 0.1 % (0..1000)."""
    if not math.isfinite(load_percent):
        return 1000
    return int(min(1000, max(0, round(load_percent * 10.0))))
