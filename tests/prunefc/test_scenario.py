"""The bundled scenario files: every experiment of the paper is there and well formed; bad files are named errors."""
from __future__ import annotations

import math

import pytest

from prunefc.scenario import ScenarioError, list_scenarios, load_scenario

REQUIRED = ["attitude-step", "position-step", "deform-single-extend", "deform-single-fold",
            "deform-double-extend", "deform-double-fold", "deform-quad-fold", "trajectory-deform",
            "wind-1", "wind-2", "wind-3", "wind-4", "eso-disturbance", "pruning-force"]


def test_every_experiment_of_the_paper_has_a_scenario_in_the_papers_order():
    assert list_scenarios(include_missions=False) == REQUIRED
    # then the pruning task as a mission, which runs only through MAVLink
    assert list_scenarios() == REQUIRED + ["pruning-mission"]


@pytest.mark.parametrize("name", REQUIRED)
def test_scenario_is_consistent(name):
    s = load_scenario(name)
    assert s.name == name and s.figure.startswith("Fig")
    assert 0 < s.quick_duration_s <= s.duration_s
    assert all(0.0 <= e.t <= s.duration_s for e in s.events)
    assert any(e.kind == "position" and e.t == 0.0 for e in s.events), "every run starts with a position target"
    assert s.metrics.get("report"), "a scenario says which metrics it reports"
    for e in s.events:
        if e.kind == "deform":
            assert e.fold is None or abs(e.fold) <= math.radians(45)
            assert e.length is None or 0.15 <= e.length <= 0.25


def test_deform_scenarios_deform_at_ten_seconds_while_hovering_at_2_4_6():
    for name in REQUIRED:
        if name.startswith("deform-"):
            s = load_scenario(name)
            assert s.target == (2.0, 4.0, -6.0) and s.initial_hover
            assert [e.t for e in s.events if e.kind == "deform"] == [10.0]


def test_wind_conditions_follow_section_4_2():
    steady = {n: load_scenario(f"wind-{n}").wind_steady_ned for n in range(1, 5)}
    w20 = {n: load_scenario(f"wind-{n}").wind_w20 for n in range(1, 5)}
    assert steady == {1: (0, 0, 0), 2: (0, 0, 0), 3: (-2, 2, 0), 4: (-3, 3, 0)}
    assert w20[1] == 0.0 and w20[2] == w20[3] == w20[4] > 0.0


def test_pruning_contact_acts_from_3_0_to_3_6_s():
    (c,) = load_scenario("pruning-force").contacts
    assert (c.t_start, c.t_end) == (3.0, 3.6)


@pytest.mark.parametrize("body, message", [
    ('duration_s = 5.0\n[[events]]\nt = 1.0\ntype = "teleport"\n', "'type' must be one of"),
    ('duration_s = 5.0\n[[events]]\nt = 9.0\ntype = "position"\nposition_ned = [0, 0, -1]\n', "'t' = 9.0 is outside"),
    ('duration_s = 5.0\n[[events]]\nt = 1.0\ntype = "deform"\narms = [5]\nlength = 0.2\n', "arm numbers 1-4"),
    ('duration_s = 5.0\n[[events]]\nt = 1.0\ntype = "position"\nposition_ned = [0, 0]\n', "list of 3 finite numbers"),
    ('[[events]]\nt = 1.0\n', "missing 'duration_s'"),
    ('duration_s = 5.0\n[metrics]\nreport = ["speed_of_light"]\n', "unknown metrics"),
    ('duration_s = = 5\n', "not valid TOML"),
])
def test_bad_scenario_files_are_named_errors(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


# ------------------------------------------------------------------ missions
def test_the_mission_scenario_flies_the_shipped_pruning_mission():
    from prunefc.scenario import MISSION_DIR, MISSION_METRICS
    s = load_scenario("pruning-mission")
    assert s.is_mission and s.mission == str((MISSION_DIR / "pruning.waypoints").resolve())
    assert s.events == () and not s.initial_hover and s.quick_duration_s == s.duration_s
    assert set(s.metrics["report"]) <= set(MISSION_METRICS)
    assert not load_scenario("position-step").is_mission


MISSION_BODY = 'duration_s = 30.0\n'


def test_a_mission_is_found_next_to_the_scenario_first_then_among_the_bundled(tmp_path):
    (tmp_path / "mine.plan").write_text("{}")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "pruning.waypoints").write_text("QGC WPL 110\n")
    for value, want in (("mine.plan", tmp_path / "mine.plan"),
                        ("sub/pruning.waypoints", tmp_path / "sub" / "pruning.waypoints"),
                        (str(tmp_path / "mine.plan"), tmp_path / "mine.plan")):
        path = tmp_path / "s.toml"
        path.write_text(f'mission = "{value}"\n' + MISSION_BODY)
        assert load_scenario(path).mission == str(want.resolve())
    # a bare name that is not beside the file is a bundled mission
    path = tmp_path / "s.toml"
    path.write_text('mission = "pruning.plan"\n' + MISSION_BODY)
    assert load_scenario(path).mission.endswith("prunefc/missions/pruning.plan")


@pytest.mark.parametrize("body,message", [
    ('mission = "nope.waypoints"\n' + MISSION_BODY, "no such file"),
    ('mission = "pruning.toml"\n' + MISSION_BODY, "a mission file ends in"),
    ('mission = 3\n' + MISSION_BODY, "must be a file name"),
    ('mission = "pruning.waypoints"\n' + MISSION_BODY + '[[events]]\nt = 0.0\ntype = "position"\n'
     'position_ned = [0.0, 0.0, -1.0]\n', "no \\[\\[events\\]\\]"),
    ('mission = "pruning.waypoints"\n' + MISSION_BODY + '[initial]\nhover = true\n', "starts on the ground"),
    (MISSION_BODY + '[metrics]\nreport = ["mission_time_s"]\n', "unknown metrics"),
])
def test_bad_mission_scenarios_are_named_errors(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)
