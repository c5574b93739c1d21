"""Where a lockstep pair of processes runs: both on one CPU.

In lockstep the plant simulator and the firmware never compute at the same
time: each waits for the other's answer.  Left to the scheduler, the two often
land on different CPUs, and then every half tick is a cross-CPU wake-up (an
inter-processor interrupt, an idle-state exit, caches that never warm up).
Measured on the 2-core development machine, load about 2.3, switching the
affinity of one running lockstep pair back and forth every 2.5 s: 4,570-6,000
ticks/s free, 6,000-8,300 ticks/s on one CPU, with the CPU time per tick of
both processes down by a quarter to a half (docs/gcs.md).  Real-time runs are
left alone: there the two processes have their own clocks and may overlap.

``PRUNEFC_NO_PIN=1`` in the environment turns this off.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from prunefc.wallclock import SYSTEM, WallClock


def _cpu_idle_times() -> dict[int, int]:
    """Idle + iowait jiffies per CPU from ``/proc/stat`` (empty where there is no procfs)."""
    out: dict[int, int] = {}
    try:
        lines = Path("/proc/stat").read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        name, *fields = line.split()
        if name.startswith("cpu") and name[3:].isdigit() and len(fields) >= 5:
            out[int(name[3:])] = int(fields[3]) + int(fields[4])
    return out


def idlest_cpu(cpus: Sequence[int], sample_s: float = 0.05, wall: WallClock = SYSTEM) -> int:
    """The CPU of ``cpus`` with the most idle time over the next ``sample_s`` seconds (the first on a tie)."""
    a = _cpu_idle_times()
    wall.sleep(sample_s)
    b = _cpu_idle_times()
    return max(sorted(cpus), key=lambda c: b.get(c, 0) - a.get(c, 0))


def colocate(pids: Sequence[int], cpu: int | None = None) -> int | None:
    """Pin every process of ``pids`` to one CPU; returns it, or None when nothing was done.

    The CPU is ``cpu`` if given, else the one the first process is already
    pinned to (a restarted firmware joins its sim), else the idlest one this
    process may use.  Nothing is done with one usable CPU, without
    ``sched_setaffinity`` (not Linux), with ``PRUNEFC_NO_PIN=1``, or when a
    process has gone; never raises.
    """
    if os.environ.get("PRUNEFC_NO_PIN") == "1" or not hasattr(os, "sched_setaffinity") or not pids:
        return None
    try:
        allowed = sorted(os.sched_getaffinity(0))
        if len(allowed) < 2:
            return None
        if cpu is None:
            first = os.sched_getaffinity(pids[0])
            cpu = next(iter(first)) if len(first) == 1 else idlest_cpu(allowed)
        for pid in pids:
            os.sched_setaffinity(pid, {cpu})
    except OSError:
        return None
    return cpu
