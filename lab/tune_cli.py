"""``prunefc tune``: tune one controller on training seeds, judge it on held-out seeds, write a parameter file."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from prunefc.scenario import ScenarioError, load_scenario

from . import sweep, tune
from .scenario_cli import number_arg


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = argparse.ArgumentParser(
        prog="prunefc tune",
        description="Tune ADRC, PID or LQR with the same optimizer (Optuna TPE, seeded), the same budget of "
                    "trials and the same objective (scaled tracking and disturbance errors plus rotor effort, "
                    "tilt and saturation penalties) on training seeds from 1000; the best trial and the starting "
                    "preset are then flown on the held-out seeds from 0. Writes a parameter file the firmware "
                    "loads (--param-file) and the study's record.")
    p.add_argument("controller_arg", nargs="?", choices=sorted(tune.SPACES), metavar="CONTROLLER",
                   help="controller to tune (or --controller)")
    p.add_argument("--controller", choices=sorted(tune.SPACES), default=None, help="controller to tune")
    p.add_argument("--trials", type=int, default=40, help="trials (parameter sets) to evaluate (default 40)")
    p.add_argument("--scenarios", nargs="+", default=list(tune.DEFAULT_SCENARIOS), metavar="NAME",
                   help="training and evaluation scenarios (default: %(default)s)")
    p.add_argument("--seeds", "--train-seeds", type=int, default=4, metavar="N", dest="train_seeds",
                   help="training seeds 1000..1000+N-1 (default 4)")
    p.add_argument("--eval-seeds", type=int, default=8, metavar="N", help="held-out seeds 0..N-1")
    p.add_argument("--duration", type=number_arg(0.0, inclusive=False), default=None, metavar="S", help="fly every scenario S seconds")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="LocalCluster worker processes (default: the machine's cores; 0: no Dask)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", help="use a running Dask cluster instead")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="parameter file of the best trial (default: tuned-CONTROLLER.params)")
    p.add_argument("--record", metavar="FILE", default=None,
                   help="the study's record as JSON (default: tuned-CONTROLLER.json)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; 0 on success, 2 on bad options."""
    args = build_parser().parse_args(argv)
    try:
        if args.controller and args.controller_arg and args.controller != args.controller_arg:
            raise ValueError(f"two controllers given: {args.controller_arg} and --controller {args.controller}")
        args.controller = args.controller or args.controller_arg
        if not args.controller:
            raise ValueError(f"which controller? --controller {'|'.join(sorted(tune.SPACES))}")
        for n in args.scenarios:
            load_scenario(n)
        if args.trials < 1 or args.train_seeds < 1 or args.eval_seeds < 1:
            raise ValueError("--trials, --train-seeds and --eval-seeds must be >= 1")
    except (ValueError, ScenarioError) as exc:
        print(f"prunefc tune: {exc}", file=sys.stderr)
        return 2
    opts = tune.StudyOptions(args.controller, trials=args.trials, scenarios=tuple(args.scenarios),
                             train_seeds=args.train_seeds, eval_seeds=args.eval_seeds, duration_s=args.duration,
                             seed=args.seed)
    from firmware_py.paramstore import render_store
    with sweep.cluster(args.workers, args.scheduler) as client:
        def execute(specs):
            return sweep.run(specs, client=client, workers=0, progress=False)
        record = tune.study(opts, execute, progress=lambda i, v, b: print(
            f"trial {i + 1}/{opts.trials}: objective {v:.4g} (best {b:.4g})", file=sys.stderr))
    out = Path(args.out or f"tuned-{args.controller}.params")
    out.write_text(render_store(record["best"]["params"]))
    rec = Path(args.record or f"tuned-{args.controller}.json")
    rec.write_text(json.dumps(record, indent=1) + "\n")
    ho = record["held_out"]
    print(f"{args.controller}: best trial {record['best']['trial']}, training objective "
          f"{record['best']['objective']:.4g}; held-out objective {ho['best']['objective']:.4g} "
          f"(starting preset {ho['start']['objective']:.4g})\nparameters: {out}\nrecord: {rec}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
