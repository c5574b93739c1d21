"""The bundled scenario files: every experiment of the paper is there and well formed; bad files are named errors."""
from __future__ import annotations

import math

import pytest

from prunefc.scenario import ScenarioError, list_scenarios, load_scenario

REQUIRED = ["attitude-step", "position-step", "deform-single-extend", "deform-single-fold",
            "deform-double-extend", "deform-double-fold", "deform-quad-fold", "trajectory-deform",
            "wind-1", "wind-2", "wind-3", "wind-4", "eso-disturbance", "pruning-force"]


def test_every_experiment_of_the_paper_has_a_scenario_in_the_papers_order():
    assert list_scenarios() == REQUIRED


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
