"""``prunefc study``: the statistical comparison of docs/results.md, many seeds, every controller tuned alike.

A study is a sweep (:mod:`lab.sweep`) over *conditions* (a scenario, possibly
with a world variant such as three times the sensor noise) and *arms* (a
controller with a gain preset: ADRC ``tuned`` and ``paper``, PID and LQR with
their table defaults, and per ``prunefc tune`` study the other side of its
adoption decision: the ``hand`` preset where the optimizer's values became the
default, the optimizer's values where they did not), flown on the same
evaluation seeds.  For every condition, arm and metric it
reports the mean, the standard deviation and the half-width of the 95 %
confidence interval of the mean (:func:`lab.sweep.describe`), plus the
objective ``prunefc tune`` minimises (:func:`lab.tune.run_cost`, column
``objective_cost``) and, because every arm flies the same seeds (the same
gusts and sensor noise draws), the *paired* difference of each arm's cost from
the reference arm's, seed by seed.

It writes the rows (CSV), the summary (JSON), a Markdown table and the figures:
one per condition with mean +/- ci95 of each metric per arm (error bars, every
seed's value as a dot), an overview of the objective, and the scaling figure
(sweep runs per second on 1 and 2 workers of a ``LocalCluster``, measured on a
fixed subset of the study's runs; numbers stored in the summary).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from prunefc.wallclock import SYSTEM, WallClock

from . import sweep, tune
from .scenario_cli import number_arg


@dataclass(frozen=True)
class Condition:
    """A world the arms fly: a scenario and the world variant (sweep keys) applied to it."""

    name: str
    scenario: str
    variant: tuple[tuple[str, Any], ...] = ()
    what: str = ""


@dataclass(frozen=True)
class Arm:
    """A controller with its gain preset (or other firmware parameters), as sweep variant pairs."""

    name: str
    controller: str
    variant: tuple[tuple[str, Any], ...] = ()
    what: str = ""


#: the conditions of the headline comparison: wind, sensor noise, deformation, pruning
CONDITIONS: tuple[Condition, ...] = (
    Condition("wind-2", "wind-2", (), "Dryden turbulence W20 = 5 m/s, take-off to 3 m, arm-1 fold at 10 s"),
    Condition("wind-4", "wind-4", (), "turbulence + steady [-3, 3, 0] m/s, take-off to 3 m, arm-1 fold at 10 s"),
    # no bundled scenario is about noise alone: the single fold's hover (the quietest scenario, so what
    # changes is what the noise does) with every sensor noise three times its datasheet figure
    Condition("noise-x3", "deform-single-fold", (("noise_scale", 3.0),),
              "deform-single-fold with every sensor noise x3"),
    Condition("deform-single-fold", "deform-single-fold", (), "hover at [2, 4, 6], arm 1 folds to +30 deg at 10 s"),
    Condition("deform-quad-fold", "deform-quad-fold", (), "hover at [2, 4, 6], all four arms fold to +30 deg at 10 s"),
    Condition("pruning-force", "pruning-force", (), "hover at 3 m, 20 N up + 20 N back at 1 m ahead, 3.0-3.6 s"),
)

#: where ``prunefc tune``'s records of the three controllers are kept (docs/controller.md, "Equal tuning")
STUDIES_DIR = Path(__file__).resolve().parents[1] / "prunefc" / "studies"


def tune_record(controller: str, directory: Path = STUDIES_DIR) -> dict[str, Any] | None:
    """The recorded tuning study of ``controller`` (``tuned-<controller>.json``), None if there is none."""
    path = Path(directory) / f"tuned-{controller}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _tuning_arms(directory: Path = STUDIES_DIR) -> tuple[Arm, ...]:
    """For each recorded study, the other side of its adoption decision: when its best trial is the table
    default, the hand preset it started from (``<c>-hand``); when it is not, the optimizer's values flown on
    top of the defaults (``<c>-opt``), so the study shows on many seeds what the held-out verdict saw."""
    from firmware_py.params import preset
    tuned = preset("tuned")
    out = []
    for c in ("pid", "lqr", "adrc"):
        rec = tune_record(c, directory)
        if rec is None:
            continue
        best = rec["best"]["params"]
        if all(tuned.get(n) == v for n, v in best.items()):
            out.append(Arm(f"{c}-hand", c, (("preset", "hand"),), f"{c.upper()}, preset hand (before the tuning)"))
        else:
            out.append(Arm(f"{c}-opt", c, tuple(sorted(best.items())),
                           f"{c.upper()}, the tuning's best trial (not adopted: docs/controller.md)"))
    return tuple(out)


#: the arms: every controller with its default (``tuned``) preset, the paper's Table 3, and per tuning study
#: the other side of its adoption decision (:func:`_tuning_arms`)
ARMS: tuple[Arm, ...] = (
    Arm("adrc", "adrc", (), "ADRC, preset tuned (the default)"),
    Arm("adrc-paper", "adrc", (("preset", "paper"),), "ADRC, preset paper (Table 3 as printed)"),
    Arm("pid", "pid", (), "PID, the table defaults"),
    Arm("lqr", "lqr", (), "LQR, the table defaults"),
) + _tuning_arms()

#: the arm the paired differences are taken against
REFERENCE_ARM = "adrc"

#: the metrics each figure shows (besides the objective), by condition; any metric a row has is in the JSON
FIGURE_METRICS: dict[str, tuple[str, ...]] = {
    "wind-2": ("z_rmse_m", "pos_dev_max_m", "att_dev_max_deg", "rotor_jitter_rad_s"),
    "wind-4": ("z_rmse_m", "pos_dev_max_m", "att_dev_max_deg", "rotor_jitter_rad_s"),
    "noise-x3": ("pos_dev_max_m", "att_dev_max_deg", "rotor_jitter_rad_s", "est_pos_rmse_m"),
    "deform-single-fold": ("pos_dev_max_m", "att_dev_max_deg", "z_rmse_m", "rotor_jitter_rad_s"),
    "deform-quad-fold": ("pos_dev_max_m", "att_dev_max_deg", "z_rmse_m", "rotor_jitter_rad_s"),
    "pruning-force": ("pitch_recovery_s", "pos_dev_max_m", "att_dev_max_deg", "rotor_jitter_rad_s"),
}
DEFAULT_FIGURE_METRICS = ("pos_dev_max_m", "att_dev_max_deg", "z_rmse_m", "rotor_jitter_rad_s")

#: the cost column every row gets: the tuning objective's per-run cost (docs/sweeps.md, "Tuning")
COST = "objective_cost"

#: display units: metric suffix -> (scale, unit)
_UNITS = {"_m": (100.0, "cm"), "_deg": (1.0, "deg"), "_s": (1.0, "s"), "_rad_s": (1.0, "rad/s")}


def _unit(metric: str) -> tuple[float, str]:
    for suffix in ("_rad_s", "_deg", "_m", "_s"):
        if metric.endswith(suffix):
            return _UNITS[suffix]
    return 1.0, ""


# ---------------------------------------------------------------- plan and run
def plan(conditions: Sequence[Condition], arms: Sequence[Arm], seeds: Sequence[int],
         duration_s: float | None = None) -> list[tuple[Condition, Arm, sweep.RunSpec]]:
    """Every (condition, arm, seed) as a sweep spec; the variant is the condition's and the arm's pairs."""
    out = []
    for c in conditions:
        for a in arms:
            keys = [k for k, _ in c.variant] + [k for k, _ in a.variant]
            if len(set(keys)) != len(keys):
                raise ValueError(f"condition {c.name} and arm {a.name} set the same key")
            for k in keys:
                sweep.validate_variant_key(k)
            variant = tuple(sorted(c.variant + a.variant))
            out += [(c, a, sweep.RunSpec(c.scenario, a.controller, int(s), variant, duration_s)) for s in seeds]
    return out


def label_rows(planned: Sequence[tuple[Condition, Arm, sweep.RunSpec]],
               rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The sweep rows with the study's ``condition`` and ``arm`` columns and the objective's per-run cost."""
    out = []
    for (c, a, spec), row in zip(planned, rows):
        assert row["seed"] == spec.seed and row["scenario"] == spec.scenario, "rows out of the plan's order"
        r = dict(row, condition=c.name, arm=a.name)
        # a run too short to define any of the objective's terms has no cost (not a perfect 0)
        if r.get("ok") and any(r.get(f"m.{k}") is not None for k in tune.SCALES):
            r[f"m.{COST}"] = tune.run_cost(r)
        out.append(r)
    return out


def _describe(values: Sequence[Any]) -> dict[str, Any]:
    """:func:`lab.sweep.describe` plus ``n_inf``: runs whose value is infinite (e.g. a pitch that never
    recovered), which the mean leaves out; the reader must see how many."""
    d = sweep.describe(values)
    d["n_inf"] = sum(1 for v in values if v is not None and math.isinf(float(v)))
    return d


def summarize(rows: Sequence[dict[str, Any]], reference: str = REFERENCE_ARM) -> dict[str, Any]:
    """Per condition and arm, every metric's ``n``/``mean``/``std``/``ci95``/``n_inf``; per condition and arm
    the paired difference of the objective cost from the reference arm's on the same seeds; the failed runs."""
    groups: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        if r.get("ok"):
            groups.setdefault(r["condition"], {}).setdefault(r["arm"], []).append(r)
    summary: dict[str, dict[str, dict[str, Any]]] = {}
    paired: dict[str, dict[str, Any]] = {}
    for cond, arms in groups.items():
        for arm, rs in arms.items():
            metrics = sorted({k for r in rs for k in r if k.startswith("m.")})
            summary.setdefault(cond, {})[arm] = {k[2:]: _describe([r.get(k) for r in rs]) for k in metrics}
        ref = {r["seed"]: r[f"m.{COST}"] for r in arms.get(reference, []) if r.get(f"m.{COST}") is not None}
        for arm, rs in arms.items():
            if arm == reference or not ref:
                continue
            diffs = [r[f"m.{COST}"] - ref[r["seed"]] for r in rs
                     if r["seed"] in ref and r.get(f"m.{COST}") is not None]
            paired.setdefault(cond, {})[arm] = _describe(diffs)
    failed = [{k: r.get(k) for k in ("condition", "arm", "scenario", "controller", "seed", "variant", "error")}
              for r in rows if not r.get("ok")]
    return {"runs": len(rows), "ok": len(rows) - len(failed), "failed": failed, "reference": reference,
            "summary": summary, "paired_cost_vs_reference": paired}


def measure_scaling(specs: Sequence[sweep.RunSpec], workers: Sequence[int], wall: WallClock = SYSTEM,
                    cluster: Callable[..., Any] = sweep.cluster) -> list[dict[str, Any]]:
    """Runs per second of ``specs`` on a ``LocalCluster`` of each number of ``workers`` (0: in this process).

    The cluster's start-up and one warm-up run (imports, first kernel build on the worker) are outside the
    timed part; each entry also says whether its rows' metrics equal the first entry's (they must)."""
    out: list[dict[str, Any]] = []
    first: list[dict[str, Any]] | None = None
    for w in workers:
        with cluster(w) as client:
            if client is not None:
                client.wait_for_workers(w)
            sweep.run(list(specs[:1]), client=client, workers=0, progress=False)
            t0 = wall.perf_counter()
            rows = sweep.run(list(specs), client=client, workers=0, progress=False)
            elapsed = wall.perf_counter() - t0
        metrics = [{k: v for k, v in r.items() if k.startswith("m.")} for r in rows]
        first = metrics if first is None else first
        out.append({"workers": int(w), "runs": len(specs), "seconds": elapsed,
                    "runs_per_s": len(specs) / elapsed if elapsed > 0 else None,
                    "rows_equal_first": metrics == first})
    return out


def read_rows(paths: Sequence[Any]) -> list[dict[str, Any]]:
    """Rows written by :func:`lab.sweep.write_rows` (CSV), typed back: empty -> None, ``True``/``False`` -> bool,
    ``seed``/``ticks`` -> int, metrics and times -> float.  Several files are concatenated (a study flown in
    parts, e.g. seeds 0-15 and 16-31, summarised as one)."""
    import csv
    out = []
    for path in paths:
        with Path(path).open(newline="") as fh:
            for raw in csv.DictReader(fh):
                row: dict[str, Any] = {}
                for k, v in raw.items():
                    if v == "":
                        row[k] = None
                    elif v in ("True", "False"):
                        row[k] = v == "True"
                    elif k in ("seed", "ticks"):
                        row[k] = int(v)
                    elif k.startswith("m.") or k in ("duration_s", "wall_time_s"):
                        row[k] = float(v)
                    else:
                        row[k] = v
                out.append(row)
    return out


# ---------------------------------------------------------------- figures
def _colors(arms: Sequence[str]) -> dict[str, Any]:
    import matplotlib
    cmap = matplotlib.colormaps["tab10"]
    return {a: cmap(i % 10) for i, a in enumerate(arms)}


def plot_condition(doc: dict[str, Any], rows: Sequence[dict[str, Any]], condition: str, path: str | Path) -> Path:
    """One PNG: the objective and the condition's metrics, per arm mean +/- ci95 (error bar) and each seed (dots)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    arms = list(doc["summary"][condition])
    metrics = (COST,) + FIGURE_METRICS.get(condition, DEFAULT_FIGURE_METRICS)
    colors = _colors(doc["arms_order"] if "arms_order" in doc else arms)
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.1 * len(metrics), 3.6))
    for ax, metric in zip(axes, metrics):
        scale, unit = _unit(metric)
        stats = {a: doc["summary"][condition][a].get(metric) for a in arms}
        off = _off_scale({a: d["mean"] for a, d in stats.items() if d and d["mean"] is not None})
        top = None
        for i, arm in enumerate(arms):
            d = stats[arm]
            if not d or d["mean"] is None:
                continue
            ci = 0.0 if d["ci95"] is None else d["ci95"] * scale
            if arm in off:
                continue
            pts = [float(r[f"m.{metric}"]) * scale for r in rows
                   if r.get("ok") and r["condition"] == condition and r["arm"] == arm
                   and r.get(f"m.{metric}") is not None and math.isfinite(float(r[f"m.{metric}"]))]
            ax.plot([i + 0.22] * len(pts), pts, ".", color=colors[arm], alpha=0.35, ms=3)
            ax.errorbar([i], [d["mean"] * scale], yerr=[ci], fmt="o", color=colors[arm], capsize=4, lw=1.6)
            top = max(top or 0.0, d["mean"] * scale + ci)
            if d.get("n_inf"):
                ax.annotate(f"{d['n_inf']} never", (i, d["mean"] * scale), fontsize=7,
                            textcoords="offset points", xytext=(4, 6))
        if off and top:
            # an arm many times worse than the others would flatten them: print it at the top instead
            ax.set_ylim(top=1.35 * top, bottom=min(0.0, ax.get_ylim()[0]))
            for i, arm in enumerate(arms):
                if arm in off:
                    d = stats[arm]
                    ci = 0.0 if d["ci95"] is None else d["ci95"] * scale
                    ax.plot([i], [1.3 * top], "^", color=colors[arm])
                    ax.annotate(f"{d['mean'] * scale:.3g}\n± {ci:.2g}", (i, 1.3 * top), fontsize=6.5, ha="center",
                                va="top", textcoords="offset points", xytext=(0, -5))
        ax.set_xticks(range(len(arms)))
        ax.set_xticklabels(arms, rotation=40, ha="right", fontsize=8)
        ax.set_title(metric + (f" ({unit})" if unit else ""), fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    n = doc["options"]["seeds"]
    fig.suptitle(f"{condition}: mean +/- 95 % CI over {n[1] - n[0] + 1} seeds (dots: seeds; "
                 f"an arm far off the scale is printed at the top)", fontsize=10)
    return _save(fig, path)


def _off_scale(means: dict[str, float], factor: float = 20.0) -> set[str]:
    """The arms whose mean is more than ``factor`` times the median of the arms' means (plotted off-scale)."""
    vals = sorted(abs(v) for v in means.values())
    if len(vals) < 3:
        return set()
    med = vals[len(vals) // 2]
    return {a for a, v in means.items() if med > 0 and abs(v) > factor * med}


def plot_overview(doc: dict[str, Any], path: str | Path) -> Path:
    """One PNG: the objective cost, mean +/- ci95, per condition (groups) and arm (bars)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    conds = list(doc["summary"])
    arms = doc.get("arms_order") or sorted({a for c in conds for a in doc["summary"][c]})
    colors = _colors(arms)
    width = 0.8 / max(1, len(arms))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(conds)), 4.0))
    for j, arm in enumerate(arms):
        means, cis = [], []
        for c in conds:
            d = doc["summary"][c].get(arm, {}).get(COST)
            means.append(np.nan if not d or d["mean"] is None else d["mean"])
            cis.append(0.0 if not d or d["ci95"] is None else d["ci95"])
        x = np.arange(len(conds)) + (j - (len(arms) - 1) / 2) * width
        ax.bar(x, means, width, yerr=cis, capsize=3, color=colors[arm], label=arm)
    ax.set_xticks(range(len(conds)))
    ax.set_xticklabels(conds, rotation=20, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("tuning objective per run (lower is better)")
    ax.grid(axis="y", alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("objective cost, mean +/- 95 % CI over the seeds")
    return _save(fig, path)


def plot_scaling(scaling: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """One PNG: measured sweep runs per second against the number of workers, with perfect scaling from 1."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pts = [s for s in scaling if s["workers"] > 0 and s["runs_per_s"]]
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    ax.plot([s["workers"] for s in pts], [s["runs_per_s"] for s in pts], "o-", label="measured")
    one = next((s["runs_per_s"] for s in pts if s["workers"] == 1), None)
    if one:
        ax.plot([s["workers"] for s in pts], [one * s["workers"] for s in pts], "k:", label="perfect (x workers)")
    for s in pts:
        ax.annotate(f"{s['runs_per_s']:.2f}", (s["workers"], s["runs_per_s"]), textcoords="offset points",
                    xytext=(5, -10), fontsize=8)
    ax.set_xlabel("LocalCluster workers")
    ax.set_ylabel("sweep runs per second")
    ax.set_xticks(sorted({s["workers"] for s in pts}) or [1])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"sweep scaling ({os.cpu_count()}-core machine)", fontsize=10)
    return _save(fig, path)


def _save(fig: Any, path: str | Path) -> Path:
    from .figures import save_figure      # matplotlib only when a figure is drawn
    return save_figure(fig, path, dpi=100)


# ---------------------------------------------------------------- Markdown
def _fmt(d: dict[str, Any] | None, metric: str, total: int) -> str:
    if not d or d["mean"] is None:
        return "-" if not d or not d.get("n_inf") else f"never ({d['n_inf']})"
    scale, unit = _unit(metric)
    ci = "" if d["ci95"] is None else f" ± {d['ci95'] * scale:.3g}"
    mean = d["mean"] * scale
    text = f"{mean:.3g}{ci}"
    missing = total - d["n"]
    if d.get("n_inf"):
        text += f" ({d['n_inf']} never)"
    elif missing:
        text += f" (n={d['n']})"
    return text


def render_markdown(doc: dict[str, Any]) -> str:
    """The study's tables: per condition, a row per metric (objective first), a column per arm, mean ± ci95 in
    display units; then the paired cost differences from the reference arm."""
    arms = doc.get("arms_order") or sorted({a for c in doc["summary"].values() for a in c})
    total = doc["options"]["seeds"][1] - doc["options"]["seeds"][0] + 1
    lines = ["| condition | metric | " + " | ".join(arms) + " |", "|---|---|" + "---|" * len(arms)]
    for cond, per_arm in doc["summary"].items():
        metrics = (COST,) + FIGURE_METRICS.get(cond, DEFAULT_FIGURE_METRICS)
        for i, m in enumerate(metrics):
            scale, unit = _unit(m)
            cells = [_fmt(per_arm.get(a, {}).get(m), m, total) for a in arms]
            lines.append(f"| {cond if i == 0 else ''} | {m}{' (' + unit + ')' if unit else ''} | "
                         + " | ".join(cells) + " |")
    ref = doc["reference"]
    others = [a for a in arms if a != ref]
    lines += ["", f"Paired difference of the objective cost from `{ref}` on the same seeds (mean ± ci95; "
              "positive: worse than it):", "",
              "| condition | " + " | ".join(others) + " |", "|---|" + "---|" * len(others)]
    for cond, per_arm in doc["paired_cost_vs_reference"].items():
        lines.append(f"| {cond} | " + " | ".join(_fmt(per_arm.get(a), COST, total) for a in others) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- the command
def _select(items: Sequence[Any], names: Sequence[str] | None, what: str) -> list[Any]:
    if not names:
        return list(items)
    names = [n.strip() for item in names for n in item.split(",") if n.strip()]
    by = {i.name: i for i in items}
    bad = [n for n in names if n not in by]
    if bad:
        raise ValueError(f"unknown {what} {bad}: choose from {', '.join(by)}")
    return [by[n] for n in dict.fromkeys(names)]


def _workers_list(text: str) -> list[int]:
    if not text.strip():
        return []
    out = [int(v) for v in text.split(",") if v.strip()]
    if any(w < 0 for w in out):
        raise ValueError("--scaling-workers: numbers >= 0")
    return out


def _rows_of_plan(planned: Sequence[tuple[Condition, Arm, sweep.RunSpec]],
                  rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``planned`` found in ``rows`` (by condition, arm and seed), in the plan's order; every
    planned run must be there exactly once, so a summary of files is the summary of the design."""
    by: dict[tuple[str, str, int], dict[str, Any]] = {}
    for r in rows:
        key = (r["condition"], r["arm"], int(r["seed"]))
        if key in by:
            raise ValueError(f"run {key} is in the rows twice")
        by[key] = r
    missing = [(c.name, a.name, s.seed) for c, a, s in planned if (c.name, a.name, s.seed) not in by]
    if missing:
        raise ValueError(f"{len(missing)} planned runs are not in the rows, e.g. {missing[0]}")
    return [by[(c.name, a.name, s.seed)] for c, a, s in planned]


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = argparse.ArgumentParser(
        prog="prunefc study",
        description="The statistical comparison of docs/results.md: conditions (wind, sensor noise, deformation, "
                    "pruning) x arms (ADRC tuned and paper, PID and LQR as tuned and by hand) x seeds, on Dask; "
                    "writes rows.csv, summary.json (mean, std, 95 %% CI per metric; paired cost differences), "
                    "study.md and figures with 95 %% confidence intervals, and measures the sweep's scaling.")
    p.add_argument("--conditions", nargs="+", default=None, metavar="NAME",
                   help="conditions (default all: " + ", ".join(c.name for c in CONDITIONS) + ")")
    p.add_argument("--arms", nargs="+", default=None, metavar="NAME",
                   help="arms (default all: " + ", ".join(a.name for a in ARMS) + ")")
    p.add_argument("--seeds", type=int, default=32, metavar="N", help="evaluation seeds per cell (default 32)")
    p.add_argument("--seed-base", type=int, default=0, metavar="S", help="first seed (default 0: held-out seeds)")
    p.add_argument("--duration", type=number_arg(0.0, inclusive=False), default=None, metavar="S",
                   help="fly every scenario S seconds (default: each scenario's own length)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="LocalCluster worker processes for the study (default: the machine's cores; 0: no Dask)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", help="use a running Dask cluster instead")
    p.add_argument("--scaling-workers", default="1,2", metavar="N,N",
                   help="worker counts the scaling figure measures (default 1,2; '' to skip)")
    p.add_argument("--scaling-seeds", type=int, default=4, metavar="N",
                   help="seeds of the scaling subset: the first condition x the first two arms (default 4)")
    p.add_argument("--out", metavar="DIR", default="results/study", help="rows, summary, table (default %(default)s)")
    p.add_argument("--figures", metavar="DIR", default=None, help="figures directory (default: DIR/figures)")
    p.add_argument("--from-rows", nargs="+", metavar="CSV", default=None,
                   help="fly nothing: summarise and plot these rows files of earlier runs of the same design "
                        "(e.g. seeds 0-15 and 16-31 flown apart); --seeds/--seed-base must cover their seeds")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None, wall: WallClock = SYSTEM) -> int:
    """Entry point; 0 when every run succeeded, 1 when some failed, 2 on bad options."""
    args = build_parser().parse_args(argv)
    try:
        conditions = _select(CONDITIONS, args.conditions, "condition")
        arms = _select(ARMS, args.arms, "arm")
        if args.seeds < 2:
            raise ValueError("--seeds must be >= 2 (an interval needs two draws)")
        if args.workers is not None and args.workers < 0:
            raise ValueError("--workers must be >= 0")
        scaling_workers = _workers_list(args.scaling_workers)
        seeds = range(args.seed_base, args.seed_base + args.seeds)
        planned = plan(conditions, arms, seeds, args.duration)
    except ValueError as exc:
        print(f"prunefc study: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    figdir = Path(args.figures) if args.figures else out / "figures"
    out.mkdir(parents=True, exist_ok=True)
    t0 = wall.perf_counter()
    if args.from_rows:
        try:
            rows = _rows_of_plan(planned, read_rows(args.from_rows))
        except (OSError, ValueError, KeyError) as exc:
            print(f"prunefc study: --from-rows: {exc}", file=sys.stderr)
            return 2
    else:
        rows = label_rows(planned, sweep.run([s for _, _, s in planned], workers=args.workers,
                                             scheduler=args.scheduler, progress=not args.no_progress))
    elapsed = wall.perf_counter() - t0
    doc = summarize(rows, REFERENCE_ARM if REFERENCE_ARM in {a.name for a in arms} else arms[0].name)
    doc["arms_order"] = [a.name for a in arms]
    doc["options"] = {"conditions": [{"name": c.name, "scenario": c.scenario, "variant": dict(c.variant),
                                      "what": c.what} for c in conditions],
                      "arms": [{"name": a.name, "controller": a.controller, "variant": dict(a.variant),
                                "what": a.what} for a in arms],
                      "seeds": [seeds.start, seeds.stop - 1], "duration_s": args.duration,
                      "workers": args.workers, "scheduler": args.scheduler}
    # summarised from files, the elapsed time is the reading's: only the runs' own wall times say what it cost
    doc["wall_time_s"] = None if args.from_rows else elapsed
    doc["from_rows"] = [str(p) for p in args.from_rows or []]
    doc["run_wall_time_s_sum"] = math.fsum(r.get("wall_time_s") or 0.0 for r in rows)
    if scaling_workers:
        sub = [s for c, a, s in planned if c == conditions[0] and a in arms[:2]
               and s.seed < seeds.start + args.scaling_seeds]
        doc["scaling"] = {"specs": len(sub), "condition": conditions[0].name, "arms": [a.name for a in arms[:2]],
                          "cpu_count": os.cpu_count(), "loadavg_before": list(os.getloadavg()),
                          "measured": measure_scaling(sub, scaling_workers, wall)}
    sweep.write_rows(rows, out / "rows.csv")
    (out / "summary.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / "study.md").write_text(render_markdown(doc))
    figures = [plot_condition(doc, rows, c.name, figdir / f"study_{c.name}.png")
               for c in conditions if c.name in doc["summary"]]
    if doc["summary"]:
        figures.append(plot_overview(doc, figdir / "study_objective.png"))
    if scaling_workers:
        figures.append(plot_scaling(doc["scaling"]["measured"], figdir / "study_scaling.png"))
    print(render_markdown(doc))
    print(f"{doc['ok']} of {doc['runs']} runs ok ({doc['run_wall_time_s_sum']:.0f} s of runs); wrote {out / 'rows.csv'}, "
          f"{out / 'summary.json'}, {out / 'study.md'} and {len(figures)} figures in {figdir}")
    for f in doc["failed"]:
        print(f"  FAILED {f['condition']} {f['arm']} seed {f['seed']}: {f['error']}", file=sys.stderr)
    return 0 if not doc["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
