"""Dryden turbulence: specification numbers, measured intensities, determinism, and the plant's use of it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from prunefc.airframe import load_airframe
from sim_bridge import dryden
from sim_bridge.plant import Plant

AF = load_airframe("paper")
DT = 0.001


def test_low_altitude_scales_and_intensities_mil_hdbk_1797():
    # h = 100 ft written out by hand: 0.177 + 0.000823 * 100 = 0.2593
    lengths, sigma = dryden.scales_and_intensities(100 * 0.3048, w20=10.0)
    l_u_ft = 100 / 0.2593**1.2
    np.testing.assert_allclose(lengths, np.array([l_u_ft, l_u_ft / 2, 50.0]) * 0.3048, rtol=1e-12)
    np.testing.assert_allclose(sigma, [1.0 / 0.2593**0.4, 1.0 / 0.2593**0.4, 1.0], rtol=1e-12)
    # below 10 ft the model is clamped to 10 ft
    low = dryden.scales_and_intensities(0.5, 10.0)
    at10 = dryden.scales_and_intensities(10 * 0.3048, 10.0)
    for a, b in zip(low, at10):
        np.testing.assert_allclose(a, b, rtol=1e-15)


def test_time_constants_follow_eq36_and_airspeed_is_clamped():
    lengths = np.array([100.0, 50.0, 20.0])
    t = dryden.time_constants(lengths, 5.0)
    np.testing.assert_allclose(t, [20.0, 2 * 50 / (math.sqrt(3) * 5), 2 * 20 / (math.sqrt(3) * 5)], rtol=1e-15)
    np.testing.assert_array_equal(dryden.time_constants(lengths, 0.0), dryden.time_constants(lengths, dryden.V_MIN))


def _measured_sigma(altitude_m, w20, n_real, seed):
    """RMS of each axis over n_real independent 600 s runs at 1 kHz (the mean is zero by construction)."""
    n = 600_000
    sq = np.zeros(3)
    for r in range(n_real):
        g = dryden.simulate(n, DT, altitude_m, w20, airspeed=w20, seed=seed + r)
        sq += np.einsum("ij,ij->j", g, g)
    return np.sqrt(sq / (n * n_real))


@pytest.mark.parametrize("altitude_m", [3.0, 15.0])
@pytest.mark.parametrize("w20", [4.0, 10.0])
def test_measured_intensities_within_10_percent(altitude_m, w20):
    lengths, sigma = dryden.scales_and_intensities(altitude_m, w20)
    t_max = dryden.time_constants(lengths, w20).max()
    # Relative standard error of an RMS estimate of a Gauss-Markov process with correlation
    # time T over a total time D is sqrt(T / (2 D)).  Simulate enough independent 600 s runs
    # that 10 % is at least 4 standard errors (a false failure is then a < 1e-4 event).
    n_real = math.ceil(800.0 * t_max / 600.0)
    stderr = math.sqrt(t_max / (2 * 600.0 * n_real))
    assert 4 * stderr <= 0.1
    measured = _measured_sigma(altitude_m, w20, n_real, seed=int(altitude_m * 100 + w20))
    np.testing.assert_allclose(measured, sigma, rtol=0.10)


def test_correlation_time_is_the_specified_one():
    lengths, _ = dryden.scales_and_intensities(3.0, 10.0)
    tc = dryden.time_constants(lengths, 10.0)
    g = dryden.simulate(600_000, DT, 3.0, 10.0, 10.0, seed=4)
    w = g[:, 2]
    lag = round(tc[2] / DT)
    rho = np.mean(w[:-lag] * w[lag:]) / np.mean(w * w)
    # exp(-1) at one time constant; ~3400 correlation times give a standard error ~ 0.02
    assert rho == pytest.approx(math.exp(-1), abs=0.06)


def test_same_seed_same_gusts_zero_intensity_zero():
    a = dryden.simulate(5000, DT, 5.0, 6.0, 6.0, seed=9)
    b = dryden.simulate(5000, DT, 5.0, 6.0, 6.0, seed=9)
    c = dryden.simulate(5000, DT, 5.0, 6.0, 6.0, seed=10)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.1
    np.testing.assert_array_equal(dryden.simulate(5000, DT, 5.0, 0.0, 6.0, seed=9), 0.0)


def test_normal_stream_blocks_do_not_change_the_sequence():
    s = dryden.NormalStream(3, block=7)
    rows = np.array([s.next() for _ in range(50)])
    ref = np.random.Generator(np.random.PCG64(3)).standard_normal((50, 3))
    np.testing.assert_array_equal(rows, ref)


def _plant_gusts(backend, seed, steady, w20, steps):
    plant = Plant(AF, dt=DT, seed=seed, backend=backend)
    plant.set_wind(steady_ned=steady, w20=w20)
    plant.reset()        # resting on the ground: altitude clamp and airspeed = |steady| are constant
    out = [plant.turbulence_ned]
    for _ in range(steps - 1):
        plant.step([0.0] * 4, [0.2] * 4, [0.0] * 4)
        out.append(plant.turbulence_ned)
    return np.array(out)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_plant_gusts_are_the_specified_process(backend):
    steady = (3.0, 4.0, 0.0)
    got = _plant_gusts(backend, 21, steady, 6.0, 1500)
    uvw = dryden.simulate(1500, DT, 0.0, 6.0, airspeed=5.0, seed=21)
    # u along the mean wind (0.6, 0.8), v to its right (-0.8, 0.6), w down
    expect = uvw @ dryden.axes(steady).T
    np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(dryden.axes(steady)[:, 0], [0.6, 0.8, 0.0])
    np.testing.assert_allclose(dryden.axes(steady)[:, 1], [-0.8, 0.6, 0.0])


def test_plant_same_seed_same_gusts_and_w20_zero_is_exactly_zero():
    a = _plant_gusts("c", 5, (2.0, 0.0, 0.0), 8.0, 300)
    b = _plant_gusts("c", 5, (2.0, 0.0, 0.0), 8.0, 300)
    c = _plant_gusts("c", 6, (2.0, 0.0, 0.0), 8.0, 300)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.01
    np.testing.assert_array_equal(_plant_gusts("c", 5, (2.0, 0.0, 0.0), 0.0, 300), 0.0)


def test_changing_the_wind_rescales_gusts_without_restarting_them():
    plant = Plant(AF, dt=DT, seed=2, backend="c")
    plant.set_wind((5.0, 0.0, 0.0), 4.0)
    for _ in range(50):
        plant.step([0.0] * 4, [0.2] * 4, [0.0] * 4)
    before = plant.turbulence_ned
    plant.set_wind((5.0, 0.0, 0.0), 8.0)
    np.testing.assert_allclose(plant.turbulence_ned, 2.0 * before, rtol=1e-12)
