"""``prunefc bench``: the host speed figures of every part, with the machine described.

Each part owns its measurements in a module exposing
``bench(quick: bool) -> dict[str, float | int | str]``; this command runs them in
one process, one after the other, and merges the keys.  Figures are ratios or
rates measured in the same run, never compared with a stored wall-clock number.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
from typing import Any

#: modules that contribute figures, in the order they run
PROVIDERS = [
    "sim_bridge.bench",       # plant_steps_per_s, plant_reference_steps_per_s
    "lab.kernel_bench",       # control_tick_us, reference_tick_us
    "lab.loop_bench",         # inprocess_ticks_per_s
    "lab.fw_bench",           # fw_tick_us, fw_control_task_p50/p99/max_us (the firmware process's own work),
                              # fw_kernels_tick_us (its kernels, timed between its batches)
    "lab.link_bench",         # lockstep_ticks_per_s, pingpong_per_s, realtime jitter
    "lab.mcu.bench",          # mcu_f405_cycles_per_tick, emulated/counted ticks per second
    "lab.mcu.pil_bench",      # pil_ticks_per_s: the closed loop with the MCU in it, and where its time goes
    "lab.sweep_bench",        # sweep_runs_per_s_1_worker / _2_workers, sweep_speedup_2_workers (Dask scaling)
]


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    info: dict[str, Any] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
    }
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu_model"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numpy
    info["numpy"] = numpy.__version__
    return info


def run(quick: bool = False, only: list[str] | None = None) -> dict[str, Any]:
    """Run every available provider and merge their figures."""
    result: dict[str, Any] = {"machine": machine()}
    skipped = {}
    for name in PROVIDERS:
        if only and not any(o in name for o in only):
            continue
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            skipped[name] = f"not available: {exc.name}"
            continue
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        result.update(module.bench(quick=quick))
    if skipped:
        result["skipped"] = skipped
    result.update(ratios(result))
    return result


def ratios(r: dict[str, Any]) -> dict[str, float]:
    """The host-speed ratios of docs/performance.md, from figures of one run (those it has the inputs of).

    - ``inprocess_c_fraction``: the share of an in-process tick spent in the C parts (one plant step, one
      estimator tick, one control tick, as measured alone): ``inprocess_ticks_per_s * (1 / plant_steps_per_s
      + kernels_tick_us / 1e6)``; the rest is the Python around them (the sensor models among it);
      ``inprocess_c_fraction_hover`` the same with the plant step of that loop's own hover
      (``plant_hover_step_us``): the demanding manoeuvre of ``plant_steps_per_s`` costs about twice a
      hover step, which can put the first above 1;
    - ``fw_control_vs_kernels``: the firmware's control task (median) over the kernels it calls, timed
      between the firmware's own batches (``fw_kernels_tick_us``; ``kernels_tick_us`` where that is missing);
    - ``lockstep_vs_pingpong``: lockstep ticks per second over the bare pymavlink ping-pong's round trips.
    """
    out: dict[str, float] = {}
    if {"inprocess_ticks_per_s", "plant_steps_per_s", "kernels_tick_us"} <= r.keys():
        out["inprocess_c_fraction"] = r["inprocess_ticks_per_s"] * (1.0 / r["plant_steps_per_s"]
                                                                    + r["kernels_tick_us"] * 1e-6)
    if {"inprocess_ticks_per_s", "plant_hover_step_us", "kernels_tick_us"} <= r.keys():
        out["inprocess_c_fraction_hover"] = r["inprocess_ticks_per_s"] * (r["plant_hover_step_us"]
                                                                          + r["kernels_tick_us"]) * 1e-6
    kernels = r.get("fw_kernels_tick_us", r.get("kernels_tick_us"))
    if "fw_control_task_p50_us" in r and kernels is not None:
        out["fw_control_vs_kernels"] = r["fw_control_task_p50_us"] / kernels
    if {"lockstep_ticks_per_s", "pingpong_per_s"} <= r.keys():
        out["lockstep_vs_pingpong"] = r["lockstep_ticks_per_s"] / r["pingpong_per_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: ``prunefc bench [--json] [--quick] [--only NAME]``."""
    ap = argparse.ArgumentParser(prog="prunefc bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--quick", action="store_true", help="shorter runs (noisier figures)")
    ap.add_argument("--only", action="append", help="run only providers whose module name contains this")
    args = ap.parse_args(argv)
    result = run(quick=args.quick, only=args.only)
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
    else:
        for key, value in sorted(result.items()):
            if isinstance(value, dict):
                continue
            print(f"{key:32s} {value:.6g}" if isinstance(value, float) else f"{key:32s} {value}")
    return 0
