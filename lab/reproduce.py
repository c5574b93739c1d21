"""``prunefc reproduce``: every scenario for every controller; figures, report.md, results.json.

The figures follow the paper's arrangement (docs/results.md lists them):
ADRC alone where the paper shows ADRC alone (Figs. 3-12, 15), ADRC, PID and
LQR overlaid where it compares them (Fig. 14), and also in Fig. 16, where the
comparison costs nothing and answers the obvious question.  The ADRC also
runs with the fixed-point kernels when they are built; its numbers go in the
table next to float32.

By default every run goes through the real processes in MAVLink lockstep
(:mod:`lab.runner_mavlink`); ``--transport inprocess`` gives the same
trajectories in one process (tests/lab/test_runner.py checks they are equal).

A scenario that flies a mission (``pruning-mission``: the shipped pruning
mission) runs only through MAVLink, for each controller with the float32
kernels; under ``--transport inprocess`` it is left out with a note in the
report (named explicitly in ``--scenarios``, it is refused).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from firmware_py._adrc import kernels_available
from prunefc.airframe import load_airframe
from prunefc.scenario import list_scenarios, load_scenario
from prunefc.wallclock import SYSTEM, WallClock

from . import runner

#: what the paper says for each experiment (Section 4), in brief
PAPER_CLAIMS = {
    "attitude-step": "Fig. 3: 'the attitude 3-channel controller performs well' (no numbers given)",
    "position-step": "Fig. 4: reaches [2, 4, 6] 'quickly' and hovers stably (no numbers given)",
    "deform-single-extend": "Fig. 5: attitude 'less affected by deformation', error converges quickly",
    "deform-single-fold": "Fig. 6: as Fig. 5",
    "deform-double-extend": "Fig. 7: 'similar to the deformation with a single arm'",
    "deform-double-fold": "Fig. 8: as Fig. 7",
    "deform-quad-fold": "Fig. 9: CoG and inertia almost unchanged; position and posture unchanged",
    "trajectory-deform": "Figs. 10-12: tracks the route through the arm-1 extension and fold",
    "wind-1": "Fig. 14 (1): no wind: ADRC, PID, LQR 'not significantly different'",
    "wind-2": "Fig. 14 (2): turbulence: PID and LQR 'fluctuate slightly', ADRC as without wind",
    "wind-3": "Fig. 14 (3): + steady [-2, 2, 0]: PID, LQR fluctuate more and fly 'slightly higher'",
    "wind-4": "Fig. 14 (4): + steady [-3, 3, 0]: PID, LQR 'significantly higher'; ADRC at the desired height",
    "eso-disturbance": "Fig. 15: ESO 'good disturbance observation'; direction consistent with the wind force",
    "pruning-force": "Fig. 16: pitch 'has a slight tremor' during 3.0-3.6 s, attitude 'still in control'",
    "pruning-mission": "not in the paper: its pruning task as a MAVLink mission (to the branch, fold arm 1, cut, "
                       "return, land), flown by the firmware's MISSION mode",
}

#: figure file -> (scenarios, controllers shown, plotting function name, extra)
FIGURES = (
    ("fig03_attitude_step.png", ("attitude-step",), ("adrc",)),
    ("fig04_position_step.png", ("position-step",), ("adrc",)),
    ("fig05_single_extend.png", ("deform-single-extend",), ("adrc",)),
    ("fig06_single_fold.png", ("deform-single-fold",), ("adrc",)),
    ("fig07_double_extend.png", ("deform-double-extend",), ("adrc",)),
    ("fig08_double_fold.png", ("deform-double-fold",), ("adrc",)),
    ("fig09_quad_fold.png", ("deform-quad-fold",), ("adrc",)),
    ("fig10_trajectory_arms.png", ("trajectory-deform",), ("adrc",)),
    ("fig11_trajectory_path.png", ("trajectory-deform",), ("adrc",)),
    ("fig12_trajectory_position.png", ("trajectory-deform",), ("adrc",)),
    ("fig14_wind.png", ("wind-1", "wind-2", "wind-3", "wind-4"), ("adrc", "pid", "lqr")),
    ("fig15_eso.png", ("eso-disturbance",), ("adrc",)),
    ("fig16_pruning.png", ("pruning-force",), ("adrc", "pid", "lqr")),
    ("mission_pruning.png", ("pruning-mission",), ("adrc", "pid", "lqr")),
)

#: keep every n-th sample of a trajectory for the figures (10 ms: finer than any plotted detail)
FIGURE_DECIMATION = 5


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = argparse.ArgumentParser(prog="prunefc reproduce",
                                description="Rerun the paper's experiments for ADRC, PID and LQR; write figures "
                                            "(PNG), report.md (metrics next to the paper's claims) and results.json.")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--quick", action="store_true", help="each scenario's short variant (quick_duration_s)")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated subset of scenarios (default: all, in the paper's order)")
    p.add_argument("--controllers", default=",".join(runner.CONTROLLERS),
                   help="comma-separated controllers (default: adrc,pid,lqr)")
    p.add_argument("--no-fixed", action="store_true", help="skip the fixed-point ADRC runs")
    p.add_argument("--transport", choices=runner.TRANSPORTS, default="mavlink",
                   help="mavlink (default: firmware and sim processes in lockstep, the gcs library issuing "
                        "the commands) or inprocess (one process, same trajectories, ~3x faster)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--with-truth", action="store_true",
                   help="also fly the float32 ADRC on the plant's true state: a comparison column next to the "
                        "estimated state's (with the estimated state source)")
    from .scenario_cli import add_sensing_options
    add_sensing_options(p)
    return p




def _decimated(traj):
    """A copy of ``traj`` with every FIGURE_DECIMATION-th row (figures only; metrics use the full run)."""
    step = FIGURE_DECIMATION
    fields = {k: v[::step] for k, v in vars(traj).items() if hasattr(v, "shape") and getattr(v, "ndim", 0) >= 1}
    return replace(traj, **fields)


#: the results key of the comparison runs on the plant's truth (float32 ADRC): (name, "adrc", TRUTH_KEY)
TRUTH_KEY = "truth"


def run_all(names, controllers, fixed: bool, quick: bool, transport: str, progress: bool = True,
            state_source: str | None = None, sensor_noise_scale: float | None = None, with_truth: bool = False):
    """Run every (scenario, controller[, fixed]) job; returns (results keyed (name, ctl, kernels), notes).

    ``with_truth`` adds the float32 ADRC on the plant's true state, keyed ``(name, "adrc", TRUTH_KEY)``.
    """
    notes = []
    missions = [n for n in names if load_scenario(n).is_mission]
    if missions and transport != "mavlink":
        notes.append(f"{', '.join(missions)}: not run (a mission runs only through MAVLink: the firmware's mission "
                     f"logic has no in-process twin; run without --transport inprocess)")
        names = [n for n in names if n not in missions]
    jobs = [(n, c, "float32") for n in names for c in controllers]
    # a mission's variants add nothing its float32 flight does not show: the kernels' and the estimate's
    # effect are measured on the paper's experiments
    if fixed and "adrc" in controllers:
        jobs += [(n, "adrc", "fixed") for n in names if n not in missions]
    if with_truth and "adrc" in controllers:
        jobs += [(n, "adrc", TRUTH_KEY) for n in names if n not in missions]
    results = {}
    try:
        from tqdm import tqdm
        bar = tqdm(jobs, desc="reproduce", unit="run", disable=not progress, file=sys.stderr)
    except ImportError:          # tqdm is a declared dependency; stay usable without it
        bar = jobs
    for name, ctl, kern in bar:
        if hasattr(bar, "set_postfix_str"):
            bar.set_postfix_str(f"{name} {ctl}/{kern}")
        scn = load_scenario(name)
        truth = kern == TRUTH_KEY
        r = runner.run_scenario(scn, controller=ctl, kernels="float32" if truth else kern, transport=transport,
                                quick=quick, state_source="truth" if truth else state_source,
                                sensor_noise_scale=sensor_noise_scale)
        r.trajectory = _decimated(r.trajectory)
        results[(name, ctl, kern)] = r
    return results, notes


def draw_figures(results, figdir: Path) -> list[Path]:
    """Every figure of :data:`FIGURES` whose runs are present; returns the written paths."""
    from . import figures as F
    written = []
    mass = load_airframe("paper").total_mass
    for fname, names, ctls in FIGURES:
        runs = {n: [results[(n, c, "float32")] for c in ctls if (n, c, "float32") in results] for n in names}
        if not all(runs.values()):
            continue
        scn = load_scenario(names[0])
        rs = runs[names[0]]
        path = figdir / fname
        if fname.startswith("fig03"):
            F.fig_attitude_step(rs, scn, path)
        elif fname.startswith("fig04"):
            F.fig_position(rs, scn, path, f"{scn.figure}: from rest at the origin to [2, 4, 6] m")
        elif fname.startswith(("fig05", "fig06", "fig07", "fig08", "fig09")):
            F.fig_deform(rs, scn, path)
        elif fname.startswith("fig10"):
            F.fig_arms(rs, scn, path, "Fig. 10: arm 1 extends and folds at 10 s during the tracking")
        elif fname.startswith("fig11"):
            F.fig_trajectory(rs, scn, path)
        elif fname.startswith("fig12"):
            F.fig_position(rs, scn, path, "Fig. 12: trajectory tracking, position against the waypoint setpoint")
        elif fname.startswith("fig14"):
            F.fig_wind(runs, {n: load_scenario(n) for n in names}, path)
        elif fname.startswith("fig15"):
            F.fig_eso(rs[0], scn, path, mass)
        elif fname.startswith("fig16"):
            F.fig_pruning(rs, scn, path)
        elif fname.startswith("mission_"):
            F.fig_mission(rs, scn, path)
        written.append(path)
    return written


#: mission metrics that count items, and those that are yes (1) / no (0)
COUNT_METRICS = ("mission_items", "mission_items_reached")
FLAG_METRICS = ("mission_landed", "mission_disarmed")


def _fmt(v, metric: str) -> str:
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "never"
    if metric in COUNT_METRICS:
        return f"{v:.0f}"
    if metric in FLAG_METRICS:
        return "yes" if v >= 0.5 else "no"
    if metric.endswith("_m"):
        return f"{v * 100:.2f} cm"
    if metric.endswith("_deg"):
        return f"{v:.2f} deg"
    if metric.endswith("_s"):
        return f"{v:.2f} s"
    if metric.endswith("_pct"):
        return f"{v:.2f} %"
    return f"{v:.3f}"


def _verdict(passed) -> str:
    return "not measured by this transport" if passed is None else "pass" if passed else "**MISSED**"


#: estimate-vs-truth metrics added to the report's rows of every scenario flown on the estimate
ESTIMATE_METRICS = ("est_pos_rmse_m", "est_att_rmse_deg")


def floor_rows(results) -> list[dict]:
    """Every acceptance floor against every ADRC run (float32, fixed, and on the truth when flown)."""
    rows = []
    for (name, ctl, kern), r in results.items():
        if ctl != "adrc":
            continue
        for metric, bound, op, value, ok in runner.floor_checks(r):
            rows.append({"scenario": name, "kernels": r.kernels, "state_source": r.state_source, "metric": metric,
                         "op": op, "bound": bound, "value": runner._finite_or_none(value), "passed": ok})
    return rows


def write_report(results, names, controllers, path: Path, meta: dict, figures: list[Path]) -> None:
    """report.md: per scenario the reported metrics for each controller next to the paper's claim."""
    cols = [(c, "float32") for c in controllers]
    if any(k[2] == "fixed" for k in results):
        cols.insert(1, ("adrc", "fixed"))
    if any(k[2] == TRUTH_KEY for k in results):
        cols.append(("adrc", TRUTH_KEY))
    head = " | ".join(f"{c.upper()}{' ' + k if k != 'float32' else ''}" for c, k in cols)
    lines = ["# prunefc reproduce: results", "",
             f"Generated {meta['generated']} by `prunefc reproduce{' --quick' if meta['quick'] else ''}` "
             f"(transport: {meta['transport']}; state: {meta['state_source']}; {meta['runs']} runs, "
             f"{meta['wall_time_s']:.0f} s wall).", "",
             "Metric definitions: lab/runner.py `compute_metrics` and docs/results.md.", "",
             "## Metrics next to the paper's claims", "",
             f"| scenario | metric | {head} | floor (ADRC) | paper |",
             "|" + "---|" * (len(cols) + 4)]
    floors = {(n, m): (op, b) for n, m, b, op in runner.floors_for(meta["state_source"])}
    for name in names:
        scn = load_scenario(name)
        reported = list(scn.metrics.get("report", []))
        # the estimator's own errors, where a run flew on the estimate
        reported += [m for m in ESTIMATE_METRICS
                     if any(r.metrics.get(m) is not None for k, r in results.items() if k[0] == name)]
        for i, metric in enumerate(reported):
            vals = [_fmt(results[(name, c, k)].metrics.get(metric), metric) if (name, c, k) in results else "n/a"
                    for c, k in cols]
            fl = floors.get((name, metric))
            fl_txt = f"{fl[0]} {_fmt(fl[1], metric)}" if fl else ""
            claim = PAPER_CLAIMS.get(name, "") if i == 0 else ""
            lines.append(f"| {name if i == 0 else ''} | {metric} | " + " | ".join(vals) + f" | {fl_txt} | {claim} |")
    rows = floor_rows(results)
    lines += ["", "## Acceptance floors (ADRC)", "", "| scenario | kernels | state | metric | floor | measured | |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['kernels']} | {r['state_source']} | {r['metric']} | "
                     f"{r['op']} {_fmt(r['bound'], r['metric'])} | {_fmt(r['value'], r['metric'])} | "
                     f"{_verdict(r['passed'])} |")
    lines += ["", "## Runs", "", "| scenario | controller | kernels | state | transport | ticks | wall (s) | "
              "deadline misses |", "|---|---|---|---|---|---|---|---|"]
    for (name, ctl, _), r in results.items():
        lines.append(f"| {name} | {ctl} | {r.kernels} | {r.state_source} | {r.transport} | {r.ticks} | "
                     f"{r.wall_time_s:.1f} | {r.deadline_misses} |")
    lines += _mission_lines(results)
    if meta.get("notes"):
        lines += ["", "## Notes", ""] + [f"- {n}" for n in meta["notes"]]
    if figures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}](figures/{p.name})" for p in figures]
    path.write_text("\n".join(lines) + "\n")


def _mission_lines(results) -> list[str]:
    """A table per mission run: every item, when the firmware reported it reached, its position error."""
    lines = []
    for (name, ctl, _), r in results.items():
        if not r.mission:
            continue
        lines += ["", f"## Mission {name} ({ctl}): {Path(r.mission['file']).name}", "",
                  "| item | command | point (NED, m) | reached at | error there | closest |", "|---|---|---|---|---|---|"]
        for it in r.mission["items"]:
            point = "-" if it["point_ned"] is None else "[" + ", ".join(f"{v:.2f}" for v in it["point_ned"]) + "]"
            lines.append(f"| {it['seq']} | {it['command']} | {point} | {_fmt(it['reached_t_s'], '_s')} | "
                         f"{_fmt(it['error_m'], '_m')} | {_fmt(it.get('closest_m'), '_m')} |")
    return lines


def main(argv: list[str] | None = None, wall: WallClock = SYSTEM) -> int:
    """Entry point; returns 0 (runs done and files written; missed floors are reported, not errors)."""
    args = build_parser().parse_args(argv)
    names = list_scenarios() if not args.scenarios else [s.strip() for s in args.scenarios.split(",") if s.strip()]
    known = set(list_scenarios())
    bad = [n for n in names if n not in known]
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    badc = [c for c in controllers if c not in runner.CONTROLLERS]
    if bad or badc:
        print(f"prunefc reproduce: unknown scenario(s) {bad} / controller(s) {badc}", file=sys.stderr)
        return 2
    if args.scenarios and args.transport != "mavlink":
        for n in names:
            try:
                runner.check_transport(load_scenario(n), args.transport)
            except runner.MissionScenarioError as exc:
                print(f"prunefc reproduce: {exc}", file=sys.stderr)
                return 2
    out = Path(args.out)
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    notes = []
    fixed = not args.no_fixed and kernels_available("fixed")
    if not args.no_fixed and not fixed:
        notes.append("fixed-point kernels (cext._kernels_fixed) are not built: no fixed-point runs")
    state_source = args.state_source or "estimated"
    t0 = wall.perf_counter()
    try:
        results, run_notes = run_all(names, controllers, fixed, args.quick, args.transport, not args.no_progress,
                                     args.state_source, args.sensor_noise_scale,
                                     with_truth=args.with_truth and state_source != "truth")
    except runner.TransportUnavailable as exc:
        print(f"prunefc reproduce: {exc} (use --transport inprocess)", file=sys.stderr)
        return 3
    elapsed = wall.perf_counter() - t0
    notes += run_notes + [f"{k[0]} {k[1]}/{k[2]}: {n}" for k, r in results.items() for n in r.notes]
    written = draw_figures(results, figdir)
    meta = {"generated": _dt.datetime.fromtimestamp(wall.time(), _dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "quick": args.quick, "state_source": state_source,
            "transport": args.transport, "runs": len(results), "wall_time_s": elapsed, "notes": notes}
    write_report(results, names, controllers, out / "report.md", meta, written)
    doc = {**meta, "runs": [r.to_json(extra=True) for r in results.values()], "floors": floor_rows(results),
           "paper_claims": {n: PAPER_CLAIMS[n] for n in names}, "figures": [str(p.relative_to(out)) for p in written]}
    (out / "results.json").write_text(json.dumps(doc, indent=2) + "\n")
    missed = [r for r in doc["floors"] if r["passed"] is False]
    print(f"{len(results)} runs in {elapsed:.0f} s; {len(written)} figures, report.md and results.json in {out}; "
          f"{sum(1 for r in doc['floors'] if r['passed'])}/{len(doc['floors'])} floors met, {len(missed)} missed",
          file=sys.stderr)
    for r in missed:
        print(f"  floor missed: {r['scenario']} {r['kernels']} {r['metric']} {r['op']} {r['bound']}: {r['value']}",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
