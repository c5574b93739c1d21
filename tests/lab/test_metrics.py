"""Scenario metrics against hand-made traces with closed-form answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lab import metrics

T = np.arange(0.0, 20.0, 0.001)


def second_order_step(zeta: float, wn: float) -> np.ndarray:
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), underdamped, closed form."""
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    return 1 - np.exp(-zeta * wn * T) * np.sin(wd * T + phi) / math.sqrt(1 - zeta**2)


@pytest.mark.parametrize("zeta", [0.3, 0.5, 0.7])
def test_overshoot_matches_the_second_order_formula(zeta):
    start, target = np.array([0.0, 0.0, 0.0]), np.array([2.0, 4.0, -6.0])
    y = second_order_step(zeta, 2.0)
    pos = start + np.outer(y, target - start)
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert metrics.overshoot_pct(T, pos, start, target) == pytest.approx(expected, rel=1e-3)


def test_no_overshoot_for_a_first_order_response():
    y = 1 - np.exp(-T / 0.5)
    assert metrics.overshoot_pct(T, y[:, None] * 3.0, [0.0], [3.0]) == 0.0


def test_settling_time_of_a_first_order_response():
    tau = 0.8
    y = 1 - np.exp(-(T - 1.0).clip(0) / tau)  # step at t = 1 s
    st = metrics.settling_time(T, y[:, None], [0.0], [1.0], t_step=1.0, band=0.02)
    assert st == pytest.approx(-tau * math.log(0.02), abs=2e-3)


def test_settling_time_is_infinite_when_never_settled():
    y = np.sin(T)
    assert metrics.settling_time(T, y[:, None], [0.0], [1.0]) == math.inf


def test_final_error_and_max_deviation():
    pos = np.zeros((len(T), 3))
    pos[:, 2] = -6.0
    pos[12000, 0] = 0.03  # a 3 cm spike after the event at t = 10 s
    pos[5000, 1] = 0.5    # a larger one before it, which must not count
    assert metrics.final_error(pos, [0.0, 0.0, -6.0]) == 0.0
    assert metrics.max_deviation(T, pos, np.array([0.0, 0.0, -6.0]), t_from=10.0) == pytest.approx(0.03)
    assert metrics.max_deviation(T, pos, np.array([0.0, 0.0, -6.0]), t_from=0.0) == pytest.approx(0.5)


def test_rmse_of_a_sinusoid_is_amplitude_over_root_two():
    z = -3.0 + 0.04 * np.sin(2 * math.pi * 0.5 * T)
    assert metrics.rmse(T, z, -3.0, t_from=2.0) == pytest.approx(0.04 / math.sqrt(2), rel=1e-3)


def test_correlation_of_a_scaled_delayed_copy():
    rng = np.random.default_rng(1)
    truth = np.convolve(rng.standard_normal(len(T)), np.ones(200) / 200, mode="same")
    estimate = 0.8 * np.roll(truth, 5) + 0.01 * rng.standard_normal(len(T))
    assert 0.9 < metrics.correlation(estimate, truth) < 1.0
    assert metrics.correlation(-estimate, truth) < -0.9
    assert math.isnan(metrics.correlation(np.ones(10), np.arange(10.0)))


def test_recovery_time_after_a_disturbance():
    pitch = np.where((T > 3.0) & (T < 4.2), 0.02, 0.0)  # back to 0 at 4.2 s
    assert metrics.recovery_time(T, pitch, 0.0, t_from=3.6, tol=math.radians(0.5)) == pytest.approx(0.6, abs=2e-3)


def test_windows_past_the_end_are_an_error_not_a_silent_zero():
    with pytest.raises(ValueError, match="no samples"):
        metrics.rmse(T, T, 0.0, t_from=100.0)


def test_command_jitter_of_an_alternating_and_of_a_ramping_command():
    t = np.arange(1000) * 0.001
    alt = np.where(np.arange(1000) % 2 == 0, 1.0, -1.0)[:, None] * np.ones((1, 4)) * 3.0
    assert metrics.command_jitter(t, alt, 0.0) == pytest.approx(6.0)          # +-3 every tick: steps of 6
    ramp = (np.arange(1000) * 0.5)[:, None] * np.ones((1, 4))
    assert metrics.command_jitter(t, ramp, 0.5) == pytest.approx(0.5)         # a constant slope: its step
    assert metrics.command_jitter(t, np.ones((1000, 4)), 0.0) == 0.0


def test_saturated_fraction_counts_entries_at_either_limit_after_t_from():
    t = np.arange(10) * 0.1
    cmd = np.full((10, 4), 50.0)
    cmd[8:, 0] = 100.0        # two ticks of one rotor at the top
    cmd[9, 1] = 0.0           # one tick of another at the bottom
    assert metrics.saturated_fraction(t, cmd, 0.0, 100.0, 0.0) == pytest.approx(3 / 40)
    assert metrics.saturated_fraction(t, cmd, 0.0, 100.0, 0.85) == pytest.approx(2 / 4)
