"""``prunefc sweep``: scenarios x controllers x seeds x variants on Dask, one row per run and a JSON summary."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from prunefc.scenario import ScenarioError, list_scenarios, load_scenario

from . import runner, sweep
from .scenario_cli import number_arg

#: the scenarios a comparison study sweeps by default: wind, sensor noise, deformation and pruning
DEFAULT_SCENARIOS = ("deform-single-fold", "deform-quad-fold", "wind-2", "wind-4", "eso-disturbance",
                     "pruning-force")


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = argparse.ArgumentParser(
        prog="prunefc sweep",
        description="Monte Carlo sweep: every scenario x controller x variant x seed, run on Dask (an embedded "
                    "LocalCluster, or --scheduler for a running cluster); one row per run and a JSON summary with "
                    "mean, std and the 95 %% CI of every metric. Keys for --grid/--set: "
                    + ", ".join(sorted(sweep.WORLD_KEYS)) + ", or any firmware parameter.")
    p.add_argument("scenario_args", nargs="*", metavar="SCENARIO",
                   help="scenario names or files ('all' for every bundled one; default: "
                        + " ".join(DEFAULT_SCENARIOS) + ")")
    p.add_argument("--scenarios", nargs="+", default=None, metavar="NAME", help="the same, as an option")
    p.add_argument("--controllers", nargs="+", default=list(runner.CONTROLLERS), metavar="CTL",
                   help="controllers to fly, space- or comma-separated: adrc,pid,lqr (default: all three)")
    p.add_argument("--seeds", type=_positive_int, default=32, metavar="N", help="seeds per cell (default 32)")
    p.add_argument("--seed-base", type=int, default=0, metavar="S",
                   help="first seed (seeds S..S+N-1; default 0: the held-out evaluation seeds; prunefc tune "
                        "trains on 1000 and up)")
    p.add_argument("--duration", type=number_arg(0.0, inclusive=False), default=None, metavar="S",
                   help="fly every scenario this long instead of its own duration")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                   help="vary KEY over the values (repeatable: the Cartesian product of all --grid)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V", dest="fixed",
                   help="set KEY for every run (repeatable)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="LocalCluster worker processes (default: the machine's cores; 0: no Dask, in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", help="use a running Dask cluster instead")
    p.add_argument("--transport", choices=runner.TRANSPORTS, default="inprocess",
                   help="inprocess (the MAVLink run's bit-identical twin, default) or mavlink (spot checks)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="one row per run: .csv, or .parquet (needs pyarrow); default: no row file")
    p.add_argument("--json", metavar="FILE", default=None, help="the summary as JSON ('-' = stdout)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _positive_int(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return v


def specs_from_args(args: argparse.Namespace) -> list[sweep.RunSpec]:
    """The runs the options ask for; raises ValueError/ScenarioError naming what is wrong."""
    given = list(args.scenario_args) + list(args.scenarios or [])
    # "all" is every scenario a sweep can fly: a mission scenario needs the firmware process
    names = list(list_scenarios(include_missions=False)) if given == ["all"] else (given or list(DEFAULT_SCENARIOS))
    for n in names:
        # a bad name, or a mission asked of the in-process twin, fails now, not on every worker
        runner.check_transport(load_scenario(n), args.transport)
    grid = [sweep.parse_assignment(g) for g in args.grid]
    fixed = []
    for f in args.fixed:
        key, values = sweep.parse_assignment(f)
        if len(values) != 1:
            raise ValueError(f"--set {f}: one value (use --grid to vary it)")
        fixed.append((key, values[0]))
    seeds = range(args.seed_base, args.seed_base + args.seeds)
    return sweep.plan(names, controllers_of(args.controllers), seeds, grid, fixed, args.duration, args.transport)


def controllers_of(items: list[str]) -> list[str]:
    """``["adrc,pid", "lqr"]`` -> ``["adrc", "pid", "lqr"]``; ValueError naming an unknown one."""
    out = [c.strip() for item in items for c in item.split(",") if c.strip()]
    bad = [c for c in out if c not in runner.CONTROLLERS]
    if bad or not out:
        raise ValueError(f"unknown controller(s) {bad}: choose from {', '.join(runner.CONTROLLERS)}")
    return list(dict.fromkeys(out))


def text_summary(doc: dict) -> str:
    """A few lines per scenario and controller: each metric's mean +/- ci95 (n)."""
    lines = [f"{doc['ok']} of {doc['runs']} runs ok"]
    for f in doc["failed"]:
        lines.append(f"  FAILED {f['scenario']} {f['controller']} seed {f['seed']} {f['variant']}: {f['error']}")
    for scn, ctls in doc["summary"].items():
        lines.append(scn)
        for ctl, metrics in ctls.items():
            parts = []
            for name, d in metrics.items():
                if d["mean"] is None:
                    continue
                ci = "" if d["ci95"] is None else f" +/- {d['ci95']:.3g}"
                parts.append(f"{name} {d['mean']:.4g}{ci} (n={d['n']})")
            lines.append(f"  {ctl}: " + "; ".join(parts))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point; 0 when every run succeeded, 1 when some failed, 2 on bad options."""
    args = build_parser().parse_args(argv)
    try:
        specs = specs_from_args(args)
    except (ValueError, ScenarioError) as exc:
        print(f"prunefc sweep: {exc}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 0:
        print("prunefc sweep: --workers must be >= 0", file=sys.stderr)
        return 2
    rows = sweep.run(specs, workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress)
    doc = {"engine": "dask" if args.workers != 0 or args.scheduler else "inprocess"} | sweep.summarize(rows)
    doc["options"] = {"scenarios": sorted({s.scenario for s in specs}),
                      "controllers": sorted({s.controller for s in specs}),
                      "seeds": [args.seed_base, args.seed_base + args.seeds - 1], "duration_s": args.duration,
                      "grid": args.grid, "set": args.fixed, "transport": args.transport}
    if args.out:
        sweep.write_rows(rows, args.out)
    print(text_summary(doc), file=sys.stderr if args.json == "-" else sys.stdout)
    if args.json:
        text = json.dumps(doc, indent=1)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text + "\n")
    return 0 if not doc["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
