"""The airframe file: Table 2's totals, and clear errors for bad files."""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from prunefc.airframe import AIRFRAME_DIR, AirframeError, load_airframe
from prunefc.massprops import mass_properties

PAPER = (AIRFRAME_DIR / "paper.toml").read_text()


def test_paper_nominal_mass_and_inertia_match_table_2():
    af = load_airframe("paper")
    m, cog, inertia = mass_properties(af, [0.2] * 4, [0.0] * 4)
    assert m == pytest.approx(37.06, abs=1e-12)
    assert af.total_mass == pytest.approx(37.06, abs=1e-12)
    np.testing.assert_allclose(cog, 0.0, atol=1e-15)
    np.testing.assert_allclose(inertia, np.diag([16.38, 16.38, 30.65]), rtol=0, atol=1e-12)


def test_paper_hover_speed_carries_the_weight():
    af = load_airframe("paper")
    # numbers of model-notes: ~90 N per rotor, ~1195 rad/s
    assert 4 * af.kf * af.hover_speed**2 == pytest.approx(37.06 * 9.76, rel=1e-12)
    assert af.hover_speed == pytest.approx(1195, abs=2)
    assert af.hover_speed < af.speed_max


def test_load_by_path_equals_load_by_name(tmp_path: Path):
    p = tmp_path / "copy.toml"
    p.write_text(PAPER)
    a, b = load_airframe(p), load_airframe("paper")
    assert dataclasses.replace(a, source=b.source) == b
    assert load_airframe(str(p)).source == str(p)


def test_unknown_name_lists_known_airframes():
    with pytest.raises(AirframeError, match="unknown airframe 'nosuch'.*paper"):
        load_airframe("nosuch")


def _bad(tmp_path: Path, text: str) -> str:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(AirframeError) as info:
        load_airframe(p)
    msg = str(info.value)
    assert str(p) in msg, f"error does not name the file: {msg}"
    return msg


def test_missing_key_names_key_and_file(tmp_path):
    text = re.sub(r"^kf = .*$", "", PAPER, flags=re.M)
    msg = _bad(tmp_path, text)
    assert "[rotor] kf" in msg and "missing" in msg


def test_missing_section_names_section(tmp_path):
    text = PAPER.replace("[drag]", "[dragg]")
    assert "[drag]" in _bad(tmp_path, text)


def test_out_of_range_value_names_key(tmp_path):
    text = re.sub(r"^rho = .*$", "rho = -1.0", PAPER, flags=re.M)
    msg = _bad(tmp_path, text)
    assert "[environment] rho" in msg and "outside" in msg


def test_wrong_type_names_key(tmp_path):
    text = re.sub(r"^km = .*$", 'km = "small"', PAPER, flags=re.M)
    msg = _bad(tmp_path, text)
    assert "[rotor] km" in msg and "number" in msg


def test_wrong_vector_length_names_key(tmp_path):
    text = PAPER.replace("nominal_inertia = [16.38, 16.38, 30.65]", "nominal_inertia = [16.38, 16.38]")
    assert "[body] nominal_inertia" in _bad(tmp_path, text)


def test_not_toml_is_a_clear_error(tmp_path):
    msg = _bad(tmp_path, PAPER + "\nthis is = = not toml\n")
    assert "not valid TOML" in msg


def test_inconsistent_ranges_are_refused(tmp_path):
    text = re.sub(r"^length_min = .*$", "length_min = 0.22", PAPER, flags=re.M)
    assert "length_nominal" in _bad(tmp_path, text)
    text = re.sub(r"^speed_max = .*$", "speed_max = 1000.0", PAPER, flags=re.M)
    assert "cannot lift" in _bad(tmp_path, text)


def test_error_is_a_value_error_not_a_deep_traceback(tmp_path):
    p = tmp_path / "missing.toml"
    with pytest.raises(ValueError, match="no such airframe file"):
        load_airframe(p)


def test_nominal_inertia_too_small_for_the_arms_is_refused_at_load(tmp_path):
    text = PAPER.replace("nominal_inertia = [16.38, 16.38, 30.65]", "nominal_inertia = [0.05, 0.05, 0.05]")
    msg = _bad(tmp_path, text)
    assert "[body] nominal_inertia" in msg


def test_a_directory_named_like_an_airframe_does_not_shadow_it(tmp_path, monkeypatch):
    (tmp_path / "paper").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_airframe("paper").source.endswith("paper.toml")
