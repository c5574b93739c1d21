"""The PID and LQR baselines as float32 C kernels (``pfc_pid_tick``, ``pfc_lqr_tick``) against
the numpy baselines (firmware_py.pid.CascadedPID, firmware_py.lqr.HoverLQR) as their float64 oracle.

The oracle runs exactly as FlightCore runs a numpy baseline (Euler angles from the float32
quaternion in float64, the wrench allocated by firmware_py.alloc.Allocator), with one addition:
the flags it feeds back to the next tick carry the eq. 30 tilt bit, as the kernel's own flags
do (FlightCore's numpy path passes the allocation's flags only, so the PID's tilt freeze never
fires there; the kernels close that gap).

Tolerance of the closed-loop traces.  Both sides get the same float32 measurements, so the
differences are the kernel's own float32 arithmetic, of two kinds.  (1) Roundings of values of
the wrench's own size: a handful per tick (each 2^-24 relative, 6e-8) and the integrators'
accumulation (one rounding of an O(1) sum per tick, a random walk of sqrt(n) half-ulps), well
under 1e-5 of each component's full scale (m g for the thrust; for Mx, My, Mz the moment one
rotor pair gives at top speed).  (2) The measured Euler angles, which the kernel takes from
trig.c's atan2/asin (<= 4e-7 rad, docs/kernels.md) on float32 arguments (a few ulps of pi
more): at most 1e-6 rad, passed on by the law's gain from an angle to that component (PID:
I k_rate k_att; LQR: the largest |K| on the angles).  The bound is the sum of the two; it
matters for the yaw moment, whose full scale is small (4 N m) while its angle gain is not
(61 N m/rad for the PID).  Measured: at most 2.1e-6 of full scale on T, Mx, My, and the
PID's Mz 3.5e-5 N m against its bound 1e-4 N m.  A semantic difference (a missed freeze, a
wrong clamp, wrap or conversion) moves the wrench by far more.
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from cext import _kernels as K
from firmware_py import alloc, lqr, pid
from firmware_py import params as P
from prunefc.airframe import load_airframe
from prunefc.attitude import euler_from_quaternion, quaternion_from_euler
from sim_bridge.plant import Plant

AF = load_airframe("paper")
M = AF.total_mass
I_DIAG = np.array(AF.nominal_inertia)
G = AF.g
DT = 0.001
MODEL = dict(dt=DT, mass=M, g=G, inertia=I_DIAG, kf=AF.kf, km=AF.km, speed_min=AF.speed_min,
             speed_max=AF.speed_max, lever_ref=AF.arm_length_nominal, guard_min=0.006)
VALUES = P.preset("tuned")
F32 = np.float32
SAT = K.FLAG_SATURATED
#: full-scale of each wrench component: hover weight; one rotor pair at top speed on its lever / yaw row
SCALE = np.array([M * G, 2 * AF.kf * AF.speed_max ** 2 * AF.arm_length_nominal,
                  2 * AF.kf * AF.speed_max ** 2 * AF.arm_length_nominal, 2 * AF.km * AF.speed_max ** 2])
WRENCH_TOL = 1e-5
ANGLE_ERR = 1e-6


# ------------------------------------------------------------------ the float64 oracles
class _RecordingPID(pid.CascadedPID):
    """CascadedPID that keeps the acceleration its velocity loop asked for (for the tilt bit)."""

    acc = None

    def _velocity_loop(self, *args):
        self.acc = super()._velocity_loop(*args)
        return self.acc


class Oracle:
    """A numpy baseline stepped as FlightCore steps it, its tilt bit fed back with the allocation flags."""

    def __init__(self, kind: str, values=VALUES) -> None:
        self.kind = kind
        self.ctrl = _RecordingPID(M, I_DIAG, G, DT) if kind == "pid" else lqr.HoverLQR(M, I_DIAG, G, DT)
        self.ctrl.set_gains(values)
        self.allocator = alloc.Allocator(AF)
        self.prev = 0

    def tilt_bit(self, mode: int, pos, sp) -> int:
        if mode != K.MODE_POSITION:
            return 0
        c = self.ctrl
        if self.kind == "pid":
            ax, ay, az = c.acc
            up = G - az
            limited = up < pid_min_up() or math.hypot(ax, ay) > max(up, pid_min_up()) * math.tan(c.tilt_max)
        else:
            # the clip radius is a norm, which the yaw rotation keeps
            limited = math.hypot(float(pos[0]) - sp[0], float(pos[1]) - sp[1]) > c.pos_err_max
        return K.FLAG_TILT_LIMIT if limited else 0

    def tick(self, pos, vel, quat, omega, lengths, folds, sp, mode: int):
        euler = euler_from_quaternion(quat)
        att_sp = tuple(sp) if mode == K.MODE_ATTITUDE else None
        wrench = self.ctrl.update(pos, vel, euler, omega, np.asarray(sp[:3], float), float(sp[3]), self.prev,
                                  attitude_sp=att_sp).copy()
        speeds, flags, _ = self.allocator.allocate(wrench, lengths, folds)
        flags |= self.tilt_bit(mode, pos, sp)
        self.prev = flags
        return wrench, speeds, flags


def pid_min_up() -> float:
    return K.PID_MIN_UP_ACC


def make_kernel(kind: str, values=VALUES):
    if kind == "pid":
        return K.PidKernel(MODEL, values)
    design = lqr.HoverLQR(M, I_DIAG, G, DT)
    design.set_gains(values)
    return K.LqrKernel(MODEL, design)


def hover_inputs(yaw: float = 0.0):
    pos = np.array([0.0, 0.0, -2.0], F32)
    vel = np.zeros(3, F32)
    q = np.array(quaternion_from_euler(0.0, 0.0, yaw), F32)
    w = np.zeros(3, F32)
    return pos, vel, q, w, np.full(4, AF.arm_length_nominal, F32), np.zeros(4, F32)


def set_target(k, sp, mode):
    if mode == K.MODE_POSITION:
        k.set_position_target(*sp)
    else:
        k.set_attitude_target(*sp)


# ------------------------------------------------------------------ closed loop, side by side
def schedule(k: int, n: int):
    """Setpoint and mode of tick k: a position step with a yaw target across +-pi, a second
    yaw target back across it, a far target (tilt limit / position clip), an attitude segment."""
    if k < n // 3:
        return (1.5, -1.0, -3.5, -3.12), K.MODE_POSITION
    if k < n // 2:
        return (1.5, -1.0, -3.5, 3.1), K.MODE_POSITION
    if k < 3 * n // 4:
        return (12.0, 6.0, -5.0, 3.1), K.MODE_POSITION
    return (0.04, -0.03, 3.1, 1.02 * M * G), K.MODE_ATTITUDE


def fly_side_by_side(kind: str, n: int = 3000):
    """Fly the plant (C backend, steady wind, arm 1 folding 0.5 rad at n/4) on the oracle's
    commands and tick the kernel on the same float32 measurements; per-tick records."""
    oracle, kern = Oracle(kind), make_kernel(kind)
    plant = Plant(AF, dt=DT, seed=0, backend="c")
    plant.reset(position_ned=(0.0, 0.0, -3.0), on_ground=False, quaternion=quaternion_from_euler(0, 0, 3.1))
    plant.set_wind(steady_ned=(2.0, -1.0, 0.0), w20=0.0)
    kern.set_armed(True)
    lengths_cmd = np.full(4, AF.arm_length_nominal)
    folds_cmd = np.zeros(4)
    rec = {key: [] for key in ("wn", "wc", "fn", "fc", "att_n", "att_c", "rot_n", "rot_c", "mode")}
    for k in range(n):
        sp, mode = schedule(k, n)
        if k == n // 4:
            folds_cmd[0] = 0.5
        set_target(kern, sp, mode)
        meas = [np.asarray(a, F32) for a in (plant.position_ned, plant.velocity_ned, plant.quaternion,
                                                plant.omega_body, plant.arm_lengths, plant.fold_angles)]
        flags_c = kern.tick(*meas)
        wrench, speeds, flags = oracle.tick(*meas, sp, mode)
        rec["wn"].append(wrench)
        rec["wc"].append(kern.wrench.astype(float))
        rec["fn"].append(flags)
        rec["fc"].append(flags_c)
        rec["att_n"].append(np.array(oracle.ctrl.att_ref, float))
        rec["att_c"].append(kern.att_ref.astype(float))
        rec["rot_n"].append(speeds)
        rec["rot_c"].append(kern.rotor_cmd.astype(float))
        rec["mode"].append(mode)
        plant.step(speeds, lengths_cmd, folds_cmd)
    return {key: np.array(v) for key, v in rec.items()}, oracle, kern


@pytest.fixture(scope="module", params=["pid", "lqr"])
def flight(request):
    return request.param, fly_side_by_side(request.param)


def angle_gain(kind: str, oracle) -> np.ndarray:
    """|d wrench / d measured angle| of the law, per component (the angle error's share)."""
    if kind == "pid":
        v = VALUES
        return np.array([0.0, I_DIAG[0] * v["PID_RATE_P"] * v["PID_ATT_P"],
                         I_DIAG[1] * v["PID_RATE_P"] * v["PID_ATT_P"], I_DIAG[2] * v["PID_YRATE_P"] * v["PID_YAW_P"]])
    return np.abs(oracle.ctrl.k[:, 6:9]).max(1)


def test_closed_loop_wrench_agrees_with_the_float64_baseline(flight):
    kind, (rec, oracle, _) = flight
    tol = WRENCH_TOL * SCALE + ANGLE_ERR * angle_gain(kind, oracle)
    err = np.abs(rec["wn"] - rec["wc"])
    assert (err <= tol).all(), f"{kind}: worst {err.max(0)} against {tol}"
    # and the allocation of those wrenches: the same C allocator on both sides
    n2_err = np.abs(rec["rot_n"] ** 2 - rec["rot_c"] ** 2) / AF.speed_max ** 2
    assert n2_err.max() < 1e-4


def test_closed_loop_saturation_and_anti_windup_decisions_agree(flight):
    kind, (rec, _, _) = flight
    fn, fc = rec["fn"], rec["fc"]
    bits = SAT | K.FLAG_TILT_LIMIT
    assert np.array_equal(fn & bits, fc & bits), f"{kind}: {np.mean((fn & bits) != (fc & bits))} of ticks differ"
    # the trace exercises what it compares: saturated and unsaturated ticks, tilt limit on and off
    for bit in (K.FLAG_SAT_RP, K.FLAG_TILT_LIMIT):
        on = np.mean((fc & bit) != 0)
        assert 0.01 < on < 0.99, (kind, bit, on)
    assert np.mean((fc & SAT) == 0) > 0.01


def test_closed_loop_attitude_reference_agrees(flight):
    kind, (rec, _, _) = flight
    pos_mode = rec["mode"] == K.MODE_POSITION
    d = rec["att_n"][pos_mode] - rec["att_c"][pos_mode]
    d[:, 2] = (d[:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(d).max() < 2e-6


def test_closed_loop_integrators_agree(flight):
    kind, (rec, oracle, kern) = flight
    if kind == "pid":
        np.testing.assert_allclose(kern.vel_int, oracle.ctrl.vel_int, atol=1e-4)
        np.testing.assert_allclose(kern.rate_int, oracle.ctrl.rate_int, atol=1e-4)
    else:
        np.testing.assert_allclose(kern.pos_int, oracle.ctrl.pos_int, atol=1e-5)


# ------------------------------------------------------------------ anti-windup, one flag at a time
def _errors_everywhere(yaw: float = 0.0):
    """Inputs with an error on every axis of every loop (inside the tilt limit and the position clip)."""
    pos, vel, _, _, lengths, folds = hover_inputs()
    pos[:] = (0.2, -0.15, -1.9)
    vel[:] = (0.1, 0.05, -0.08)
    q = np.array(quaternion_from_euler(0.03, -0.02, yaw + 0.05), F32)
    w = np.array([0.02, -0.03, 0.01], F32)
    return pos, vel, q, w, lengths, folds


PID_FREEZES = {  # flag -> (velocity x, y, z frozen, rate roll, pitch, yaw frozen)
    0: (0, 0, 0, 0, 0, 0),
    K.FLAG_SAT_YAW: (0, 0, 0, 0, 0, 1),
    K.FLAG_SAT_RP: (1, 1, 0, 1, 1, 0),
    K.FLAG_SAT_THRUST: (0, 0, 1, 0, 0, 0),
    K.FLAG_TILT_LIMIT: (1, 1, 0, 0, 0, 0),
}


@pytest.mark.parametrize("flag", list(PID_FREEZES))
def test_pid_integrator_freezes_on_each_flag_of_the_previous_tick(flag):
    k = make_kernel("pid")
    k.set_armed(True)
    k.set_position_target(0.0, 0.0, -2.0, 0.0)
    args = _errors_everywhere()
    k.prev_flags = flag
    k.tick(*args)
    moved = tuple(int(v != 0.0) for v in np.concatenate([k.vel_int, k.rate_int]))
    assert moved == tuple(1 - f for f in PID_FREEZES[flag])
    o = Oracle("pid")
    o.prev = flag
    o.tick(*args, (0.0, 0.0, -2.0, 0.0), K.MODE_POSITION)
    np.testing.assert_allclose(k.vel_int, o.ctrl.vel_int, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(k.rate_int, o.ctrl.rate_int, rtol=1e-5, atol=1e-12)


LQR_FREEZES = {  # flag -> (x, y, z frozen)
    0: (0, 0, 0),
    K.FLAG_SAT_YAW: (0, 0, 0),
    K.FLAG_SAT_RP: (1, 1, 0),
    K.FLAG_SAT_THRUST: (1, 1, 1),
    K.FLAG_TILT_LIMIT: (0, 0, 0),     # its own tilt bit is this tick's clip (next test), not last tick's
}


@pytest.mark.parametrize("flag", list(LQR_FREEZES))
def test_lqr_integral_freezes_on_each_flag_of_the_previous_tick(flag):
    k = make_kernel("lqr")
    k.set_armed(True)
    k.set_position_target(0.0, 0.0, -2.0, 0.0)
    args = _errors_everywhere()
    k.prev_flags = flag
    k.tick(*args)
    moved = tuple(int(v != 0.0) for v in k.pos_int)
    assert moved == tuple(1 - f for f in LQR_FREEZES[flag])
    o = Oracle("lqr")
    o.prev = flag
    o.tick(*args, (0.0, 0.0, -2.0, 0.0), K.MODE_POSITION)
    np.testing.assert_allclose(k.pos_int, o.ctrl.pos_int, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(k.wrench, o.ctrl.wrench, rtol=1e-5, atol=1e-5 * SCALE[1])


def test_lqr_far_target_clips_the_error_freezes_xy_and_reports_the_tilt_bit():
    k = make_kernel("lqr")
    k.set_armed(True)
    r = k.pos_err_max
    assert 0.1 < r < 10.0
    pos, vel, q, w, lengths, folds = hover_inputs()
    k.set_position_target(30.0, 0.0, -2.5, 0.0)                  # far north, 0.5 m above
    flags = k.tick(pos, vel, q, w, lengths, folds)
    assert flags & K.FLAG_TILT_LIMIT
    assert k.pos_int[0] == 0.0 and k.pos_int[1] == 0.0 and k.pos_int[2] != 0.0
    far = k.wrench.copy()
    k2 = make_kernel("lqr")
    k2.set_armed(True)
    k2.set_position_target(float(r), 0.0, -2.5, 0.0)            # at the clip radius: the same law
    k2.prev_flags = K.FLAG_SAT_RP                                 # (x, y held as in the clipped tick)
    k2.tick(pos, vel, q, w, lengths, folds)
    np.testing.assert_allclose(far, k2.wrench, rtol=2e-6, atol=1e-6 * SCALE[1])


# ------------------------------------------------------------------ clamps and limits
def test_pid_integrators_stop_at_their_clamps():
    k = make_kernel("pid")
    k.set_armed(True)
    pos, vel, q, w, lengths, folds = hover_inputs()
    w[:] = (-0.5, 0.5, -1.0)                 # a steady rate error on every axis
    vel[:] = (-3.0, 3.0, 2.0)                 # and a velocity error (the slowest, yaw, fills in 4 s)
    k.set_position_target(0.0, 0.0, -2.0, 0.0)
    for _ in range(5000):
        k.prev_flags = 0                     # keep every integrator running
        k.tick(pos, vel, q, w, lengths, folds)
    imax, aimax = VALUES["PID_ACC_IMAX"], VALUES["PID_AACC_IMAX"]
    np.testing.assert_allclose(np.abs(k.vel_int), imax, rtol=1e-6)
    np.testing.assert_allclose(np.abs(k.rate_int), aimax, rtol=1e-6)
    np.testing.assert_array_equal(np.sign(k.vel_int), [1, -1, -1])


def test_pid_rate_setpoint_is_clamped_per_axis_and_velocity_setpoint_by_norm():
    values = dict(VALUES, PID_RATE_I=0.0, PID_YRATE_I=0.0, PID_VXY_I=0.0, PID_VZ_I=0.0, PID_RATE_D=0.0)
    k = make_kernel("pid", values)
    k.set_armed(True)
    pos, vel, _, w, lengths, folds = hover_inputs()
    q = np.array(quaternion_from_euler(0.0, 0.0, 0.0), F32)
    k.set_attitude_target(0.6, -0.6, 1.0, M * G)      # angle errors far beyond rate_max / att_p
    k.tick(pos, vel, q, w, lengths, folds)
    rmax = values["PID_RATE_MAX"]
    expect = I_DIAG * np.array([values["PID_RATE_P"], values["PID_RATE_P"], values["PID_YRATE_P"]]) * \
        np.array([rmax, -rmax, rmax])
    np.testing.assert_allclose(k.wrench[1:], expect, rtol=1e-6)
    # position mode, vehicle at rest 100 m south-west and below: |v_sp| = vel_max along the error
    k2 = make_kernel("pid", dict(values, FC_TILT_MAX=1.2))
    k2.set_armed(True)
    k2.set_position_target(60.0, 80.0, -2.0, 0.0)
    k2.tick(pos, vel, q, w, lengths, folds)
    o = Oracle("pid", dict(values, FC_TILT_MAX=1.2))
    o.tick(pos, vel, q, w, lengths, folds, (60.0, 80.0, -2.0, 0.0), K.MODE_POSITION)
    acc = o.ctrl.acc
    vmax, kp = values["PID_VEL_MAX"], values["PID_VXY_P"]
    np.testing.assert_allclose(acc[:2], kp * vmax * np.array([0.6, 0.8]), rtol=1e-9)
    np.testing.assert_allclose(k2.wrench, o.ctrl.wrench, rtol=1e-6)


@pytest.mark.parametrize("tilt_max", [0.2, 0.5236, 1.2])
def test_pid_tilt_limit_engages_and_bounds_the_attitude_reference(tilt_max):
    values = dict(VALUES, FC_TILT_MAX=tilt_max, PID_VXY_P=50.0)
    k = make_kernel("pid", values)
    k.set_armed(True)
    k.set_position_target(50.0, 0.0, -2.0, 0.0)        # far north: nose down, as much as allowed
    args = hover_inputs()
    flags = k.tick(*args)
    assert flags & K.FLAG_TILT_LIMIT
    assert -tilt_max - 1e-6 <= k.att_ref[1] < -0.99 * tilt_max
    assert abs(k.att_ref[0]) < 1e-6
    o = Oracle("pid", values)
    _, _, fl = o.tick(*args, (50.0, 0.0, -2.0, 0.0), K.MODE_POSITION)
    assert fl & K.FLAG_TILT_LIMIT
    np.testing.assert_allclose(k.att_ref, o.ctrl.att_ref, atol=1e-6)
    np.testing.assert_allclose(k.wrench[0], o.ctrl.wrench[0], rtol=1e-6)
    # a target straight below at full speed: the thrust floor (min upward specific force)
    k.reset()
    k.set_position_target(0.0, 0.0, 100.0, 0.0)
    k.set_params(dict(values, PID_VZ_P=50.0))
    assert k.tick(*args) & K.FLAG_TILT_LIMIT
    assert k.wrench[0] == pytest.approx(M * K.PID_MIN_UP_ACC, rel=1e-6)


# ------------------------------------------------------------------ yaw across +-pi
@pytest.mark.parametrize("kind", ["pid", "lqr"])
@pytest.mark.parametrize("yaw_sp", [3.1, 3.1 - 2 * math.pi, 3.1 + 2 * math.pi])
def test_yaw_error_wraps_across_pi(kind, yaw_sp):
    """At yaw -3.1 a target of +3.1 (or the same angle a turn away) is 0.083 rad the short way,
    through -pi: a negative yaw moment, small, equal to the oracle's."""
    args = hover_inputs(yaw=-3.1)
    k = make_kernel(kind)
    k.set_armed(True)
    k.set_position_target(0.0, 0.0, -2.0, yaw_sp)
    k.tick(*args)
    o = Oracle(kind)
    o.tick(*args, (0.0, 0.0, -2.0, yaw_sp), K.MODE_POSITION)
    assert k.wrench[3] < 0.0
    np.testing.assert_allclose(k.wrench[3], o.ctrl.wrench[3], rtol=1e-4)
    # the short way's size, 0.083 rad, not the 6.2 rad the other way round
    gain = abs(o.ctrl.k[3, 8]) if kind == "lqr" else I_DIAG[2] * VALUES["PID_YRATE_P"] * VALUES["PID_YAW_P"]
    assert abs(k.wrench[3]) < 0.1 * gain


# ------------------------------------------------------------------ arming, NaN, allocation
@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_disarmed_commands_speed_min_and_arming_starts_fresh(kind):
    k = make_kernel(kind)
    args = _errors_everywhere()
    k.set_position_target(0.0, 0.0, -2.0, 0.0)
    k.set_armed(True)
    for _ in range(50):
        k.tick(*args)
    k.set_armed(False)
    flags = k.tick(*args)
    assert flags & K.FLAG_DISARMED
    np.testing.assert_array_equal(k.rotor_cmd, AF.speed_min)
    np.testing.assert_array_equal(k.wrench, 0.0)
    np.testing.assert_allclose(k.att_ref, k.euler)
    k.set_armed(True)
    k.tick(*args)
    fresh = make_kernel(kind)
    fresh.set_position_target(0.0, 0.0, -2.0, 0.0)
    fresh.set_armed(True)
    fresh.tick(*args)
    np.testing.assert_array_equal(k.wrench, fresh.wrench)
    np.testing.assert_array_equal(k.rotor_cmd, fresh.rotor_cmd)


@pytest.mark.parametrize("kind", ["pid", "lqr"])
@pytest.mark.parametrize("field", [0, 2])       # a position, the quaternion
def test_nan_input_propagates_as_in_the_adrc_tick_and_reset_recovers(kind, field):
    """The tick does not screen its inputs (neither does pfc_tick): a NaN measurement gives NaN
    rotor commands, never a plausible finite one, for the vehicle's non-finite failsafe to act
    on; reset() clears the state it reached."""
    args = list(hover_inputs())
    bad = [a.copy() for a in args]
    bad[field][1] = np.nan
    adrc = K.AdrcController()
    adrc.set_armed(True)
    adrc.set_position_target(0.0, 0.0, -2.0, 0.0)
    k = make_kernel(kind)
    k.set_armed(True)
    k.set_position_target(0.0, 0.0, -2.0, 0.0)
    for c in (adrc, k):
        c.tick(*args)
        assert np.isfinite(c.rotor_cmd).all()
        c.tick(*bad)
    assert np.isnan(adrc.rotor_cmd).all() and np.isnan(k.rotor_cmd).all()
    assert not k.flags & K.FLAG_DISARMED
    o = Oracle(kind)
    o.tick(*args, (0.0, 0.0, -2.0, 0.0), K.MODE_POSITION)
    _, speeds, _ = o.tick(*bad, (0.0, 0.0, -2.0, 0.0), K.MODE_POSITION)
    assert np.isnan(speeds).all()                # the oracle agrees: NaN in, NaN out
    k.reset()
    k.tick(*args)
    assert np.isfinite(k.rotor_cmd).all() and np.isfinite(k.wrench).all()


@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_allocation_is_the_adrc_ticks_own(kind):
    """The rotor commands are exactly pfc_alloc_saturate's on the measured map's inverse, and a
    singular arm state is refused with the last good inverse kept, as in pfc_tick."""
    k = make_kernel(kind)
    k.set_armed(True)
    k.set_position_target(0.4, -0.3, -2.5, 0.2)
    pos, vel, q, w, _, _ = _errors_everywhere()
    lengths = np.array([0.18, 0.22, 0.25, 0.15], F32)
    folds = np.array([0.3, -0.2, 0.1, -0.4], F32)
    k.tick(pos, vel, q, w, lengths, folds)
    c = K.wrench_map(lengths, folds, AF.kf, AF.km)
    guard, inv = K.alloc_invert(c, AF.kf, AF.km, AF.arm_length_nominal, 0.006)
    n2, fl = K.alloc_saturate(inv, k.wrench.reshape(1, 4), AF.kf, AF.km, AF.arm_length_nominal,
                              AF.speed_min ** 2, AF.speed_max ** 2)
    np.testing.assert_array_equal(k.rotor_cmd, np.sqrt(n2.reshape(4)))
    assert k.flags & SAT == fl[0] & SAT and k.guard == guard[0]
    # a twin that sees a singular map on its second tick: refused, and the last good inverse (the
    # first tick's, the same map as k's second tick) allocates the same request to the same speeds
    k2 = make_kernel(kind)
    k2.set_armed(True)
    k2.set_position_target(0.4, -0.3, -2.5, 0.2)
    k2.tick(pos, vel, q, w, lengths, folds)
    sing = np.radians(np.array([45, -45, 45, -45], F32)).astype(F32)
    flags = k2.tick(pos, vel, q, w, lengths, sing)
    assert flags & K.FLAG_ALLOC_REFUSE and k2.guard < 0.006
    k.tick(pos, vel, q, w, lengths, folds)
    np.testing.assert_array_equal(k2.wrench, k.wrench)
    np.testing.assert_array_equal(k2.rotor_cmd, k.rotor_cmd)


def test_lqr_attitude_mode_holds_the_integrals_and_flies_the_commanded_thrust():
    k = make_kernel("lqr")
    k.set_armed(True)
    k.set_position_target(0.0, 0.0, -3.0, 0.0)
    args = hover_inputs()
    for _ in range(500):
        k.tick(*args)
    held = k.pos_int.copy()
    assert held[2] != 0.0
    k.set_attitude_target(0.0, 0.0, 0.0, 300.0)
    k.tick(*args)                               # level, on the reference: no feedback at all
    np.testing.assert_array_equal(k.pos_int, held)
    assert k.wrench[0] == pytest.approx(300.0, rel=1e-7)
    np.testing.assert_allclose(k.wrench[1:], 0.0, atol=1e-6)


# ------------------------------------------------------------------ parameters and the API
def test_lqr_gains_come_from_the_host_design_and_keep_the_integrals():
    design = lqr.HoverLQR(M, I_DIAG, G, DT)
    design.set_gains(VALUES)
    k = K.LqrKernel(MODEL, design)
    np.testing.assert_array_equal(k.K, design.k.astype(F32))
    np.testing.assert_array_equal(k.K_i, design.k_i.astype(F32))
    np.testing.assert_allclose(k.pos_int_max, design.pos_int_max, rtol=1e-7)
    assert k.thrust_hover == pytest.approx(M * G, rel=1e-7)
    k.set_armed(True)
    k.set_position_target(0.0, 0.0, -3.0, 0.0)
    args = hover_inputs()
    for _ in range(3000):
        k.tick(*args)
    assert k.pos_int[2] > 0.0
    held = float(k.pos_int[2])
    design.set_gains(dict(VALUES, LQR_Q_Z=100.0))      # a stiffer z: tighter clamp, integral kept
    k.set_params(design)
    assert k.pos_int[2] == pytest.approx(min(held, design.pos_int_max[2]), rel=1e-6)
    design.set_gains(dict(VALUES, LQR_T_I=0.0))        # the plain LQR: no integral left
    k.set_params({"k": design.k, "k_i": design.k_i, "pos_int_max": design.pos_int_max,
                  "pos_err_max": design.pos_err_max})
    assert not k.pos_int.any() and not k.K_i.any()


def test_pid_parameters_take_effect_between_ticks():
    k = make_kernel("pid")
    assert k.get_param("xy_p") == pytest.approx(VALUES["PID_XY_P"])
    assert k.get_param("tan_tilt_max") == pytest.approx(math.tan(VALUES["FC_TILT_MAX"]), rel=1e-7)
    k.set_armed(True)
    k.set_position_target(0.0, 0.0, -2.5, 0.0)
    args = hover_inputs()
    k.tick(*args)
    t1 = float(k.wrench[0])
    k.reset()
    k.set_params({"PID_Z_P": 4 * VALUES["PID_Z_P"]})
    k.tick(*args)
    assert float(k.wrench[0]) > t1 + 1.0          # 0.5 m below the target: a stiffer loop climbs harder


@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_tick_creates_no_python_objects_and_packed_agrees(kind):
    a, b = make_kernel(kind), make_kernel(kind)
    args = _errors_everywhere()
    packed = np.concatenate(args).astype(F32)
    for c in (a, b):
        c.set_armed(True)
        c.set_position_target(0.3, -0.2, -2.0, 0.1)
    for _ in range(100):
        fa = a.tick(*args)
        fb = b.tick_packed(packed)
    assert fa == fb
    np.testing.assert_array_equal(a.rotor_cmd, b.rotor_cmd)
    before = sys.getallocatedblocks()
    for _ in range(20_000):
        a.tick(*args)
    assert sys.getallocatedblocks() - before < 50


@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_run_trace_replays_the_ticks(kind):
    n = 200
    meas = np.tile(np.concatenate(_errors_everywhere()).astype(F32), (n, 1))
    sp = np.tile(np.array([0.3, -0.2, -2.0, 0.1], F32), (n, 1))
    mode = np.zeros(n, np.int32)
    mode[150:] = K.MODE_ATTITUDE
    sp[150:] = (0.02, 0.01, 0.1, M * G)
    armed = np.ones(n, np.int32)
    armed[:5] = 0
    a = make_kernel(kind)
    rot = np.zeros((n, 4), F32)
    wr = np.zeros((n, 4), F32)
    fl = np.zeros(n, np.uint32)
    a.run_trace(meas, sp, mode, armed, rot, fl, wr)
    b = make_kernel(kind)
    for k in range(n):
        set_target(b, tuple(float(v) for v in sp[k]), int(mode[k]))
        b.set_armed(bool(armed[k]))
        assert b.tick_packed(meas[k]) == fl[k]
        np.testing.assert_array_equal(b.rotor_cmd, rot[k])
        np.testing.assert_array_equal(b.wrench, wr[k])
    assert fl[0] & K.FLAG_DISARMED and not fl[-1] & K.FLAG_DISARMED


@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_tick_stays_finite_and_in_range_on_random_inputs(kind):
    """20,000 ticks of unrelated random measurements and setpoints (positions +-300 m, any
    attitude, any admissible arm state, mode and arming toggling): every rotor command is
    finite and inside [speed_min, speed_max] and the integrators stay within their clamps."""
    g = np.random.Generator(np.random.PCG64(7))
    n = 20_000
    meas = np.zeros((n, 21), F32)
    meas[:, 0:3] = g.uniform(-300, 300, (n, 3))
    meas[:, 3:6] = g.uniform(-10, 10, (n, 3))
    q = g.normal(size=(n, 4))
    meas[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    meas[:, 10:13] = g.uniform(-3, 3, (n, 3))
    meas[:, 13:17] = g.uniform(0.15, 0.25, (n, 4))
    meas[:, 17:21] = g.uniform(-0.6, 0.6, (n, 4))
    sp = np.zeros((n, 4), F32)
    sp[:, :3] = g.uniform(-300, 300, (n, 3))
    sp[:, 3] = g.uniform(-math.pi, math.pi, n)
    mode = (g.random(n) < 0.2).astype(np.int32)
    sp[mode == 1, :3] = g.uniform(-0.5, 0.5, ((mode == 1).sum(), 3))
    sp[mode == 1, 3] = g.uniform(0, 800, (mode == 1).sum())
    armed = (g.random(n) < 0.95).astype(np.int32)
    k = make_kernel(kind)
    rot = np.zeros((n, 4), F32)
    fl = np.zeros(n, np.uint32)
    k.run_trace(meas, sp, mode, armed, rot, fl)
    assert np.isfinite(rot).all()
    assert rot.min() >= AF.speed_min and rot.max() <= AF.speed_max * (1 + 1e-6)
    assert (fl & SAT).any() and (fl & K.FLAG_DISARMED).any() and (fl & K.FLAG_TILT_LIMIT).any()
    if kind == "pid":
        assert np.abs(k.vel_int).max() <= VALUES["PID_ACC_IMAX"] and np.abs(k.rate_int).max() <= VALUES["PID_AACC_IMAX"]
    else:
        assert (np.abs(k.pos_int) <= k.pos_int_max * (1 + 1e-6)).all()
