"""The C backend computes what the float64 Python reference computes."""
from __future__ import annotations

import numpy as np
import pytest

from prunefc.airframe import load_airframe
from prunefc.geometry import rotor_positions
from prunefc.massprops import mass_properties
from sim_bridge.plant import Plant

AF = load_airframe("paper")


def _pair(**kw):
    return Plant(AF, backend="python", **kw), Plant(AF, backend="c", **kw)


def _rel(a, b, floor):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.maximum(np.abs(b), floor)))


def test_c_mass_properties_equal_the_reference():
    engine = Plant(AF, backend="c")._engine
    rng = np.random.default_rng(2)
    for _ in range(200):
        l = rng.uniform(0.15, 0.25, 4)
        d = rng.uniform(-np.pi / 4, np.pi / 4, 4)
        m, cog, inertia, pos = engine.configuration(l, d)
        m2, cog2, inertia2 = mass_properties(AF, l, d)
        assert m == pytest.approx(m2, rel=1e-15)
        np.testing.assert_allclose(cog, cog2, rtol=0, atol=1e-15)
        np.testing.assert_allclose(inertia, inertia2, rtol=0, atol=1e-12 * inertia2[2, 2])
        np.testing.assert_allclose(pos, rotor_positions(l, d), rtol=0, atol=1e-15)


def test_backends_agree_over_seconds_with_arms_moving_wind_gusts_and_contact():
    py, c = _pair(seed=7)
    rng = np.random.default_rng(8)
    for p in (py, c):
        p.reset(position_ned=(0.0, 0.0, -6.0), on_ground=False)
        p.set_wind(steady_ned=(-3.0, 3.0, 0.0), w20=6.0)
        p.add_contact(0.8, 1.6, (25.0, -5.0, 10.0), (0.7, 0.05, -0.1))
    hover = AF.hover_speed
    worst = 0.0
    for k in range(3000):
        if k % 400 == 0:
            lengths = rng.uniform(0.15, 0.25, 4)
            folds = rng.uniform(-0.7, 0.7, 4)
        n = hover * (1.0 + 0.03 * np.sin(0.004 * k + np.arange(4)))
        py.step(n, lengths, folds)
        c.step(n, lengths, folds)
        if k % 100 == 99:
            worst = max(worst, _rel(c.state, py.state, 1e-3))
    assert np.linalg.norm(py.position_ned - (0, 0, -6)) > 1.0     # it really went somewhere
    assert worst < 1e-9
    for name in ("accel_body", "wind_ned", "arm_lengths", "fold_angles", "euler"):
        assert _rel(getattr(c, name), getattr(py, name), 1e-3) < 1e-9, name
    for a, b in zip(c.disturbance(), py.disturbance()):
        assert _rel(a, b, 1e-3) < 1e-9
    assert c.time_usec == py.time_usec == 3_000_000


def test_backends_agree_on_landing_and_lift_off():
    py, c = _pair(seed=1)
    for p in (py, c):
        p.reset(position_ned=(0.0, 0.0, -0.5), on_ground=False, rotor_speeds=[900.0] * 4)
    trace = {id(p): [] for p in (py, c)}
    for k in range(1500):
        cmd = [900.0] * 4 if k < 700 else [1.08 * AF.hover_speed] * 4
        for p in (py, c):
            p.step(cmd, [0.2] * 4, [0.0] * 4)
            trace[id(p)].append(p.on_ground)
    assert trace[id(py)] == trace[id(c)]
    assert any(trace[id(c)]) and not trace[id(c)][-1]
    assert _rel(c.state, py.state, 1e-3) < 1e-9
