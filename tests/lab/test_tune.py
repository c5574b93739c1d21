"""``prunefc tune``: the objective, the spaces, and a study that never sees the seeds it is judged on.

The study is driven here by recording executors: a known cost surface (so the
optimizer's progress has an oracle) and, for the end-to-end run, the real
sweep runner in this process.  The committed records of prunefc/studies are the
oracle of the presets: the table defaults and ``hand`` must be what they say.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from lab import sweep, tune, tune_cli

pytest.importorskip("optuna", reason="optuna not installed (make setup)")


def test_run_cost_is_the_sum_of_scaled_terms_plus_penalties():
    row = {"ok": True, "m.pos_dev_max_m": 0.10, "m.z_rmse_m": 0.02, "m.att_dev_max_deg": 4.0,
           "m.rotor_jitter_rad_s": 25.0, "m.rotor_sat_frac": 0.0}
    assert tune.run_cost(row) == pytest.approx(0.10 / 0.05 + 0.02 / 0.01 + 4.0 / 2.0 + 25.0 / 50.0)
    tilted = dict(row, **{"m.att_dev_max_deg": 30.0})
    assert tune.run_cost(tilted) == pytest.approx(2 + 2 + 15 + 0.5 + tune.PENALTY)
    saturated = dict(row, **{"m.rotor_sat_frac": 0.2})
    assert tune.run_cost(saturated) == pytest.approx(tune.run_cost(row) + tune.PENALTY)
    assert tune.run_cost({"ok": False}) == tune.FAILED_COST
    assert tune.run_cost(dict(row, **{"m.z_rmse_m": math.inf})) == tune.FAILED_COST
    assert tune.run_cost({"ok": True, "m.z_rmse_m": None, "m.pos_dev_max_m": 0.05}) == pytest.approx(1.0)


def test_the_adrc_space_starts_at_the_tuned_preset():
    from firmware_py.params import preset
    tuned = preset("tuned")
    params = tune.SPACES["adrc"].to_params(tune.SPACES["adrc"].start())
    assert len(params) >= 20
    for name, v in params.items():
        assert v == pytest.approx(tuned[name], rel=1e-12), name


@pytest.mark.parametrize("controller", sorted(tune.SPACES))
def test_every_point_of_a_space_is_a_valid_parameter_set(controller):
    from firmware_py.params import validate
    space = tune.SPACES[controller]
    for corner in ("low", "high"):
        params = space.to_params({d.name: getattr(d, corner) for d in space.dims})
        for name, v in params.items():
            ok, reason = validate(name, v)
            assert ok, reason
    start = space.start()
    assert all(d.low <= start[d.name] <= d.high for d in space.dims), start


class Recorder:
    """An executor that scores each run on a known bowl (minimum at PID_Z_P = 3, PID_VZ_P = 12) and keeps
    every spec it was asked to fly."""

    def __init__(self) -> None:
        self.specs: list[sweep.RunSpec] = []

    def __call__(self, specs):
        self.specs += specs
        rows = []
        for s in specs:
            p = dict(s.variant)
            err = math.log(p["PID_Z_P"] / 3.0) ** 2 + math.log(p["PID_VZ_P"] / 12.0) ** 2
            rows.append(dict(s.as_row(), ok=True, **{"m.z_rmse_m": 0.01 * (1.0 + err)}))
        return rows


def test_a_study_improves_on_its_start_and_trains_only_on_training_seeds():
    rec = Recorder()
    opts = tune.StudyOptions("pid", trials=25, scenarios=("pruning-force",), train_seeds=2, eval_seeds=3, seed=5)
    record = tune.study(opts, rec)
    assert record["trials"][0]["point"] == tune.SPACES["pid"].start()          # the hand preset first
    assert record["best"]["objective"] < record["trials"][0]["objective"]
    assert record["best"]["objective"] == min(t["objective"] for t in record["trials"])
    train = [s.seed for s in rec.specs[:25 * 2]]
    held = [s.seed for s in rec.specs[25 * 2:]]
    assert set(train) == {1000, 1001} and set(held) == {0, 1, 2}
    assert len(rec.specs) == 25 * 2 + 2 * 3
    assert record["budget"] == {"trials": 25, "runs_per_trial": 2}


def test_a_study_is_a_function_of_its_options():
    opts = tune.StudyOptions("lqr", trials=12, scenarios=("wind-4",), train_seeds=1, eval_seeds=1, seed=3)
    bowl = lambda specs: [dict(s.as_row(), ok=True, **{"m.z_rmse_m": sum(math.log(v) ** 2 for _, v in s.variant)})
                          for s in specs]  # noqa: E731
    a, b = tune.study(opts, bowl), tune.study(opts, bowl)
    assert a["trials"] == b["trials"]
    c = tune.study(tune.StudyOptions("lqr", trials=12, scenarios=("wind-4",), train_seeds=1, eval_seeds=1, seed=4),
                   bowl)
    assert c["trials"] != a["trials"]


def test_cli_writes_a_parameter_file_the_firmware_reads(tmp_path):
    from firmware_py.paramstore import parse_store
    out, rec = tmp_path / "pid.params", tmp_path / "pid.json"
    rc = tune_cli.main(["--controller", "pid", "--trials", "2", "--scenarios", "pruning-force", "--seeds", "1",
                        "--eval-seeds", "1", "--duration", "3.2", "--workers", "0", "--out", str(out),
                        "--record", str(rec)])
    assert rc == 0
    record = json.loads(rec.read_text())
    assert parse_store(out.read_bytes()) == record["best"]["params"]
    # the firmware's store (as firmware_py.app builds it on a flight core) takes every value of the file
    from firmware_py import params as P
    from firmware_py.core import FlightCore
    from firmware_py.paramstore import ParamStore
    from prunefc.airframe import load_airframe
    core = FlightCore(load_airframe("paper"), controller="pid")
    store = ParamStore(out)
    for name, row in P.PARAMS.items():
        store.add(row, (lambda n=name: core.get_param(n)), (lambda v, n=name: bool(core.set_param(n, v))))
    assert store.load() == []
    assert {n: core.get_param(n) for n in record["best"]["params"]} == pytest.approx(record["best"]["params"])
    assert set(record["held_out"]) == {"start", "best"}
    assert record["held_out"]["start"]["summary"]["pruning-force"]["pid"]["z_rmse_m"]["n"] == 1


@pytest.mark.parametrize("argv", [["pid", "--trials", "0"], ["pid", "--scenarios", "nope"]])
def test_cli_refuses_bad_options(argv, capsys):
    assert tune_cli.main(argv + ["--workers", "0"]) == 2
    assert "prunefc tune" in capsys.readouterr().err


def test_cli_refuses_a_duration_that_is_not_positive(capsys):
    with pytest.raises(SystemExit) as exc:
        tune_cli.main(["pid", "--duration", "-1"])
    assert exc.value.code == 2 and "must be a finite number > 0" in capsys.readouterr().err


# ---------------------------------------------------------------- the recorded studies (prunefc/studies)
STUDIES = Path(__file__).resolve().parents[2] / "prunefc" / "studies"
RECORDS = {c: json.loads((STUDIES / f"tuned-{c}.json").read_text()) for c in sorted(tune.SPACES)}


def test_the_three_recorded_studies_had_the_same_treatment():
    keys = ("optimizer", "budget", "scenarios", "train_seeds", "eval_seeds", "duration_s", "objective")
    first = RECORDS["adrc"]
    for c, rec in RECORDS.items():
        assert rec["controller"] == c
        assert {k: rec[k] for k in keys} == {k: first[k] for k in keys}, c
        assert rec["train_seeds"][0] >= tune.TRAIN_SEED_BASE and rec["eval_seeds"][1] < tune.TRAIN_SEED_BASE
        assert len(rec["trials"]) == rec["budget"]["trials"]
        assert rec["best"]["objective"] == min(t["objective"] for t in rec["trials"])
        # the record's objective is the one this code computes (same scales, penalties)
        assert rec["objective"]["scales"] == tune.SCALES and rec["objective"]["penalty"] == tune.PENALTY


def _adopted(controller: str) -> bool:
    """The rule the presets follow: a study's best is adopted only if it beat its start on the held-out seeds
    (for the ADRC the floors must hold too; its study did not get that far)."""
    ho = RECORDS[controller]["held_out"]
    return ho["best"]["objective"] < ho["start"]["objective"]


@pytest.mark.parametrize("controller", sorted(tune.SPACES))
def test_the_presets_follow_each_studys_held_out_verdict(controller):
    from firmware_py.params import preset
    rec = RECORDS[controller]
    tuned, hand = preset("tuned"), preset("hand")
    start = tune.SPACES[controller].to_params(rec["trials"][0]["point"])
    best = rec["best"]["params"]
    assert set(start) == set(best)
    if _adopted(controller):
        assert {n: tuned[n] for n in best} == best
    else:
        assert {n: tuned[n] for n in start} == pytest.approx(start, rel=1e-12)
    # hand is where every study started, adopted or not
    assert {n: hand[n] for n in start} == pytest.approx(start, rel=1e-12)


def test_every_parameter_file_is_its_recorded_best():
    from firmware_py.paramstore import parse_store
    for controller, rec in RECORDS.items():
        assert parse_store((STUDIES / f"tuned-{controller}.params").read_bytes()) == rec["best"]["params"]


def test_hand_differs_from_tuned_only_where_a_study_was_adopted():
    from firmware_py.params import preset
    tuned, hand = preset("tuned"), preset("hand")
    adopted = {n for c in RECORDS if _adopted(c) for n in RECORDS[c]["best"]["params"]}
    assert {n for n in tuned if tuned[n] != hand[n]} <= adopted
