"""Equal tuning of every controller: one optimizer, one budget, one objective, training seeds only.

A study tunes one controller's search space (:data:`SPACES`) with Optuna's
seeded TPE sampler for a fixed number of trials; each trial flies the training
set (scenarios x training seeds, as sweep runs on the same Dask cluster) with
the trial's parameters and scores it with :func:`objective`.  The best trial is
then flown on the held-out seeds, next to the controller's starting preset,
so the record says what the tuning bought on seeds it never saw.

Trials run one after another (each one's runs in parallel), so a study is a
function of its options: the same seed, spaces and budget give the same trials.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from . import sweep

#: seeds the tuner trains on (the evaluation seeds start at 0: docs/sweeps.md)
TRAIN_SEED_BASE = 1000

#: the training scenarios by default: disturbance rejection (wind, contact) and a deformation
DEFAULT_SCENARIOS = ("wind-4", "pruning-force", "deform-single-fold")


@dataclass(frozen=True)
class Dim:
    """One searched quantity: a name, a range, log-scaled or not."""

    name: str
    low: float
    high: float
    log: bool = True


@dataclass(frozen=True)
class Space:
    """A controller's search space and how a point of it becomes firmware parameters."""

    controller: str
    dims: tuple[Dim, ...]
    to_params: Callable[[dict[str, float]], dict[str, float]]
    method: str

    def start(self) -> dict[str, float]:
        """The starting preset's point (its parameters are the firmware's defaults)."""
        return {d.name: _default_point(self.controller, d.name) for d in self.dims}


# ---------------------------------------------------------------- the three spaces
def _adrc_params(x: dict[str, float]) -> dict[str, float]:
    # bandwidth parameterisation (docs/controller.md): observer and controller bandwidths, not raw gains,
    # so every trial is a stable linear design and the search has six dimensions instead of 40
    from firmware_py.params import TUNED, _eso_from_bandwidth, _nlsef_from_bandwidth
    out: dict[str, float] = {}
    for ch in ("X", "Y"):
        row = dict(_eso_from_bandwidth(x["xy_wo"], TUNED[ch]["DEL"]))
        row.update(_nlsef_from_bandwidth(x["xy_wc"], TUNED[ch]["NLC"], TUNED[ch]["NLR"]))
        out.update({f"ADRC_{ch}_{k}": v for k, v in row.items()})
    out.update({f"ADRC_Z_{k}": v for k, v in _eso_from_bandwidth(x["z_wo"], TUNED["Z"]["DEL"]).items()})
    out["ADRC_Z_K1"], out["ADRC_Z_K2"] = x["z_wc"] ** 2, 2.0 * x["z_wc"]
    for ch in ("ROLL", "PTCH"):
        row = dict(_eso_from_bandwidth(x["att_wo"], TUNED[ch]["DEL"]))
        row.update(_nlsef_from_bandwidth(x["att_wc"], TUNED[ch]["NLC"], TUNED[ch]["NLR"]))
        out.update({f"ADRC_{ch}_{k}": v for k, v in row.items()})
    return out


def _names_as_params(x: dict[str, float]) -> dict[str, float]:
    return dict(x)


SPACES: dict[str, Space] = {
    "adrc": Space("adrc", (
        Dim("xy_wc", 0.3, 2.0), Dim("xy_wo", 1.0, 10.0), Dim("z_wc", 1.0, 8.0), Dim("z_wo", 20.0, 150.0),
        Dim("att_wc", 4.0, 16.0), Dim("att_wo", 20.0, 80.0)), _adrc_params,
        "bandwidths: x/y NLSEF wc and ESO wo, z PD wc and ESO wo, roll/pitch NLSEF wc and ESO wo"),
    "pid": Space("pid", (
        Dim("PID_XY_P", 0.3, 5.0), Dim("PID_Z_P", 0.5, 8.0), Dim("PID_VXY_P", 0.5, 10.0),
        Dim("PID_VXY_I", 0.05, 5.0), Dim("PID_VZ_P", 1.0, 30.0), Dim("PID_VZ_I", 0.3, 40.0),
        Dim("PID_ATT_P", 1.0, 15.0), Dim("PID_RATE_P", 4.0, 60.0)), _names_as_params,
        "the cascade's position, velocity (P, I), attitude and rate gains"),
    "lqr": Space("lqr", (
        Dim("LQR_Q_XY", 1.0, 1e4), Dim("LQR_Q_Z", 0.1, 1e3), Dim("LQR_Q_VXY", 0.01, 100.0),
        Dim("LQR_Q_VZ", 0.01, 100.0), Dim("LQR_Q_ATT", 1.0, 1e4), Dim("LQR_Q_RATE", 0.1, 500.0),
        Dim("LQR_R_T", 1e-6, 1e-2), Dim("LQR_R_M", 1e-4, 1.0)), _names_as_params,
        "the state and input weights of the Riccati design (yaw weights and the integral time kept)"),
}


def _default_point(controller: str, name: str) -> float:
    from firmware_py.params import PARAMS, TUNED
    if controller != "adrc":
        return PARAMS[name].default
    # the tuned preset's bandwidths (firmware_py.params, TUNED)
    return {"xy_wc": 1.0 / TUNED["X"]["NLH"], "xy_wo": TUNED["X"]["B01"] / 3.0,
            "z_wc": math.sqrt(TUNED["Z"]["K1"]), "z_wo": TUNED["Z"]["B01"] / 3.0,
            "att_wc": 1.0 / TUNED["ROLL"]["NLH"], "att_wo": TUNED["ROLL"]["B01"] / 3.0}[name]


# ---------------------------------------------------------------- the objective
#: reference scales of the objective's terms: what counts as "one unit" of each error
SCALES = {"pos_dev_max_m": 0.05, "z_rmse_m": 0.01, "att_dev_max_deg": 2.0, "rotor_jitter_rad_s": 50.0}
#: constraints: a run past either costs PENALTY on top of its terms
TILT_LIMIT_DEG = 20.0
SAT_LIMIT = 0.05
PENALTY = 100.0
#: what a failed run (diverged, refused parameter) costs
FAILED_COST = 1000.0


def run_cost(row: dict[str, Any]) -> float:
    """One run's cost: the sum of its scaled error and effort terms, plus penalties (docs/sweeps.md, "Tuning").

    Terms a scenario does not define (None) are left out; a failed run costs :data:`FAILED_COST`."""
    if not row.get("ok"):
        return FAILED_COST
    cost = 0.0
    for name, scale in SCALES.items():
        v = row.get(f"m.{name}")
        if v is not None:
            if not math.isfinite(v):
                return FAILED_COST
            cost += v / scale
    tilt = row.get("m.att_dev_max_deg")
    if tilt is not None and tilt > TILT_LIMIT_DEG:
        cost += PENALTY
    sat = row.get("m.rotor_sat_frac")
    if sat is not None and sat > SAT_LIMIT:
        cost += PENALTY
    return cost


def objective(rows: Sequence[dict[str, Any]]) -> float:
    """A parameter set's score on a set of runs: the mean run cost (lower is better)."""
    return sum(run_cost(r) for r in rows) / max(1, len(rows))


# ---------------------------------------------------------------- the study
@dataclass
class StudyOptions:
    """What a study flies and how long it searches."""

    controller: str
    trials: int = 40
    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    train_seeds: int = 4
    eval_seeds: int = 8
    duration_s: float | None = None
    seed: int = 0                    # the sampler's
    startup_trials: int = 10         # random trials before TPE models the objective


def _specs(opts: StudyOptions, params: dict[str, float], seeds: range) -> list[sweep.RunSpec]:
    fixed = sorted(params.items())
    return [sweep.RunSpec(s, opts.controller, seed, tuple(fixed), opts.duration_s)
            for s in opts.scenarios for seed in seeds]


def study(opts: StudyOptions, execute: Callable[[list[sweep.RunSpec]], list[dict]],
          progress: Callable[[int, float, float], None] | None = None) -> dict[str, Any]:
    """Tune ``opts.controller``; ``execute`` flies a list of specs (e.g. :func:`lab.sweep.run` on a cluster).

    Returns the study's record: options, space, every trial, the best parameters and the held-out
    comparison of the best against the starting preset."""
    import optuna
    if opts.controller not in SPACES:
        raise ValueError(f"controller must be one of {sorted(SPACES)}, got {opts.controller!r}")
    if opts.trials < 1:
        raise ValueError("trials must be >= 1")
    space = SPACES[opts.controller]
    train = range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + opts.train_seeds)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=opts.seed, n_startup_trials=opts.startup_trials, multivariate=True)
    st = optuna.create_study(direction="minimize", sampler=sampler)
    # the starting preset is trial 0: every study starts from the hand tuning and can only improve on it
    st.enqueue_trial(space.start())
    trials = []
    best = math.inf
    for i in range(opts.trials):
        trial = st.ask()
        x = {d.name: trial.suggest_float(d.name, d.low, d.high, log=d.log) for d in space.dims}
        rows = execute(_specs(opts, space.to_params(x), train))
        value = objective(rows)
        st.tell(trial, value)
        best = min(best, value)
        trials.append({"number": i, "point": x, "objective": value,
                       "failed": sum(1 for r in rows if not r.get("ok"))})
        if progress is not None:
            progress(i, value, best)
    best_trial = min(trials, key=lambda t: (t["objective"], t["number"]))
    best_params = space.to_params(best_trial["point"])
    held_out = range(0, opts.eval_seeds)
    evaluation = {}
    for label, params in (("start", space.to_params(space.start())), ("best", best_params)):
        rows = execute(_specs(opts, params, held_out))
        evaluation[label] = {"objective": objective(rows), "costs": [run_cost(r) for r in rows],
                             # grouped by scenario and controller: the parameters are this entry's own
                             "summary": sweep.summarize([dict(r, variant="") for r in rows])["summary"]}
    return {
        "controller": opts.controller, "method": space.method,
        "optimizer": f"optuna {optuna.__version__} TPESampler(seed={opts.seed}, n_startup_trials="
                     f"{opts.startup_trials}, multivariate=True)",
        "budget": {"trials": opts.trials, "runs_per_trial": len(opts.scenarios) * opts.train_seeds},
        "scenarios": list(opts.scenarios), "train_seeds": [train.start, train.stop - 1],
        "eval_seeds": [held_out.start, held_out.stop - 1], "duration_s": opts.duration_s,
        "objective": {"scales": SCALES, "tilt_limit_deg": TILT_LIMIT_DEG, "sat_limit": SAT_LIMIT,
                      "penalty": PENALTY, "failed_cost": FAILED_COST},
        "space": [{"name": d.name, "low": d.low, "high": d.high, "log": d.log} for d in space.dims],
        "trials": trials, "best": {"trial": best_trial["number"], "point": best_trial["point"],
                                   "objective": best_trial["objective"], "params": best_params},
        "held_out": evaluation,
    }
