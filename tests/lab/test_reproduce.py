"""``prunefc reproduce`` on a two-scenario subset: files, JSON keys, figures, report table.

The full run is `make reproduce` (and the slow test below); this one checks the
machinery on the smallest meaningful set: one figure with ADRC alone (Fig. 9)
and one with the three controllers overlaid (Fig. 16).
"""
from __future__ import annotations

import json

import pytest

pytest.importorskip("cext._kernels", reason="cext not built (make setup)")

from lab import reproduce  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("repro")
    rc = reproduce.main(["--out", str(d), "--quick", "--scenarios", "deform-quad-fold,pruning-force",
                         "--no-fixed", "--no-progress", "--transport", "inprocess"])
    assert rc == 0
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


def test_figures_of_the_subset_exist_and_are_png(out):
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == ["fig09_quad_fold.png", "fig16_pruning.png"]
    for name in figs:
        data = (out / "figures" / name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000


def test_report_puts_every_controller_next_to_the_papers_claim(out):
    text = (out / "report.md").read_text()
    assert "| scenario | metric | ADRC | PID | LQR | floor (ADRC) | paper |" in text
    assert reproduce.PAPER_CLAIMS["pruning-force"] in text
    assert "pitch_recovery_s" in text and "figures/fig16_pruning.png" in text


def test_unknown_scenario_is_refused(tmp_path, capsys):
    assert reproduce.main(["--out", str(tmp_path), "--scenarios", "nope", "--no-progress"]) == 2
    assert "nope" in capsys.readouterr().err


@pytest.mark.slow
def test_full_reproduce_meets_every_float32_floor(tmp_path):
    assert reproduce.main(["--out", str(tmp_path), "--no-progress", "--transport", "inprocess"]) == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    assert len(list((tmp_path / "figures").glob("*.png"))) == len(reproduce.FIGURES)
    f32 = [f for f in doc["floors"] if f["kernels"] == "float32"]
    assert len(f32) == 15 and all(f["passed"] for f in f32), [f for f in f32 if not f["passed"]]
