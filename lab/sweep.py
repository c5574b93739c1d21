"""Monte Carlo sweeps: scenarios x controllers x seeds x parameter variants, run on Dask.

A sweep is a list of :class:`RunSpec`; each is one scenario flight, fully
determined by its fields (the scenario's seed is replaced by the spec's, and
every random stream of the plant and the sensors derives from it), so the
same list gives the same rows on one worker or eight.  Runs are the
in-process twin of the MAVLink lockstep run (:func:`lab.runner.run_scenario`),
``transport="mavlink"`` for spot checks.

The statistics of a group of runs (one scenario, controller and variant) are
the sample mean, the sample standard deviation (ddof 1) and the half-width of
the 95 % confidence interval of the mean from Student's t with n - 1 degrees
of freedom; a metric a run does not define (None) is left out of that metric's
n, and a run that failed is reported with its error and left out of every n.
"""
from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import os
import traceback
from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Sequence

#: variant keys that are not firmware parameters: what they change in the world or the model
WORLD_KEYS = {
    "wind_scale": "multiplies the scenario's steady wind and its Dryden intensity W20",
    "noise_scale": "multiplies every sensor noise (0 = ideal sensors)",
    "mass_error": "relative error of the controller's mass: the plant flies (1 + e) times the body mass",
    "inertia_error": "relative error of the controller's inertia: the plant's body inertia is (1 + e) times it",
    "preset": "the gain preset the parameters start from (tuned, paper, ...)",
    "state_source": "estimated (onboard estimator on the sensor models) or truth",
    "kernels": "float32 or fixed",
}


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: everything that decides its trajectory."""

    scenario: str
    controller: str
    seed: int
    variant: tuple[tuple[str, Any], ...] = ()      # sorted (key, value) pairs: world keys and parameters
    duration_s: float | None = None                 # None: the scenario's own
    transport: str = "inprocess"

    @property
    def label(self) -> str:
        """The variant as ``key=value,...`` ('' for none): the group name in the summary."""
        return ",".join(f"{k}={_fmt_value(v)}" for k, v in self.variant)

    def as_row(self) -> dict[str, Any]:
        """The identifying columns of this run's result row."""
        return {"scenario": self.scenario, "controller": self.controller, "seed": self.seed,
                "variant": self.label, "duration_s": self.duration_s, "transport": self.transport}


def _fmt_value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def parse_assignment(text: str) -> tuple[str, list[Any]]:
    """``NAME=V1,V2,...`` -> (NAME, [values]); numbers become floats, anything else stays text."""
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not name or not values.strip():
        raise ValueError(f"expected NAME=VALUE[,VALUE...], got {text!r}")
    out: list[Any] = []
    for v in values.split(","):
        v = v.strip()
        try:
            num = float(v)
        except ValueError:
            out.append(v)
            continue
        if not math.isfinite(num):
            raise ValueError(f"{name}: {v!r} is not a finite number")
        out.append(num)
    return name, out


def validate_variant_key(name: str) -> None:
    """A world key or a firmware parameter name; anything else is an error naming the choices."""
    if name in WORLD_KEYS:
        return
    from firmware_py.params import PARAMS
    from firmware_py.vehicle import FIRMWARE_PARAMS
    if name in PARAMS:
        return
    if name in FIRMWARE_PARAMS:
        raise ValueError(f"{name} is a vehicle-logic parameter of the firmware process; a sweep run flies the "
                         f"control core in process, which does not read it")
    raise ValueError(f"unknown sweep key {name!r}: one of {', '.join(sorted(WORLD_KEYS))} or a firmware "
                     f"parameter (prunefc firmware --param-table)")


def plan(scenarios: Sequence[str], controllers: Sequence[str], seeds: Sequence[int],
         grid: Sequence[tuple[str, Sequence[Any]]] = (), fixed: Sequence[tuple[str, Any]] = (),
         duration_s: float | None = None, transport: str = "inprocess") -> list[RunSpec]:
    """Every combination of scenario, controller, variant of ``grid`` (a Cartesian product) and seed.

    ``fixed`` pairs apply to every run; ``grid`` keys vary.  Keys are checked here, before anything runs."""
    for name, _ in list(grid) + list(fixed):
        validate_variant_key(name)
    names = [n for n, _ in grid]
    if len(set(names)) != len(names) or set(names) & {n for n, _ in fixed}:
        raise ValueError("a sweep key is given twice")
    variants = [tuple(sorted(tuple(fixed) + tuple(zip(names, combo))))
                for combo in itertools.product(*[vals for _, vals in grid])] or [tuple(sorted(fixed))]
    return [RunSpec(s, c, int(seed), v, duration_s, transport)
            for s in scenarios for c in controllers for v in variants for seed in seeds]


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Fly one spec and return its row: the spec's columns, ``ok``, ``error``, ``wall_time_s`` and the metrics.

    Never raises: a run that fails (bad parameter, diverged plant, missing build) is a row with its error."""
    row = spec.as_row()
    try:
        result = _fly(spec)
    except Exception as exc:  # noqa: BLE001 - a sweep reports every failure as a row
        row.update(ok=False, error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(limit=4))
        return row
    row.update(ok=True, error=None, wall_time_s=result.wall_time_s, ticks=result.ticks,
               state_source=result.state_source, kernels=result.kernels)
    row.update({f"m.{k}": v for k, v in result.to_json()["metrics"].items()})
    return row


def _fly(spec: RunSpec):
    from prunefc.airframe import load_airframe
    from prunefc.scenario import load_scenario

    from . import runner
    scn = load_scenario(spec.scenario)
    opts = dict(spec.variant)
    changes: dict[str, Any] = {"seed": spec.seed}
    if spec.duration_s is not None:
        changes["duration_s"] = float(spec.duration_s)
    k = float(opts.pop("wind_scale", 1.0))
    if k != 1.0:
        changes["wind_w20"] = scn.wind_w20 * k
        changes["wind_steady_ned"] = tuple(w * k for w in scn.wind_steady_ned)
    scn = dataclasses.replace(scn, **changes)
    af = load_airframe(scn.airframe)
    plant_af = None
    mass_e, inertia_e = float(opts.pop("mass_error", 0.0)), float(opts.pop("inertia_error", 0.0))
    if mass_e or inertia_e:
        plant_af = dataclasses.replace(af, body_mass=af.body_mass * (1.0 + mass_e),
                                       nominal_inertia=tuple(j * (1.0 + inertia_e) for j in af.nominal_inertia))
    noise = opts.pop("noise_scale", None)
    state_source = opts.pop("state_source", None)
    kernels = str(opts.pop("kernels", "float32"))
    params = None
    if opts:
        params = {"preset": str(opts.pop("preset", "tuned"))}
        params.update({name: float(v) for name, v in opts.items()})
    return runner.run_scenario(scn, controller=spec.controller, kernels=kernels, transport=spec.transport,
                               params=params, state_source=state_source,
                               sensor_noise_scale=None if noise is None else float(noise), plant_airframe=plant_af)


# ---------------------------------------------------------------- execution
@contextlib.contextmanager
def cluster(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client for the block: connected to ``scheduler`` (``tcp://HOST:8786``), or to a ``LocalCluster`` of
    ``workers`` processes (default: the machine's cores) started here and stopped after; None for ``workers=0``
    without a scheduler (runs in this process)."""
    if workers == 0 and not scheduler:
        yield None
        return
    from dask.distributed import Client, LocalCluster
    if scheduler:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    # one single-threaded process per worker: the kernels hold the GIL, threads would not run side by side
    with LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as local, Client(local) as client:
        yield client


def run(specs: Sequence[RunSpec], workers: int | None = None, scheduler: str | None = None,
        progress: bool = True, client=None) -> list[dict[str, Any]]:
    """Run every spec and return the rows in the order of ``specs`` (whatever order they finish in).

    ``client``: an existing ``dask.distributed.Client``; else a cluster as :func:`cluster` makes it from
    ``workers`` and ``scheduler`` for this call (``workers=0``: in this process, without Dask)."""
    specs = list(specs)
    if client is None:
        with cluster(workers, scheduler) as made:
            return _run(specs, made, progress)
    return _run(specs, client, progress)


def _run(specs: list[RunSpec], client, progress: bool) -> list[dict[str, Any]]:
    bar = _bar(len(specs), progress)
    if client is None:
        rows = [_tick(bar, run_one(s)) for s in specs]
    else:
        from dask.distributed import as_completed
        futures = client.map(run_one, specs, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        slots: list[dict[str, Any] | None] = [None] * len(specs)
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                slots[i] = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker lost: the run is a failure row, not a hole
                slots[i] = dict(specs[i].as_row(), ok=False, error=f"worker: {type(exc).__name__}: {exc}")
            _tick(bar, slots[i])
        rows = [r for r in slots if r is not None]
    if bar is not None:
        bar.close()
    return rows


def _bar(total: int, progress: bool):
    if not progress:
        return None
    import sys

    from tqdm import tqdm
    return tqdm(total=total, desc="sweep", unit="run", file=sys.stderr)


def _tick(bar, row: dict[str, Any]) -> dict[str, Any]:
    if bar is not None:
        bar.update(1)
        bar.set_postfix_str(f"{row['scenario']} {row['controller']} seed {row['seed']}"
                            + ("" if row.get("ok") else " FAILED"), refresh=False)
    return row


# ---------------------------------------------------------------- statistics
def t_quantile_975(dof: int) -> float:
    """The 0.975 quantile of Student's t with ``dof`` degrees of freedom."""
    from scipy.stats import t
    return float(t.ppf(0.975, dof))


def describe(values: Iterable[float]) -> dict[str, float | int | None]:
    """``n``, ``mean``, ``std`` (ddof 1) and ``ci95`` (half-width, Student's t) of the finite values."""
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n = len(xs)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95": None}
    mean = math.fsum(xs) / n
    if n == 1:
        return {"n": 1, "mean": mean, "std": None, "ci95": None}
    std = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1))
    return {"n": n, "mean": mean, "std": std, "ci95": t_quantile_975(n - 1) * std / math.sqrt(n)}


def group_name(controller: str, variant: str) -> str:
    """The summary's controller key: the controller, with its variant after a space when there is one."""
    return f"{controller} {variant}" if variant else controller


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The JSON summary: per scenario, controller (and variant) and metric, ``mean``/``std``/``ci95``/``n``;
    the failed runs with their errors."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("ok"):
            groups.setdefault((r["scenario"], group_name(r["controller"], r.get("variant", ""))), []).append(r)
    summary: dict[str, dict[str, dict[str, Any]]] = {}
    for (scn, ctl), rs in groups.items():
        metrics = sorted({k for r in rs for k in r if k.startswith("m.")})
        summary.setdefault(scn, {})[ctl] = {k[2:]: describe(r.get(k) for r in rs) for k in metrics}
    failed = [{k: r.get(k) for k in ("scenario", "controller", "seed", "variant", "error")}
              for r in rows if not r.get("ok")]
    return {"runs": len(rows), "ok": len(rows) - len(failed), "failed": failed, "summary": summary}


# ---------------------------------------------------------------- files
def write_rows(rows: Sequence[dict[str, Any]], path) -> None:
    """One row per run: Parquet when the name ends in ``.parquet`` (needs pyarrow), else CSV."""
    import csv
    from pathlib import Path
    path = Path(path)
    columns = _columns(rows)
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq
        pq.write_table(pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in rows]), path)
        return
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in columns})


def _columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    first = ["scenario", "controller", "seed", "variant", "duration_s", "transport", "ok", "error",
             "state_source", "kernels", "ticks", "wall_time_s"]
    rest = sorted({k for r in rows for k in r if k not in first and k != "traceback"})
    return first + rest

