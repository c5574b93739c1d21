"""Mission scenarios (``mission = FILE``): flown only through MAVLink, refused in process, scored item by item.

Oracles: hand-made trajectories and telemetry with known reach times, positions and armed flags for the
metric wiring; the shipped mission's own numbers (the branch 2 m north and 1 m east at 3 m) for the points;
and, under -m slow, the real firmware and sim processes flying the shipped pruning mission.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from lab import reproduce, runner, runner_mavlink, scenario_cli
from prunefc.airframe import load_airframe
from prunefc.scenario import load_scenario

AF = load_airframe("paper")


def _mavlink_ready() -> bool:
    try:
        import gcs.client  # noqa: F401
        import sim_bridge.hil  # noqa: F401
        import firmware_py.app  # noqa: F401
    except ImportError:                       # pragma: no cover
        return False
    return True


needs_mavlink = pytest.mark.skipif(not _mavlink_ready(), reason="sim / firmware / gcs not importable")


def test_a_mission_scenario_is_refused_in_process_naming_the_reason():
    with pytest.raises(runner.MissionScenarioError, match="only through MAVLink"):
        runner.run_scenario("pruning-mission", transport="inprocess")
    with pytest.raises(ValueError, match="no in-process twin"):
        runner_mavlink.inprocess_equivalent(load_scenario("pruning-mission"), AF, "adrc", "float32", 1.0)


def test_scenario_cli_inprocess_refuses_a_mission_with_exit_2(capsys):
    assert scenario_cli.main(["pruning-mission", "--inprocess"]) == 2
    err = capsys.readouterr().err
    assert "flies a mission" in err and "Traceback" not in err


def test_reproduce_inprocess_refuses_a_named_mission_and_leaves_it_out_of_all(tmp_path, capsys):
    assert reproduce.main(["--out", str(tmp_path), "--scenarios", "pruning-mission", "--transport", "inprocess",
                           "--no-progress"]) == 2
    assert "only through MAVLink" in capsys.readouterr().err
    # among every scenario (no --scenarios) it is left out with a note, not flown as something else
    results, notes = reproduce.run_all(["pruning-mission"], ["adrc"], fixed=True, quick=True,
                                       transport="inprocess", progress=False, with_truth=True)
    assert results == {} and any("pruning-mission: not run" in n for n in notes)


def test_the_mission_plan_uploads_arms_and_starts_at_the_first_hold():
    plan = runner_mavlink.command_plan(load_scenario("pruning-mission"), AF)
    assert [t for t, _ in plan] == [runner_mavlink.FIRST_COMMAND_T]
    assert [kind for _, kind, _ in plan[0][1]] == ["mission_upload", "arm", "mission_start"]


def test_the_shipped_missions_points_in_the_plants_frame():
    scn = load_scenario("pruning-mission")
    from gcs.plan import read_mission
    pts = runner_mavlink.mission_points(scn, read_mission(scn.mission))
    assert pts[0] is None and pts[2] is None and pts[4] is None and pts[6] is None   # takeoff/land here, deforms
    for k in (1, 3):
        assert pts[k] == pytest.approx((2.0, 1.0, -3.0), abs=0.01)                   # the branch, 3 m up
    assert pts[5] == pytest.approx((0.0, 0.0, -3.0), abs=1e-6)                       # back over home


def _flight(n: int = 3000):
    """A hand-made mission flight of the shipped mission: each item 'reached' at a known tick."""
    scn = load_scenario("pruning-mission")
    t = np.arange(n) * 0.001
    pos = np.zeros((n, 3))
    pos[:, :] = (0.0, 0.0, -3.0)
    pos[1000:1200] = (2.0, 1.1, -3.0)             # 10 cm east of the branch when item 1 is reported
    pos[1200:1500] = (2.0, 1.0, -3.0)             # on it for the loiter
    pos[2500:] = (0.03, 0.04, 0.0)                # landed 5 cm from home
    vel = np.zeros((n, 3))
    armed = np.ones(n, dtype=bool)
    armed[0] = False
    armed[2600:] = False                          # disarmed at 2.6 s
    traj = SimpleNamespace(time=t, position=pos, velocity=vel, armed=armed)
    reached = [(500, 0), (1100, 1), (1150, 2), (1400, 3), (1450, 4), (1800, 5), (1900, 6)]
    telemetry = {"reached": reached, "landed_state": [2, 1], "heartbeat_armed": [False]}
    return scn, traj, telemetry


def test_mission_metrics_on_a_hand_made_flight():
    scn, traj, telemetry = _flight()
    traj.mission = runner_mavlink.mission_record(scn, traj, telemetry)
    rows = traj.mission["items"]
    assert [r["reached_t_s"] for r in rows] == [0.5, 1.1, 1.15, 1.4, 1.45, 1.8, 1.9]
    assert rows[1]["error_m"] == pytest.approx(0.1, abs=0.01)
    assert rows[3]["error_m"] == pytest.approx(0.0, abs=0.01)
    assert rows[5]["error_m"] == pytest.approx(0.0, abs=1e-9)     # over home at 3 m at 1.8 s
    m = runner_mavlink.mission_metrics(traj)
    assert m["mission_items"] == 7 and m["mission_items_reached"] == 7
    assert m["mission_time_s"] == pytest.approx(2.6 - runner_mavlink.FIRST_COMMAND_T)
    assert m["mission_wp_err_max_m"] == pytest.approx(rows[1]["error_m"])
    assert m["mission_land_err_m"] == pytest.approx(0.05)
    assert m["mission_landed"] == 1.0 and m["mission_disarmed"] == 1.0


def test_mission_metrics_count_only_items_reached_in_order_and_see_an_unfinished_flight():
    scn, traj, telemetry = _flight()
    telemetry["reached"] = [(500, 0), (1100, 1), (1400, 3)]      # item 2 never reported
    traj.armed[:] = True                                        # never disarmed
    telemetry["heartbeat_armed"] = [True]
    traj.position[2500:] = (0.0, 0.0, -1.0)                     # still in the air
    traj.mission = runner_mavlink.mission_record(scn, traj, telemetry)
    m = runner_mavlink.mission_metrics(traj)
    assert m["mission_items_reached"] == 2
    assert m["mission_time_s"] is None
    assert m["mission_landed"] == 0.0 and m["mission_disarmed"] == 0.0
    assert runner_mavlink.mission_metrics(SimpleNamespace(mission=None)) == {}


def test_the_mission_figure_and_report_table_from_a_hand_made_flight(tmp_path):
    from lab import figures
    scn, traj, telemetry = _flight()
    n = len(traj.time)
    traj.fold_angles = np.zeros((n, 4))
    traj.fold_angles[1150:1450, 0] = math.radians(30.0)
    rec = runner_mavlink.mission_record(scn, traj, telemetry)
    result = runner.RunResult("pruning-mission", "adrc", "float32", "mavlink", n * 1e-3, 1.0, n, 0, {},
                              trajectory=traj, mission=rec)
    png = figures.fig_mission([result], scn, tmp_path / "m.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = reproduce._mission_lines({("pruning-mission", "adrc", "float32"): result})
    assert sum(1 for line in lines if line.startswith("| ") and line[2].isdigit()) == 7
    assert result.to_json()["mission"]["items"][1]["reached_t_s"] == 1.1


@pytest.mark.slow
@needs_mavlink
def test_the_pruning_mission_scenario_flies_through_the_processes(tmp_path):
    """The shipped mission through the real processes: every item, the fold, the landing and the disarm."""
    import json
    out = tmp_path / "m.json"
    assert scenario_cli.main(["pruning-mission", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    m = doc["metrics"]
    assert doc["transport"] == "mavlink" and m["mission_items_reached"] == 7
    assert m["mission_landed"] == 1.0 and m["mission_disarmed"] == 1.0
    assert 0.0 < m["mission_time_s"] < load_scenario("pruning-mission").duration_s
    times = [it["reached_t_s"] for it in doc["mission"]["items"]]
    assert times == sorted(times)
    # reported reached within the acceptance radius (0.3 m, by the estimate) plus the estimate's few cm
    assert m["mission_wp_err_max_m"] < 0.4
    assert m["mission_land_err_m"] < 0.25


def test_a_malformed_mission_file_is_the_scenarios_error_before_any_process_starts(tmp_path, capsys):
    (tmp_path / "bad.plan").write_text('{"fileType": "Plan", "version": 1, "mission": {"version": 2, '
                                       '"plannedHomePosition": [47.4, 8.5, 488], "items": [{"type": "ComplexItem", '
                                       '"complexItemType": "survey"}]}}')
    scn = tmp_path / "s.toml"
    scn.write_text('mission = "bad.plan"\nduration_s = 5.0\n')
    assert scenario_cli.main([str(scn)]) == 2
    err = capsys.readouterr().err
    assert "its mission cannot be read" in err and "ComplexItem (survey)" in err
