"""``prunefc bench`` provider: how a sweep scales with Dask workers.

The same small sweep (``wind-4``, ADRC and PID, a few seeds, shortened) runs on
a ``LocalCluster`` of one worker and then of two, in this process; the figures
are runs per second of each and their ratio (``sweep_speedup_2_workers``: 2.0
is perfect scaling, what two cores can give at most), plus whether the two
summaries are equal (they must be: a run does not depend on where it ran).
The cluster's start-up is outside the timed part.
"""
from __future__ import annotations

from typing import Any

from prunefc.wallclock import SYSTEM, WallClock

from . import sweep


def bench(quick: bool = False, wall: WallClock = SYSTEM) -> dict[str, Any]:
    """``sweep_runs_per_s_1_worker``, ``sweep_runs_per_s_2_workers``, ``sweep_speedup_2_workers``,
    ``sweep_summary_equal``."""
    seeds = 2 if quick else 4
    specs = sweep.plan(["wind-4"], ["adrc", "pid"], range(seeds), duration_s=2.0 if quick else 8.0)
    out: dict[str, Any] = {"sweep_runs": len(specs)}
    summaries = []
    for workers in (1, 2):
        with sweep.cluster(workers) as client:
            client.wait_for_workers(workers)
            sweep.run(specs[:1], client=client, progress=False)      # warm: imports and builds on the workers
            t0 = wall.perf_counter()
            rows = sweep.run(specs, client=client, progress=False)
            elapsed = wall.perf_counter() - t0
        key = "1_worker" if workers == 1 else f"{workers}_workers"
        out[f"sweep_runs_per_s_{key}"] = len(specs) / elapsed
        summaries.append(sweep.summarize(rows)["summary"])
    out["sweep_speedup_2_workers"] = out["sweep_runs_per_s_2_workers"] / out["sweep_runs_per_s_1_worker"]
    out["sweep_summary_equal"] = summaries[0] == summaries[1]
    return out
