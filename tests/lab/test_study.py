"""``prunefc study``: the plan, the statistics against an independent computation, the files it writes.

One cheap run of the command (one condition, two arms, two seeds, 3.5 s: the pruning
contact starts at 3.0 s, so the metrics after it exist) goes through the same code path as
``make study``; its rows are checked against the sweep runner, its summary against the
statistics module and scipy's t interval computed here from the rows file.
"""
from __future__ import annotations

import csv
import json
import math
import statistics

import pytest

pytest.importorskip("cext._kernels", reason="cext not built (make setup)")

from lab import study, sweep, tune  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
ARGV = ["--conditions", "pruning-force", "--arms", "adrc,pid-hand", "--seeds", "2", "--duration", "3.5",
        "--workers", "0", "--scaling-workers", "0", "--scaling-seeds", "1", "--no-progress"]


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    rc = study.main(ARGV + ["--out", str(out)])
    rows = list(csv.DictReader((out / "rows.csv").open()))
    return rc, out, json.loads((out / "summary.json").read_text()), rows


def _num(text: str) -> float | None:
    return None if text == "" else float(text)


def test_plan_is_conditions_times_arms_times_seeds_with_both_variants():
    conds = [c for c in study.CONDITIONS if c.name in ("noise-x3", "wind-2")]
    arms = [a for a in study.ARMS if a.name in ("adrc", "pid-hand")]
    planned = study.plan(conds, arms, range(3), duration_s=2.0)
    assert len(planned) == 2 * 2 * 3
    for c, a, spec in planned:
        assert spec.scenario == c.scenario and spec.controller == a.controller and spec.duration_s == 2.0
        assert dict(spec.variant) == dict(c.variant) | dict(a.variant)
    noisy_hand = [s for c, a, s in planned if c.name == "noise-x3" and a.name == "pid-hand"]
    assert [s.seed for s in noisy_hand] == [0, 1, 2]
    assert noisy_hand[0].variant == (("noise_scale", 3.0), ("preset", "hand"))


def test_plan_refuses_a_key_the_condition_and_the_arm_both_set():
    cond = study.Condition("x", "wind-2", (("preset", "paper"),))
    with pytest.raises(ValueError, match="same key"):
        study.plan([cond], [study.ARMS[1]], range(2))


def test_every_arm_and_condition_is_a_valid_sweep_variant():
    planned = study.plan(study.CONDITIONS, study.ARMS, range(1))
    assert len(planned) == len(study.CONDITIONS) * len(study.ARMS)
    from firmware_py.params import PRESETS
    assert {dict(a.variant).get("preset", "tuned") for a in study.ARMS} <= set(PRESETS)


def test_the_run_writes_rows_summary_table_and_figures(ran):
    rc, out, doc, rows = ran
    assert rc == 0 and doc["runs"] == 4 and doc["ok"] == 4 and doc["failed"] == []
    assert [(r["condition"], r["arm"], r["seed"]) for r in rows] == [
        ("pruning-force", "adrc", "0"), ("pruning-force", "adrc", "1"),
        ("pruning-force", "pid-hand", "0"), ("pruning-force", "pid-hand", "1")]
    assert set(doc["summary"]["pruning-force"]) == {"adrc", "pid-hand"}
    assert doc["options"]["seeds"] == [0, 1] and doc["arms_order"] == ["adrc", "pid-hand"]
    for name in ("study_pruning-force.png", "study_objective.png", "study_scaling.png"):
        assert (out / "figures" / name).read_bytes()[:8] == PNG, name
    table = (out / "study.md").read_text()
    assert "| pruning-force | objective_cost |" in table and "| condition | metric | adrc | pid-hand |" in table
    # the scaling subset: the first condition x the first two arms x --scaling-seeds
    (measured,) = doc["scaling"]["measured"]
    assert measured["workers"] == 0 and measured["runs"] == 2 and measured["rows_equal_first"] is True


def test_a_row_is_the_sweep_run_of_its_arm_and_its_cost_is_the_tuning_objective(ran):
    _, _, _, rows = ran
    row = next(r for r in rows if r["arm"] == "pid-hand" and r["seed"] == "1")
    assert row["controller"] == "pid" and row["variant"] == "preset=hand"
    alone = sweep.run_one(sweep.RunSpec("pruning-force", "pid", 1, (("preset", "hand"),), 3.5))
    for k, v in alone.items():
        if k.startswith("m."):
            assert _num(row[k]) == pytest.approx(v, rel=1e-12, abs=0) if v is not None else row[k] == "", k
    assert _num(row[f"m.{study.COST}"]) == pytest.approx(tune.run_cost(alone), rel=1e-12)


@pytest.mark.parametrize("metric", ["pos_dev_max_m", "att_dev_max_deg", study.COST])
def test_the_summary_is_the_mean_and_t_interval_of_the_rows(ran, metric):
    from scipy import stats
    _, _, doc, rows = ran
    for arm in ("adrc", "pid-hand"):
        xs = [_num(r[f"m.{metric}"]) for r in rows if r["arm"] == arm]
        assert all(x is not None and math.isfinite(x) for x in xs)
        d = doc["summary"]["pruning-force"][arm][metric]
        assert d["n"] == len(xs) == 2
        assert d["mean"] == pytest.approx(statistics.fmean(xs), rel=1e-12)
        assert d["std"] == pytest.approx(statistics.stdev(xs), rel=1e-12)
        lo, hi = stats.t.interval(0.95, len(xs) - 1, loc=statistics.fmean(xs),
                                  scale=statistics.stdev(xs) / math.sqrt(len(xs)))
        assert d["ci95"] == pytest.approx((hi - lo) / 2, rel=1e-9)


def test_the_paired_difference_is_taken_seed_by_seed(ran):
    _, _, doc, rows = ran
    cost = {(r["arm"], r["seed"]): _num(r[f"m.{study.COST}"]) for r in rows}
    diffs = [cost[("pid-hand", s)] - cost[("adrc", s)] for s in ("0", "1")]
    d = doc["paired_cost_vs_reference"]["pruning-force"]["pid-hand"]
    assert doc["reference"] == "adrc" and d["n"] == 2
    assert d["mean"] == pytest.approx(statistics.fmean(diffs), rel=1e-12)
    assert d["std"] == pytest.approx(statistics.stdev(diffs), rel=1e-12)


def test_a_study_summarised_from_its_rows_file_is_the_same_summary(ran, tmp_path):
    _, out, doc, _ = ran
    again = tmp_path / "again"
    assert study.main(ARGV + ["--out", str(again), "--from-rows", str(out / "rows.csv")]) == 0
    redo = json.loads((again / "summary.json").read_text())
    assert redo["summary"] == doc["summary"] and redo["paired_cost_vs_reference"] == doc["paired_cost_vs_reference"]


def test_rows_files_that_do_not_cover_the_design_are_refused(ran, tmp_path, capsys):
    _, out, _, _ = ran
    argv = ARGV + ["--out", str(tmp_path), "--seeds", "3", "--from-rows", str(out / "rows.csv")]
    assert study.main(argv) == 2 and "not in the rows" in capsys.readouterr().err
    argv = ARGV + ["--out", str(tmp_path), "--from-rows", str(out / "rows.csv"), str(out / "rows.csv")]
    assert study.main(argv) == 2 and "twice" in capsys.readouterr().err


def test_an_infinite_value_is_counted_not_averaged():
    rows = [dict(condition="c", arm="adrc", seed=s, ok=True, **{"m.pitch_recovery_s": v, f"m.{study.COST}": 1.0})
            for s, v in enumerate([0.5, math.inf, 0.7])]
    d = study.summarize(rows)["summary"]["c"]["adrc"]["pitch_recovery_s"]
    assert d["n"] == 2 and d["n_inf"] == 1 and d["mean"] == pytest.approx(0.6)


def test_a_run_without_any_objective_term_has_no_cost():
    planned = study.plan([study.CONDITIONS[0]], [study.ARMS[0]], range(1))
    row = dict(planned[0][2].as_row(), ok=True, **{"m.est_pos_rmse_m": 0.01})
    (labelled,) = study.label_rows(planned, [row])
    assert f"m.{study.COST}" not in labelled


def test_scaling_is_runs_over_the_timed_seconds():
    from prunefc.wallclock import ManualClock

    class Clock(ManualClock):
        def perf_counter(self) -> float:        # every reading is 2.5 s after the last
            self.advance(2.5)
            return super().perf_counter()

    specs = [sweep.RunSpec("pruning-force", "adrc", s, (), 0.2) for s in range(3)]
    (m,) = study.measure_scaling(specs, [0], wall=Clock())
    assert m == {"workers": 0, "runs": 3, "seconds": pytest.approx(2.5), "runs_per_s": pytest.approx(1.2),
                 "rows_equal_first": True}


@pytest.mark.parametrize("argv, word", [(["--arms", "nope"], "unknown arm"), (["--seeds", "1"], ">= 2"),
                                        (["--conditions", "wind-9"], "unknown condition")])
def test_cli_refuses_bad_options_before_running(argv, word, capsys, tmp_path):
    assert study.main(argv + ["--workers", "0", "--out", str(tmp_path)]) == 2
    assert word in capsys.readouterr().err
