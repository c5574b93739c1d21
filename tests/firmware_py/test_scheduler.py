"""Scheduler accounting on a synthetic load, with a scripted execution-time clock.

The scheduler reads execution times from the wall clock it is given; here
that is a :class:`prunefc.wallclock.ManualClock` the task itself advances by a
known amount, so every statistic has an exact expected value (numpy's percentile
of the same list is the oracle for the median and p99).
"""
from __future__ import annotations

import numpy as np
import pytest

from firmware_py import scheduler as S
from firmware_py.clock import HilClock, MonotonicClock
from prunefc.wallclock import ManualClock


class ScriptedClock(ManualClock):
    """A manual wall clock whose nanosecond count a task sets directly (``clk.ns += ...``)."""

    @property
    def ns(self) -> int:
        return self.monotonic_ns()

    @ns.setter
    def ns(self, value: int) -> None:
        self.advance_ns(value - self.monotonic_ns())


@pytest.fixture
def clk():
    return ScriptedClock(start_s=0.0)


def test_exec_statistics_misses_and_load_on_a_synthetic_load(clk):
    rng = np.random.default_rng(3)
    exec_us = rng.integers(50, 400, 1000).astype(int)
    exec_us[::100] = 1500                 # ten runs exceed the 1 ms deadline
    it = iter(exec_us)

    def work(now_us):
        clk.ns += int(next(it)) * 1000

    sch = S.Scheduler(clk)
    task = sch.add("control", 1000, work, window=4096)
    for k in range(1000):
        sch.run_due(k * 1000)
    s = sch.summary(task)
    assert s.runs == 1000
    assert s.exec_min_us == exec_us.min() and s.exec_max_us == exec_us.max()
    assert s.exec_p50_us == pytest.approx(np.percentile(exec_us, 50))
    assert s.exec_p99_us == pytest.approx(np.percentile(exec_us, 99))
    assert s.deadline_misses == 10
    assert s.overruns == 0
    assert s.load_percent == pytest.approx(100.0 * exec_us.sum() / (1000 * 1000))
    assert sch.load_percent(task) == s.load_percent        # SYS_STATUS's cheap path: the same number
    assert S.percent_to_sys_status_load(s.load_percent) == round(10 * s.load_percent)


def test_skipped_periods_are_overruns_and_releases_stay_on_the_grid(clk):
    runs = []
    sch = S.Scheduler(clk)
    task = sch.add("t", 1000, lambda now: runs.append(now))
    for now in (0, 1000, 4500, 5000, 6000):
        sch.run_due(now)
    # at 4500 the releases 2000 and 3000 were missed (2 overruns) and 4000 runs 500 us late;
    # the next release is 5000, on the grid, with no catch-up burst
    assert runs == [0, 1000, 4500, 5000, 6000]
    assert task.stats.overruns == 2
    lates = list(task.stats.recent_late_us())
    assert lates == [0, 0, 500, 0, 0]
    # 500 us late + 0 us of work is inside the 1000 us deadline
    assert task.stats.deadline_misses == 0


def test_lateness_plus_execution_beyond_the_deadline_is_a_miss(clk):
    def work(now):
        clk.ns += 600_000

    sch = S.Scheduler(clk)
    task = sch.add("t", 1000, work)
    sch.run_due(0)          # on time, 600 us
    sch.run_due(1500)       # 500 us late + 600 us = 1100 us > 1000 us
    assert task.stats.deadline_misses == 1


def test_priority_order_and_rates_in_simulated_time(clk):
    order = []
    sch = S.Scheduler(clk)
    sch.add("slow", 1_000_000, lambda now: order.append(("hb", now)), priority=4)
    sch.add("fast", 10_000, lambda now: order.append(("tel", now)), priority=5)
    ctrl = sch.add("control", 1000, lambda now: order.append(("ctl", now)), priority=0)
    for k in range(3000):            # 3 s of 1 ms plant steps, control event-triggered as in lockstep
        sch.run_task(ctrl, k * 1000)
        sch.run_due(k * 1000, skip=ctrl)
    names = [n for n, _ in order]
    assert names.count("ctl") == 3000 and names.count("tel") == 300 and names.count("hb") == 3
    assert order[:3] == [("ctl", 0), ("hb", 0), ("tel", 0)]
    assert ctrl.stats.overruns == 0


def test_event_runs_are_accounted_without_a_release_grid(clk):
    sch = S.Scheduler(clk)
    task = sch.add("gcs", 10_000, lambda now: None)
    task.enabled = False
    for k in range(5):
        sch.run_event(task, 12345 * k, lambda now: setattr(clk, "ns", clk.ns + 20_000_000 if k == 4 else clk.ns + 1000))
    assert task.stats.runs == 5
    assert task.stats.deadline_misses == 1     # the 20 ms one exceeds the 10 ms deadline
    assert sch.run_due(10**9) == 0             # disabled: never released by the clock


def test_hil_clock_never_runs_backwards():
    c = HilClock()
    assert c.set(1000) and c.now_us() == 1000
    assert c.set(5000) and c.now_us() == 5000
    assert not c.set(0)                       # plant restarted
    assert c.now_us() == 5000
    assert c.set(1000) and c.now_us() == 6000
    m = MonotonicClock()
    a = m.now_us()
    assert m.now_us() >= a >= 0


def test_bad_periods_are_refused():
    sch = S.Scheduler()
    with pytest.raises(ValueError):
        sch.add("x", 0, lambda now: None)
    sch.add("y", 10, lambda now: None)
    with pytest.raises(ValueError):
        sch.add("y", 10, lambda now: None)


def test_the_summary_percentiles_are_numpys():
    """The partial-sort p50/p99 of the summaries against ``np.percentile`` (linear), bit for bit."""
    rng = np.random.default_rng(11)
    for n in [1, 2, 3, 4, 99, 100, 101, 2047, 2048]:
        for k in range(20):
            a = rng.integers(0, 10**6, n).astype(np.float64) / 1000.0 if k % 2 else rng.normal(0.0, 50.0, n)
            if k % 5 == 0:
                a[: n // 2] = a[0]                 # ties
            want = np.percentile(a, [50.0, 99.0])
            assert S._p50_p99(a) == (float(want[0]), float(want[1]))
