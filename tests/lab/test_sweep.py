"""``prunefc sweep``: the plan it makes, the statistics it reports, and runs that do not depend on the cluster.

Oracles: a textbook t quantile and the coverage of the 95 % interval over many
seeded samples (statistics); the scenario runner itself (a sweep row is the
run that ``run_scenario`` gives for the same scenario and seed); the same rows
on one process and on a two-worker Dask cluster.
"""
from __future__ import annotations

import dataclasses
import json
import math
import random

import pytest

pytest.importorskip("cext._kernels", reason="cext not built (make setup)")

from lab import runner, sweep, sweep_cli  # noqa: E402
from prunefc.scenario import load_scenario  # noqa: E402

#: a short flight with an event: the pruning contact starts at 3.0 s
SHORT = dict(scenarios=["pruning-force"], duration_s=3.5)


def _metrics(row: dict) -> dict:
    return {k: v for k, v in row.items() if k.startswith("m.")}


# ---------------------------------------------------------------- statistics
def test_describe_matches_the_textbook_interval():
    d = sweep.describe(range(1, 11))
    assert d["n"] == 10 and d["mean"] == 5.5
    assert d["std"] == pytest.approx(math.sqrt(110 / 12), rel=1e-12)
    # t(0.975, 9) = 2.262157 (statistical tables)
    assert d["ci95"] == pytest.approx(2.262157 * math.sqrt(110 / 12) / math.sqrt(10), rel=1e-6)


def test_describe_leaves_out_undefined_values_and_says_when_there_is_no_spread():
    assert sweep.describe([None, float("nan"), 2.0]) == {"n": 1, "mean": 2.0, "std": None, "ci95": None}
    assert sweep.describe([]) == {"n": 0, "mean": None, "std": None, "ci95": None}


def test_the_95_percent_interval_covers_the_true_mean_95_percent_of_the_time():
    # 400 samples of 8 normal draws; the count of intervals holding the true mean 0 is Binomial(400, 0.95):
    # mean 380, std 4.36, so 4 std either side is 362.6 .. 397.4
    rng = random.Random(20261223)
    hits = 0
    for _ in range(400):
        d = sweep.describe(rng.gauss(0.0, 1.0) for _ in range(8))
        hits += abs(d["mean"]) <= d["ci95"]
    assert 363 <= hits <= 397


def test_summary_groups_by_scenario_controller_and_variant_and_lists_failures():
    rows = [dict(scenario="s", controller="adrc", seed=i, variant="", ok=True, **{"m.e": float(i)})
            for i in range(4)]
    rows += [dict(scenario="s", controller="adrc", seed=0, variant="noise_scale=2", ok=True, **{"m.e": 9.0}),
             dict(scenario="s", controller="pid", seed=3, variant="", ok=False, error="ValueError: boom")]
    doc = sweep.summarize(rows)
    assert doc["runs"] == 6 and doc["ok"] == 5
    assert doc["failed"] == [dict(scenario="s", controller="pid", seed=3, variant="", error="ValueError: boom")]
    assert doc["summary"]["s"]["adrc"]["e"]["mean"] == 1.5 and doc["summary"]["s"]["adrc"]["e"]["n"] == 4
    assert doc["summary"]["s"]["adrc noise_scale=2"]["e"] == {"n": 1, "mean": 9.0, "std": None, "ci95": None}
    assert "pid" not in doc["summary"]["s"]


# ---------------------------------------------------------------- the plan
def test_plan_is_the_product_of_scenarios_controllers_variants_and_seeds():
    specs = sweep.plan(["wind-2", "wind-4"], ["adrc", "pid"], range(5), grid=[("noise_scale", [1.0, 2.0])],
                       fixed=[("preset", "paper")], duration_s=3.0)
    assert len(specs) == 2 * 2 * 2 * 5 and len(set(specs)) == len(specs)
    assert {s.label for s in specs} == {"noise_scale=1,preset=paper", "noise_scale=2,preset=paper"}
    assert all(s.duration_s == 3.0 for s in specs)


@pytest.mark.parametrize("key, word", [("NO_SUCH_PARAM", "unknown sweep key"), ("GF_RADIUS", "vehicle-logic")])
def test_plan_refuses_a_key_it_cannot_apply(key, word):
    with pytest.raises(ValueError, match=word):
        sweep.plan(["wind-2"], ["adrc"], [0], grid=[(key, [1.0])])


def test_plan_refuses_a_key_given_twice():
    with pytest.raises(ValueError, match="twice"):
        sweep.plan(["wind-2"], ["adrc"], [0], grid=[("noise_scale", [1.0])], fixed=[("noise_scale", 2.0)])


@pytest.mark.parametrize("text", ["noeq", "=1", "X=", "X=1,nan"])
def test_assignments_are_checked(text):
    with pytest.raises(ValueError):
        sweep.parse_assignment(text)


# ---------------------------------------------------------------- runs
def test_a_row_is_the_scenario_run_with_the_seed_replaced():
    spec = sweep.plan(SHORT["scenarios"], ["adrc"], [7], duration_s=SHORT["duration_s"])[0]
    row = sweep.run_one(spec)
    assert row["ok"], row.get("error")
    scn = dataclasses.replace(load_scenario("pruning-force"), seed=7, duration_s=3.5)
    direct = runner.run_scenario(scn, controller="adrc").to_json()["metrics"]
    assert _metrics(row) == {f"m.{k}": v for k, v in direct.items()}
    other = sweep.run_one(dataclasses.replace(spec, seed=8))
    assert _metrics(other) != _metrics(row)          # the seed reaches the wind and the sensors


def test_a_failing_run_is_a_row_with_its_error_and_the_others_still_run():
    good, = sweep.plan(SHORT["scenarios"], ["adrc"], [0], duration_s=1.0)
    bad = dataclasses.replace(good, variant=(("ADRC_Z_TDR", -5.0),))
    rows = sweep.run([good, bad], workers=0, progress=False)
    assert rows[0]["ok"] and not rows[1]["ok"]
    assert "ADRC_Z_TDR" in rows[1]["error"]
    assert sweep.summarize(rows)["failed"][0]["seed"] == 0


def test_a_model_error_changes_the_plant_not_the_controller():
    # hovering on the true state, the controller ends up holding the true weight whatever its model says:
    # 20 % more body mass takes total thrust (the sum of the squared rotor speeds) up by the total mass ratio
    import numpy as np

    from prunefc.airframe import load_airframe
    base, = sweep.plan(SHORT["scenarios"], ["adrc"], [0], duration_s=2.9, fixed=[("state_source", "truth")])
    heavy = dataclasses.replace(base, variant=base.variant + (("mass_error", 0.2),))
    thrust = [float(np.mean(np.sum(sweep._fly(s).trajectory.rotor_cmd[-500:] ** 2, axis=1))) for s in (base, heavy)]
    af = load_airframe(load_scenario("pruning-force").airframe)
    ratio = (af.total_mass + 0.2 * af.body_mass) / af.total_mass
    assert thrust[1] / thrust[0] == pytest.approx(ratio, rel=1e-3)


def test_a_model_error_is_refused_through_the_processes():
    with pytest.raises(ValueError, match="in process only"):
        runner.run_scenario("pruning-force", transport="mavlink", plant_airframe=object())


@pytest.mark.processes
def test_rows_do_not_depend_on_the_number_of_workers():
    specs = sweep.plan(SHORT["scenarios"], ["adrc", "lqr"], [0, 1], duration_s=1.5)
    alone = sweep.run(specs, workers=0, progress=False)
    cluster = sweep.run(specs, workers=2, progress=False)
    assert [s.as_row() for s in specs] == [{k: r[k] for k in specs[0].as_row()} for r in cluster]
    assert [_metrics(r) for r in alone] == [_metrics(r) for r in cluster]
    assert all(r["ok"] for r in cluster)


# ---------------------------------------------------------------- command line
def test_cli_writes_rows_and_a_summary(tmp_path):
    out, js = tmp_path / "rows.csv", tmp_path / "summary.json"
    rc = sweep_cli.main(["--scenarios", "pruning-force", "--controllers", "adrc", "--seeds", "2", "--duration",
                         "3.5", "--workers", "0", "--no-progress", "--out", str(out), "--json", str(js)])
    assert rc == 0
    doc = json.loads(js.read_text())
    stats = doc["summary"]["pruning-force"]["adrc"]["z_rmse_m"]
    assert set(stats) == {"mean", "std", "ci95", "n"} and stats["n"] == 2
    lines = out.read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("scenario,controller,seed,variant")


@pytest.mark.parametrize("argv, word", [
    (["--scenarios", "no-such-scenario"], "no-such-scenario"),
    (["--set", "noise_scale=1,2"], "one value"),
    (["--grid", "NOT_A_PARAM=1"], "unknown sweep key"),
    (["pruning-mission"], "runs only through MAVLink"),      # the in-process twin has no mission logic
])
def test_cli_refuses_bad_options_before_running(argv, word, capsys):
    assert sweep_cli.main(argv + ["--workers", "0", "--no-progress"]) == 2
    assert word in capsys.readouterr().err


@pytest.mark.processes
def test_the_documented_command_line_gives_the_same_summary_on_one_worker_or_two(tmp_path):
    """The contract scripts use: positional scenarios, comma-separated controllers, the JSON's engine/runs/summary."""
    docs = []
    for workers in ("1", "2"):
        js = tmp_path / f"w{workers}.json"
        rc = sweep_cli.main(["pruning-force", "--controllers", "adrc,pid", "--seeds", "2", "--duration", "3.2",
                             "--workers", workers, "--no-progress", "--json", str(js)])
        assert rc == 0
        docs.append(json.loads(js.read_text()))
    for doc in docs:
        assert doc["engine"] == "dask" and doc["runs"] == 4 and doc["failed"] == []
        assert set(doc["summary"]["pruning-force"]) == {"adrc", "pid"}
    assert docs[0]["summary"] == docs[1]["summary"]


def test_controllers_are_read_comma_or_space_separated():
    assert sweep_cli.controllers_of(["adrc,pid", "lqr", "pid"]) == ["adrc", "pid", "lqr"]
    with pytest.raises(ValueError, match="unknown controller"):
        sweep_cli.controllers_of(["adrc,mpc"])


def test_all_is_every_scenario_a_sweep_can_fly():
    import argparse
    from prunefc.scenario import list_scenarios
    args = argparse.Namespace(scenario_args=["all"], scenarios=None, grid=[], fixed=[], seed_base=0, seeds=1,
                              controllers=["adrc"], duration=1.0, transport="inprocess")
    names = {s.scenario for s in sweep_cli.specs_from_args(args)}
    assert names == set(list_scenarios(include_missions=False)) and "pruning-mission" not in names
