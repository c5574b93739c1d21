"""``prunefc scenario NAME|FILE``: run one scenario and report its metrics (text, JSON, plot)."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from prunefc.scenario import ScenarioError, list_scenarios, load_scenario

from . import runner


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = argparse.ArgumentParser(
        prog="prunefc scenario",
        description="Run one of the paper's experiments (or a scenario file) and report its metrics. "
                    "Bundled scenarios: " + ", ".join(list_scenarios()) + ".")
    p.add_argument("scenario", help="scenario name or path to a scenario .toml file")
    p.add_argument("--controller", choices=runner.CONTROLLERS, default=None,
                   help="controller to fly (default: the scenario's own, normally adrc)")
    p.add_argument("--kernels", type=_kernels, default="float32", metavar="KERNELS",
                   help="ADRC kernel build: float32 or Q-format fixed point (default float32), or "
                        "mcu:TARGET (mcu:stm32f405, mcu:stm32h743, mcu:stm32f103) to fly the cross-built "
                        "image in the emulated microcontroller (docs/pil.md)")
    p.add_argument("--inprocess", action="store_true",
                   help="run FlightCore and Plant in this process (no sockets) instead of the "
                        "firmware and sim processes in MAVLink lockstep (not for a mission scenario: "
                        "the mission logic is in the firmware process)")
    p.add_argument("--json", metavar="FILE", help="write the result record as JSON ('-' = stdout)")
    p.add_argument("--plot", metavar="FILE", help="write a PNG of the run (position, attitude, arms, ESO)")
    p.add_argument("--quick", action="store_true", help="the scenario's short variant (quick_duration_s)")
    add_sensing_options(p)
    return p


def add_sensing_options(p: argparse.ArgumentParser) -> None:
    """``--state-source`` and ``--sensor-noise-scale`` (shared with ``prunefc reproduce``)."""
    p.add_argument("--state-source", choices=runner.STATE_SOURCES, default=None,
                   help="fly on the onboard estimate from the sensor models (estimated) or on the plant's "
                        "true state (truth, the comparison mode); default: the scenario's, else estimated")
    p.add_argument("--sensor-noise-scale", type=_noise_scale, default=None, metavar="K",
                   help="multiply every sensor noise by K (default: the scenario's, else 1; 0 = ideal sensors)")


def _kernels(text: str) -> str:
    try:
        runner.check_kernels(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def number_arg(lowest: float, inclusive: bool = True):
    """An argparse ``type``: a finite number >= ``lowest`` (> when not ``inclusive``), with a clear error."""
    def parse(text: str) -> float:
        try:
            k = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(k) and (k >= lowest if inclusive else k > lowest)):
            raise argparse.ArgumentTypeError(f"must be a finite number {'>=' if inclusive else '>'} {lowest:g}, "
                                             f"got {text}")
        return k
    return parse


_noise_scale = number_arg(0.0)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "never"
    return f"{v:.4g}"


def summary(result: runner.RunResult, report: list[str]) -> str:
    """Human-readable lines: the run, the reported metrics and the floors that apply."""
    lines = [f"{result.scenario}: {result.controller}/{result.kernels} on the {result.state_source} state "
             f"via {result.transport}, "
             f"{result.sim_time_s:.3f} s simulated in {result.wall_time_s:.2f} s wall, {result.ticks} ticks, "
             f"{result.deadline_misses} deadline misses"]
    keys = report or [k for k, v in result.metrics.items() if v is not None]
    for k in keys:
        lines.append(f"  {k:<18} {_fmt(result.metrics.get(k))}")
    m = result.metrics
    if m.get("mcu_cycles_per_tick_max") is not None:
        lines.append(f"  {result.kernels} cycles per tick (estimator + controller): max "
                     f"{m['mcu_cycles_per_tick_max']:.0f} ({100 * m['mcu_load_max']:.1f} % of the period), "
                     f"p99 {m['mcu_cycles_per_tick_p99']:.0f}, mean {m['mcu_cycles_per_tick_mean']:.0f}")
    if result.controller == "adrc":
        for metric, bound, op, value, ok in runner.floor_checks(result):
            verdict = "not measured by this transport" if ok is None else "ok" if ok else "MISSED"
            lines.append(f"  floor {metric} {op} {bound:g}: {_fmt(value)} {verdict}")
    for it in (result.mission or {}).get("items", []):
        when = "not reached" if it["reached_t_s"] is None else f"reached at {it['reached_t_s']:.2f} s"
        err = "" if it["error_m"] is None else f", {it['error_m'] * 100:.1f} cm from its point " \
                                               f"(closest {it['closest_m'] * 100:.1f} cm)"
        lines.append(f"  mission item {it['seq']} (command {it['command']}): {when}{err}")
    lines += [f"  note: {n}" for n in result.notes]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad scenario or option)."""
    args = build_parser().parse_args(argv)
    try:
        scn = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"prunefc scenario: {exc}", file=sys.stderr)
        return 2
    transport = "inprocess" if args.inprocess else "mavlink"
    try:
        result = runner.run_scenario(scn, controller=args.controller, kernels=args.kernels,
                                     transport=transport, quick=args.quick, state_source=args.state_source,
                                     sensor_noise_scale=args.sensor_noise_scale)
    except (runner.MissionScenarioError, ScenarioError) as exc:
        print(f"prunefc scenario: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:          # e.g. fixed-point kernels not built
        print(f"prunefc scenario: {exc}", file=sys.stderr)
        return 3
    except runner.TransportUnavailable as exc:
        print(f"prunefc scenario: MAVLink lockstep transport unavailable: {exc}\n"
              f"  (use --inprocess to run FlightCore and Plant in one process)", file=sys.stderr)
        return 3
    # with --json - the record owns stdout; the summary goes to stderr
    print(summary(result, list(scn.metrics.get("report", []))),
          file=sys.stderr if args.json == "-" else sys.stdout)
    if args.json:
        text = json.dumps(result.to_json(), indent=2)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text + "\n")
    if args.plot:
        from . import figures
        if scn.is_mission:
            figures.fig_mission([result], scn, args.plot)      # the path and the items, not setpoint steps
        else:
            figures.plot_run(result, scn, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
