"""The plant's physics against closed forms and invariants (C backend; see test_plant_backends for parity)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from prunefc.airframe import load_airframe
from prunefc.geometry import SPIN_SIGN, wrench_map_for
from prunefc.massprops import mass_properties
from sim_bridge.plant import Plant, quaternion_from_euler, rotation_matrix

AF = load_airframe("paper")
NO_DRAG = dataclasses.replace(AF, drag_cd=0.0)
NOMINAL_L = [0.2] * 4
ZERO4 = [0.0] * 4

BACKENDS = ["c", "python"]


def _plant(af=AF, backend="c", **kw) -> Plant:
    return Plant(af, backend=backend, **kw)


def _run(plant, steps, rotor, lengths=NOMINAL_L, folds=ZERO4):
    for _ in range(steps):
        plant.step(rotor, lengths, folds)


# ---------------------------------------------------------------- equilibrium, free fall, rotation
@pytest.mark.parametrize("backend", ["c", pytest.param("python", marks=pytest.mark.slow)])
def test_hover_equilibrium_for_10_s(backend):
    plant = _plant(backend=backend)
    plant.reset(position_ned=(1.0, -2.0, -10.0), on_ground=False)
    n = [AF.hover_speed] * 4
    _run(plant, 10_000, n)
    assert plant.time_usec == 10_000_000
    drift = np.linalg.norm(plant.position_ned - [1.0, -2.0, -10.0])
    assert drift < 1e-6
    np.testing.assert_allclose(plant.euler, 0.0, atol=1e-9)
    np.testing.assert_allclose(plant.accel_body, [0, 0, -AF.g], atol=1e-9)
    assert not plant.on_ground


@pytest.mark.parametrize("backend", BACKENDS)
def test_free_fall_is_g_t2_over_2(backend):
    plant = _plant(NO_DRAG, backend)
    plant.reset(position_ned=(0, 0, -500.0), on_ground=False, rotor_speeds=ZERO4)
    steps = 3000 if backend == "c" else 500
    _run(plant, steps, ZERO4)
    t = plant.time_s
    assert plant.position_ned[2] == pytest.approx(-500.0 + AF.g * t * t / 2, rel=1e-12)
    assert plant.velocity_ned[2] == pytest.approx(AF.g * t, rel=1e-12)
    np.testing.assert_allclose(plant.accel_body, 0.0, atol=1e-12)    # an IMU in free fall reads zero


def test_free_fall_with_drag_follows_the_tanh_law():
    plant = _plant(AF)
    plant.reset(position_ned=(0, 0, -5000.0), on_ground=False, rotor_speeds=ZERO4)
    _run(plant, 20_000, ZERO4)
    t = plant.time_s
    vt = math.sqrt(2 * AF.total_mass * AF.g / (AF.drag_cd * AF.rho * AF.drag_area))
    assert plant.velocity_ned[2] == pytest.approx(vt * math.tanh(AF.g * t / vt), rel=1e-9)
    fallen = vt * vt / AF.g * math.log(math.cosh(AF.g * t / vt))
    assert plant.position_ned[2] + 5000.0 == pytest.approx(fallen, rel=1e-9)


def _momentum_and_energy(plant):
    _, _, inertia = plant.mass_properties()
    w = plant.omega_body
    h_ned = rotation_matrix(plant.quaternion) @ inertia @ w
    return h_ned, 0.5 * w @ inertia @ w


def test_torque_free_tumbling_conserves_momentum_and_energy():
    # nominal arms (CoG at the origin), rotors off, falling freely: no external moment
    plant = _plant(NO_DRAG)
    plant.reset(position_ned=(0, 0, -1e4), on_ground=False, rotor_speeds=ZERO4, omega_body=(1.5, -0.7, 2.0),
                quaternion=quaternion_from_euler(0.3, -0.2, 1.0))
    h0, e0 = _momentum_and_energy(plant)
    _run(plant, 10_000, ZERO4)
    h1, e1 = _momentum_and_energy(plant)
    # RK4 at 1 kHz with |omega| ~ 2.6 rad/s: local error ~ (omega dt)^5 / 120, far below 1e-9
    assert np.linalg.norm(h1 - h0) <= 1e-9 * np.linalg.norm(h0)
    assert abs(e1 - e0) <= 1e-9 * e0
    assert np.linalg.norm(plant.omega_body - (1.5, -0.7, 2.0)) > 0.1   # it really tumbled


def test_angular_momentum_conserved_while_arms_telescope_and_fold_symmetrically():
    # the dI/dt omega term: with it, the earth-frame angular momentum stays constant
    # while the inertia changes (energy does not: the servos do work)
    plant = _plant(NO_DRAG)
    plant.reset(position_ned=(0, 0, -1e4), on_ground=False, rotor_speeds=ZERO4, omega_body=(0.8, 0.3, 1.2))
    h0, e0 = _momentum_and_energy(plant)
    for k in range(3500):
        target = AF.arm_length_max if (k // 1000) % 2 == 0 else AF.arm_length_min
        plant.step(ZERO4, [target] * 4, [0.4] * 4)
    h1, e1 = _momentum_and_energy(plant)
    assert abs(plant.arm_lengths[0] - 0.2) > 0.01
    assert np.linalg.norm(h1 - h0) <= 1e-8 * np.linalg.norm(h0)
    assert abs(e1 - e0) > 1e-4 * e0


# ---------------------------------------------------------------- wrench map (finite difference)
def _finite_difference_wrench(backend, lengths, folds, n, dt=1e-4):
    """(thrust, moment) that the dynamics actually produce over one short step from rest, level."""
    plant = Plant(NO_DRAG, dt=dt, backend=backend)
    plant.reset(position_ned=(0, 0, -10), on_ground=False, rotor_speeds=n, arm_lengths=lengths, fold_angles=folds)
    plant.step(n, lengths, folds)
    m, _, inertia = mass_properties(NO_DRAG, lengths, folds)
    acc = plant.velocity_ned / dt
    thrust = m * (NO_DRAG.g - acc[2])
    moment = inertia @ plant.omega_body / dt
    return thrust, moment, acc


@pytest.mark.parametrize("backend", BACKENDS)
def test_plant_wrench_equals_wrench_map_at_random_deformations(backend):
    rng = np.random.default_rng(3)
    for _ in range(6):
        lengths = rng.uniform(0.15, 0.25, 4)
        folds = rng.uniform(-0.7, 0.7, 4)
        n = AF.hover_speed * rng.uniform(0.7, 1.3, 4)
        t_on, m_on, acc = _finite_difference_wrench(backend, lengths, folds, n)
        t_off, m_off, _ = _finite_difference_wrench(backend, lengths, folds, np.zeros(4))  # gravity moment only
        expect = wrench_map_for(AF, lengths, folds) @ (n * n)
        got = np.array([t_on - t_off, *(m_on - m_off)])
        assert abs(acc[0]) < 1e-6 and abs(acc[1]) < 1e-6
        # O(dt^2) finite-difference error, well below 1e-6 of each row's scale
        scale = np.array([expect[0], expect[0] * 0.25, expect[0] * 0.25, AF.km * np.sum(n * n)])
        np.testing.assert_array_less(np.abs(got - expect), 1e-6 * scale)


def test_gyroscopic_moment_has_the_physical_sign():
    # rolling at p with net rotor angular momentum h along z_B: dq/dt = p h_z / I_yy (M = -omega x h)
    plant = Plant(NO_DRAG, dt=1e-4, backend="c")
    a, b = 1100.0, 1300.0
    n = [a, b, a, b]           # pairs equal: no roll/pitch moment from thrust
    p = 0.5
    plant.reset(position_ned=(0, 0, -10), on_ground=False, rotor_speeds=n, omega_body=(p, 0, 0))
    plant.step(n, NOMINAL_L, ZERO4)
    h_z = AF.jp * np.sum(SPIN_SIGN * np.array(n))
    _, _, inertia = mass_properties(AF, NOMINAL_L, ZERO4)
    q_dot = plant.omega_body[1] / 1e-4
    assert h_z > 0
    assert q_dot == pytest.approx(p * h_z / inertia[1, 1], rel=1e-3)


def test_cog_offset_gives_the_gravitational_moment():
    lengths = [0.25, 0.2, 0.2, 0.2]
    plant = _plant()
    plant.reset(position_ned=(0, 0, -10), on_ground=False, arm_lengths=lengths)
    m, cog, _ = mass_properties(AF, lengths, ZERO4)
    force, moment = plant.disturbance()
    np.testing.assert_allclose(moment, np.cross(cog, [0, 0, m * AF.g]), rtol=1e-12)
    np.testing.assert_allclose(force, 0.0, atol=1e-12)


# ---------------------------------------------------------------- actuators
def test_motor_lag_is_first_order_and_clamped():
    plant = _plant()
    plant.reset(position_ned=(0, 0, -100), on_ground=False, rotor_speeds=[1000.0] * 4)
    cmd = [1200.0, 800.0, 5000.0, -50.0]      # the last two beyond speed_max and speed_min
    _run(plant, 90, cmd)
    t, tau = plant.time_s, AF.motor_time_constant
    target = np.clip(cmd, AF.speed_min, AF.speed_max)
    expect = target + (1000.0 - target) * math.exp(-t / tau)
    # RK4's local error on this linear ODE is (dt/tau)^5/120 ~ 3e-10 per step -> ~3e-8 after 90 steps
    np.testing.assert_allclose(plant.rotor_speeds, expect, rtol=1e-7)
    # and exactly RK4's amplification factor for dx/dt = -x/tau
    h = plant.dt / tau
    amp = 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24
    np.testing.assert_allclose(plant.rotor_speeds, target + (1000.0 - target) * amp**90, rtol=1e-12)


def test_arm_servos_are_rate_limited_and_clamped():
    plant = _plant()
    plant.reset(position_ned=(0, 0, -100), on_ground=False)
    lengths = [0.3, 0.1, 0.21, 0.2]          # beyond both ends, a small move, none
    folds = [math.radians(80), math.radians(-10), 0.0, math.radians(-60)]
    _run(plant, 500, [AF.hover_speed] * 4, lengths, folds)
    rl, rf = AF.arm_length_rate * 0.5, AF.arm_fold_rate * 0.5    # reach in 0.5 s
    np.testing.assert_allclose(plant.arm_lengths, [0.2 + rl, 0.2 - rl, 0.21, 0.2], atol=1e-12)
    np.testing.assert_allclose(plant.fold_angles, [rf, -math.radians(10), 0.0, -rf], atol=1e-12)
    _run(plant, 3000, [AF.hover_speed] * 4, lengths, folds)
    np.testing.assert_allclose(plant.arm_lengths, [0.25, 0.15, 0.21, 0.2], atol=1e-12)
    np.testing.assert_allclose(plant.fold_angles, [math.pi / 4, -math.radians(10), 0.0, -math.pi / 4], atol=1e-12)


def test_non_finite_command_is_refused_and_state_unchanged():
    for backend in BACKENDS:
        plant = _plant(backend=backend)
        before = plant.state
        with pytest.raises(ValueError):
            plant.step([float("nan")] * 4, NOMINAL_L, ZERO4)
        np.testing.assert_array_equal(plant.state, before)


# ---------------------------------------------------------------- wind
def _eq18_extra_lift(n, wind_body):
    """Eq. 18 written out: ||T_i + F_wi|| = 2 pi rho r^2 ||V_t|| ||V_wind + V_t||, V_t along +z_B."""
    disk = 2 * math.pi * AF.rho * AF.rotor_radius**2
    vt = math.sqrt(AF.kf * n * n / disk)
    return disk * vt * np.linalg.norm(np.asarray(wind_body) + [0, 0, vt]) - AF.kf * n * n


def test_crosswind_raises_rotor_thrust_as_eq18_says():
    plant = _plant()
    plant.reset(position_ned=(0, 0, -10), on_ground=False)
    hover = AF.hover_speed
    plant.set_wind(steady_ned=(3.0, 3.0, 0.0), w20=0.0)
    force, moment = plant.disturbance()
    extra = _eq18_extra_lift(hover, [3.0, 3.0, 0.0])
    assert extra > 0.1 * AF.kf * hover**2          # tens of percent (model-notes erratum 6)
    drag = 0.5 * AF.drag_cd * AF.rho * AF.drag_area * np.array([3.0, 3.0, 0.0]) * math.hypot(3.0, 3.0)
    np.testing.assert_allclose(force, [drag[0], drag[1], -4 * extra], rtol=1e-12)
    np.testing.assert_allclose(moment, 0.0, atol=1e-9)          # symmetric: extra lifts cancel
    # and the vehicle really accelerates upward by that much
    before = plant.velocity_ned[2]
    plant.step([hover] * 4, NOMINAL_L, ZERO4)
    assert (plant.velocity_ned[2] - before) / plant.dt == pytest.approx(-4 * extra / AF.total_mass, rel=1e-3)


def _eq1(phi, th, psi):
    """E_R_B of eq. 1, typed from the paper."""
    c, s = math.cos, math.sin
    return np.array([
        [c(th) * c(psi), s(phi) * s(th) * c(psi) - c(phi) * s(psi), c(phi) * s(th) * c(psi) + s(phi) * s(psi)],
        [c(th) * s(psi), s(phi) * s(th) * s(psi) + c(phi) * c(psi), c(phi) * s(th) * s(psi) - s(phi) * c(psi)],
        [-s(th), s(phi) * c(th), c(phi) * c(th)]])


def test_rotor_wind_sees_the_wind_in_body_axes_when_tilted():
    angles = (0.35, -0.2, 0.8)
    wind = np.array([1.0, 4.0, 0.5])
    plant = _plant(NO_DRAG)
    plant.reset(position_ned=(0, 0, -10), on_ground=False, quaternion=quaternion_from_euler(*angles))
    plant.set_wind(steady_ned=wind)
    force, _ = plant.disturbance()
    r_eb = _eq1(*angles)
    extra = _eq18_extra_lift(AF.hover_speed, r_eb.T @ wind)
    np.testing.assert_allclose(force, r_eb @ [0.0, 0.0, -4 * extra], rtol=1e-12, atol=1e-12)
    # tilting into the wind changes the through-flow, so the extra lift differs from level flight
    assert abs(extra - _eq18_extra_lift(AF.hover_speed, wind)) > 1.0


def test_no_wind_no_rotor_wind_force():
    plant = _plant()
    plant.reset(position_ned=(0, 0, -10), on_ground=False)
    force, moment = plant.disturbance()
    np.testing.assert_array_equal(force, 0.0)
    assert np.abs(moment).max() < 1e-12


def test_rotor_wind_extra_lift_acts_at_the_rotor_points():
    # one arm longer: the (equal) extra lifts make a moment L_i x F like the wrench map's
    lengths = [0.25, 0.2, 0.2, 0.2]
    plant = _plant()
    plant.reset(position_ned=(0, 0, -10), on_ground=False, arm_lengths=lengths)
    m, cog, _ = mass_properties(AF, lengths, ZERO4)
    plant.set_wind(steady_ned=(0.0, 4.0, 0.0))
    _, moment = plant.disturbance()
    extra = _eq18_extra_lift(AF.hover_speed, [0.0, 4.0, 0.0])
    expect = wrench_map_for(AF, lengths, ZERO4) @ np.full(4, extra / AF.kf)
    np.testing.assert_allclose(moment - np.cross(cog, [0, 0, m * AF.g]), expect[1:], rtol=1e-9, atol=1e-12)


def test_contact_force_and_moment_act_only_in_their_window():
    plant = _plant(NO_DRAG)
    plant.reset(position_ned=(0, 0, -10), on_ground=False)
    f, r = np.array([30.0, -10.0, 5.0]), np.array([0.9, 0.1, -0.2])
    plant.add_contact(0.010, 0.020, f, r)
    hover = [AF.hover_speed] * 4
    _run(plant, 10, hover)
    force, moment = plant.disturbance()                 # t = 10 ms: active
    r_eb = rotation_matrix(plant.quaternion)
    np.testing.assert_allclose(force, r_eb @ f, rtol=1e-9)
    np.testing.assert_allclose(moment, np.cross(r, f), rtol=1e-9, atol=1e-12)
    v0 = plant.velocity_ned
    plant.step(hover, NOMINAL_L, ZERO4)
    np.testing.assert_allclose((plant.velocity_ned - v0) / plant.dt, r_eb @ f / AF.total_mass, rtol=1e-3)
    _run(plant, 9, hover)
    force, moment = plant.disturbance()                 # t = 20 ms: over
    np.testing.assert_array_equal(force, 0.0)


# ---------------------------------------------------------------- ground
@pytest.mark.parametrize("backend", BACKENDS)
def test_rests_on_the_ground(backend):
    plant = _plant(backend=backend)
    plant.reset()
    _run(plant, 300, [0.9 * AF.hover_speed] * 4)       # below weight: stays down
    assert plant.on_ground
    np.testing.assert_array_equal(plant.position_ned, 0.0)
    np.testing.assert_array_equal(plant.velocity_ned, 0.0)
    np.testing.assert_allclose(plant.accel_body, [0, 0, -AF.g], atol=1e-12)


def test_does_not_fall_through_the_ground():
    plant = _plant()
    plant.reset(position_ned=(0, 0, -2.0), on_ground=False, rotor_speeds=ZERO4)
    zmax = -np.inf
    for _ in range(1500):
        plant.step(ZERO4, NOMINAL_L, ZERO4)
        zmax = max(zmax, plant.position_ned[2])
    assert zmax == 0.0
    assert plant.on_ground
    np.testing.assert_array_equal(plant.velocity_ned, 0.0)


def test_lifts_off_as_soon_as_thrust_exceeds_weight():
    plant = _plant()
    plant.reset()
    cmd = [1.1 * AF.hover_speed] * 4
    weight = AF.total_mass * AF.g
    lift_step = None
    for k in range(400):
        thrust = AF.kf * np.sum(plant.rotor_speeds**2)
        plant.step(cmd, NOMINAL_L, ZERO4)
        if thrust > weight and lift_step is None:
            lift_step = k
            assert not plant.on_ground and plant.position_ned[2] < 0.0    # leaves on that very step
        elif lift_step is None:
            assert plant.on_ground
    assert lift_step is not None
    _run(plant, 500, cmd)
    assert plant.position_ned[2] < -0.5 and not plant.on_ground


def test_euler_and_quaternion_conventions():
    q = quaternion_from_euler(0.1, -0.2, 2.5)
    plant = _plant()
    plant.reset(position_ned=(0, 0, -10), on_ground=False, quaternion=q)
    np.testing.assert_allclose(plant.euler, [0.1, -0.2, 2.5], atol=1e-12)
    # eq. 1's E_R_B
    phi, th, psi = 0.1, -0.2, 2.5
    c, s = math.cos, math.sin
    r = np.array([
        [c(th) * c(psi), s(phi) * s(th) * c(psi) - c(phi) * s(psi), c(phi) * s(th) * c(psi) + s(phi) * s(psi)],
        [c(th) * s(psi), s(phi) * s(th) * s(psi) + c(phi) * c(psi), c(phi) * s(th) * s(psi) - s(phi) * c(psi)],
        [-s(th), s(phi) * c(th), c(phi) * c(th)]])
    np.testing.assert_allclose(rotation_matrix(plant.quaternion), r, atol=1e-14)


def test_api_argument_checks():
    with pytest.raises(ValueError):
        Plant(AF, dt=1.5e-7)
    with pytest.raises(ValueError):
        Plant(AF, backend="fortran")
    plant = _plant()
    with pytest.raises(ValueError):
        plant.add_contact(1.0, 0.5, (1, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError):
        plant.set_wind((1, 2), 0.0)
    with pytest.raises(ValueError):
        plant.set_wind((1, 2, 0), -1.0)
