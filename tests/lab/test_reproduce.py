"""``prunefc reproduce`` on a two-scenario subset: files, JSON keys, figures, report table.

The full run is `make reproduce` (and the slow test below); this one checks the
machinery on the smallest meaningful set: one figure with ADRC alone (Fig. 9)
and one with the three controllers overlaid (Fig. 16). The quad fold is flown as
a retimed copy (tests/support/scenarios.py): the steady hover before the fold is
cut from 10 s to 3 s, the fold and the 4 s after it are the scenario's quick run,
so the same floors apply and are met (the bundled scenarios' floors:
tests/lab/test_runner.py); pruning-force is flown as bundled.
"""
from __future__ import annotations

import json

import pytest

pytest.importorskip("cext._kernels", reason="cext not built (make setup)")

from support.scenarios import HOVER_BEFORE_EVENT_S, retimed  # noqa: E402
from support.session import once_per_session  # noqa: E402

from lab import reproduce  # noqa: E402
from prunefc.scenario import load_scenario  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"

#: the fold of the retimed quad fold (bundled: at 10 s, 20 s long, quick 14 s)
FOLD_T = HOVER_BEFORE_EVENT_S
#: scenario -> (times moved, run length s, quick run length s) of the copies reproduce flies here
RETIMED = {"deform-quad-fold": ({10.0: FOLD_T}, FOLD_T + 10.0, FOLD_T + 4.0)}


def _reproduce(d) -> None:
    files = {n: retimed(n, d / "scenarios", times, dur, quick) for n, (times, dur, quick) in RETIMED.items()}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(reproduce, "load_scenario", lambda name: load_scenario(files.get(name, name)))
        rc = reproduce.main(["--out", str(d / "out"), "--quick", "--scenarios", "deform-quad-fold,pruning-force",
                             "--no-fixed", "--no-progress", "--transport", "inprocess", "--with-truth"])
    assert rc == 0


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """The output folder of one reproduce run, shared by this module's tests on every xdist worker."""
    d = once_per_session(tmp_path_factory, "repro", _reproduce) / "out"
    ticks = {(r["scenario"], r["ticks"]) for r in json.loads((d / "results.json").read_text())["runs"]}
    assert ticks == {("deform-quad-fold", round((FOLD_T + 4.0) * 1000)), ("pruning-force", 8000)}, "the copy flew"
    return d


def test_results_json_has_every_run_with_the_documented_keys(out):
    doc = json.loads((out / "results.json").read_text())
    runs = {(r["scenario"], r["controller"]) for r in doc["runs"]}
    assert runs == {(s, c) for s in ("deform-quad-fold", "pruning-force") for c in ("adrc", "pid", "lqr")}
    for r in doc["runs"]:
        assert {"scenario", "controller", "kernels", "transport", "sim_time_s", "wall_time_s", "ticks",
                "deadline_misses", "metrics"} <= set(r)
        assert r["transport"] == "inprocess" and r["quick"] is True
    assert doc["quick"] is True
    assert set(doc["paper_claims"]) == {"deform-quad-fold", "pruning-force"}


def test_floors_are_checked_and_reported(out):
    doc = json.loads((out / "results.json").read_text())
    floors = {(f["scenario"], f["metric"]): f for f in doc["floors"]}
    assert ("deform-quad-fold", "pos_dev_max_m") in floors and ("pruning-force", "pitch_recovery_s") in floors
    assert all(f["kernels"] == "float32" for f in doc["floors"])
    assert all(f["passed"] for f in doc["floors"]), [f for f in doc["floors"] if not f["passed"]]
    # --with-truth: each state source judged by its own floors (runner.FLOORS / FLOORS_ESTIMATED)
    bound = {(f["state_source"], f["scenario"], f["metric"]): f["bound"] for f in doc["floors"]}
    assert bound[("truth", "deform-quad-fold", "pos_dev_max_m")] == 0.01
    assert bound[("estimated", "deform-quad-fold", "pos_dev_max_m")] == 0.05
    sources = {(r["scenario"], r["controller"], r["state_source"]) for r in doc["runs"]}
    assert ("pruning-force", "adrc", "truth") in sources and ("pruning-force", "pid", "truth") not in sources


def test_figures_of_the_subset_exist_and_are_png(out):
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == ["fig09_quad_fold.png", "fig16_pruning.png"]
    for name in figs:
        data = (out / "figures" / name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000


def test_report_puts_every_controller_next_to_the_papers_claim(out):
    text = (out / "report.md").read_text()
    assert "| scenario | metric | ADRC | PID | LQR | ADRC truth | floor (ADRC) | paper |" in text
    assert "| est_pos_rmse_m |" in text and "| est_att_rmse_deg |" in text      # the estimator's errors
    assert reproduce.PAPER_CLAIMS["pruning-force"] in text
    assert "pitch_recovery_s" in text and "figures/fig16_pruning.png" in text


def test_unknown_scenario_is_refused(tmp_path, capsys):
    assert reproduce.main(["--out", str(tmp_path), "--scenarios", "nope", "--no-progress"]) == 2
    assert "nope" in capsys.readouterr().err


@pytest.mark.slow
def test_full_reproduce_meets_every_float32_floor(tmp_path):
    assert reproduce.main(["--out", str(tmp_path), "--no-progress", "--transport", "inprocess"]) == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    from lab import runner
    from prunefc.scenario import load_scenario
    # in process, the mission scenarios are left out (their logic lives in the firmware process): their
    # figures and floors belong to the MAVLink reproduce
    missions = {n for f in reproduce.FIGURES for n in f[1] if load_scenario(n).is_mission}
    assert missions, "the shipped mission scenario is in the figure list"
    figures = [f for f in reproduce.FIGURES if not set(f[1]) & missions]
    assert len(list((tmp_path / "figures").glob("*.png"))) == len(figures)
    f32 = [f for f in doc["floors"] if f["kernels"] == "float32"]
    # on the estimate; the one known miss: the single fold's heading bias (tests/lab/test_runner.py)
    missed = [(f["scenario"], f["metric"]) for f in f32 if not f["passed"]]
    expected = [fl for fl in runner.FLOORS_ESTIMATED if fl[0] not in missions]
    assert len(f32) == len(expected) and missed in ([], [("deform-single-fold", "est_att_rmse_deg")])
