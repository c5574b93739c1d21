"""``prunefc mcu-budget``: the control tick's cycle budget on MCU targets."""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from .targets import TargetError, load_target, target_names


def _table(r: dict[str, Any]) -> str:
    lines = [
        f"{r['target']}: {r['description']}, kernels {r['kernels']} ({r['tick_function']}), "
        f"{r['tick_hz']} Hz tick = {r['budget_cycles']} cycles",
        f"  typical             {r['cycles_per_tick']:7d} cycles  {100 * r['budget_fraction']:6.2f} %  "
        f"{r['tick_us']:7.1f} us   ({r['instructions_per_tick']} instructions)",
        f"  worst (bound)       {r['cycles_per_tick_worst']:7d} cycles  {100 * r['budget_fraction_worst']:6.2f} %  "
        f"{r['tick_us_worst']:7.1f} us",
        f"  composed bound      {r['cycles_per_tick_worst_composed']:7d} cycles  "
        f"{100 * r['cycles_per_tick_worst_composed'] / r['budget_cycles']:6.2f} %",
        f"  max observed        {r['cycles_per_tick_max_observed']:7d} cycles;  closed loop median "
        f"{r['cycles_closed_loop_median']}, max {r['cycles_closed_loop_max']}",
        f"  bit-exact host/MCU  {r['bit_exact_vectors']} vectors, {r['bit_exact_mismatches']} mismatches",
        f"  flash {r['flash_bytes']} B, state {r['state_bytes']} B, params {r['params_bytes']} B, "
        f"stack {r['stack_bytes']} B (measured)",
        "  per kernel (typical tick, inclusive of callees):",
    ]
    for name, k in list(r["per_kernel"].items())[:14]:
        lines.append(f"    {name:28s} {k['cycles']:6d} cycles  x{k['calls']}")
    if r["symbol_problems"]:
        lines.append("  SYMBOL PROBLEMS: " + "; ".join(r["symbol_problems"]))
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
    args = ap.parse_args(argv)
    from .budget import measure
    from .build import BuildError, ToolchainMissing
    from .deps import EmulatorMissing
    names = target_names() if args.target == "all" else [args.target]
    results = []
    for name in names:
        try:
            results.append(measure(load_target(name), n_vectors=args.vectors, kernels=args.kernels))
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
