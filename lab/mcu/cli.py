"""``prunefc mcu-budget``: the firmware tick's cycle budget (estimator + controller) on MCU targets."""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from .targets import TargetError, load_target, target_names


def _table(r: dict[str, Any]) -> str:
    b = r["budget_cycles"]

    def pct(cycles: int) -> float:
        return 100 * cycles / b
    parts = " + ".join(r.get("tick_functions", [r["tick_function"]]))
    lines = [
        f"{r['target']}: {r['description']}, kernels {r['kernels']} ({parts}), "
        f"{r['tick_hz']} Hz tick = {b} cycles",
        f"  typical             {r['cycles_per_tick']:7d} cycles  {100 * r['budget_fraction']:6.2f} %  "
        f"{r['tick_us']:7.1f} us   ({r['instructions_per_tick']} instructions)",
        f"  worst (bound)       {r['cycles_per_tick_worst']:7d} cycles  {100 * r['budget_fraction_worst']:6.2f} %  "
        f"{r['tick_us_worst']:7.1f} us" + ("" if r.get("tick_fits_budget_worst", True) else "   OVER BUDGET"),
        f"  composed bound      {r['cycles_per_tick_worst_composed']:7d} cycles  "
        f"{pct(r['cycles_per_tick_worst_composed']):6.2f} %",
        f"  max observed        {r['cycles_per_tick_max_observed']:7d} cycles;  controller closed loop median "
        f"{r['cycles_closed_loop_median']}, max {r['cycles_closed_loop_max']}",
    ]
    if r.get("estimator_included"):
        lines += [
            f"  estimator ({r['estimator_filter']}, EST_TYPE {r['estimator_type']}, {r['estimator_float']} float): "
            f"typical {r['estimator_cycles_typical']}, mean {r['estimator_cycles_mean']:.0f}, "
            f"worst {r['estimator_cycles_worst']} ({pct(r['estimator_cycles_worst']):.2f} %)",
            "    " + ", ".join(f"{k} {v['tick_cycles_max']}" for k, v in r["estimator_jobs"].items())
            + "  (max tick per job)",
            f"  controller ({r['tick_function']}): typical {r['controller_cycles_per_tick']}, "
            f"worst {r['controller_cycles_worst']} ({pct(r['controller_cycles_worst']):.2f} %)",
        ]
    for kind, label in (("pid", "PID"), ("lqr", "LQR")):
        if r.get(f"{kind}_cycles_worst") is not None:
            lines.append(f"  baseline {label} ({r[f'{kind}_tick_function']}, instead of {r['tick_function']}): "
                         f"typical {r[f'{kind}_cycles_typical']}, worst {r[f'{kind}_cycles_worst']} "
                         f"({pct(r[f'{kind}_cycles_worst']):.2f} %); {r[f'{kind}_bit_exact_vectors']} vectors, "
                         f"{r[f'{kind}_bit_exact_mismatches']} mismatches")
        elif r.get("baselines_note"):
            lines.append(f"  baseline {label}: {r['baselines_note']}")
    lines += [
        f"  bit-exact host/MCU  {r['bit_exact_vectors']} vectors, {r['bit_exact_mismatches']} mismatches",
        f"  flash {r['flash_bytes']} B, state {r['state_bytes']} B, params {r['params_bytes']} B, "
        f"stack {r['stack_bytes']} B (measured)"
        + (f"; estimator flash {r['estimator_flash_bytes']} B, state {r['estimator_state_bytes']} B, "
           f"stack {r['estimator_stack_bytes']} B" if r.get("estimator_included") else ""),
        "  per kernel (controller's typical tick, inclusive of callees):",
    ]
    for name, k in list(r["per_kernel"].items())[:14]:
        lines.append(f"    {name:28s} {k['cycles']:6d} cycles  x{k['calls']}")
    problems = (r["symbol_problems"] + r.get("estimator_symbol_problems", [])
                + r.get("pid_symbol_problems", []) + r.get("lqr_symbol_problems", []))
    if problems:
        lines.append("  SYMBOL PROBLEMS: " + "; ".join(problems))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``prunefc mcu-budget [--target NAME|all] [--json]``."""
    ap = argparse.ArgumentParser(prog="prunefc mcu-budget", description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="stm32f405",
                    help=f"profile name or path to a .toml ({', '.join(target_names())}, or 'all')")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--vectors", type=int, default=10_000, help="random vectors for the bit-exactness check")
    ap.add_argument("--kernels", default=None,
                    help="kernel set instead of the profile's (float32, fixed, or the harness's selftest_q)")
    ap.add_argument("--estimator-ticks", type=int, default=3000,
                    help="length of the estimator's synthetic sensor trace (1 kHz ticks)")
    ap.add_argument("--no-estimator", action="store_true",
                    help="the controller tick alone (the tick figures without the onboard estimator)")
    ap.add_argument("--no-baselines", action="store_true",
                    help="skip the PID and LQR baselines' ticks (the pid_* and lqr_* figures)")
    args = ap.parse_args(argv)
    from .budget import measure
    from .build import BuildError, ToolchainMissing
    from .deps import EmulatorMissing
    names = target_names() if args.target == "all" else [args.target]
    results = []
    for name in names:
        try:
            results.append(measure(load_target(name), n_vectors=args.vectors, kernels=args.kernels,
                                   estimator=False if args.no_estimator else None,
                                   estimator_ticks=args.estimator_ticks,
                                   baselines=False if args.no_baselines else None))
        except (ToolchainMissing, EmulatorMissing, TargetError) as exc:
            print(f"prunefc mcu-budget: {exc}", file=sys.stderr)
            return 2
        except (BuildError, KeyError) as exc:
            print(f"prunefc mcu-budget: {name}: cannot measure: {exc}", file=sys.stderr)
            if args.target != "all":
                return 1
    if not results:
        return 1
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else results, indent=2))
    else:
        print("\n\n".join(_table(r) for r in results))
    return 0
