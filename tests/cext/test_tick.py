"""The whole C control tick (float32) against the float64 reference tick, and its contract."""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from cext import _kernels as K
from lab import kernel_reference as R


def euler_to_quat(r: float, p: float, y: float) -> np.ndarray:
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def make_trace(seed: int, n: int, amp: float = 1.0, fold_amp: float = 0.3):
    """A smooth random measurement trace with arm motion, setpoint and mode changes and arming."""
    g = np.random.Generator(np.random.PCG64(seed))
    t = np.arange(n) * 0.001

    def smooth(scale, k=3):
        w = g.uniform(0.2, 3, k)
        ph = g.uniform(0, 6.3, k)
        a = g.normal(size=k) * scale
        return (a[:, None] * np.sin(w[:, None] * t + ph[:, None])).sum(0)

    pos = np.stack([smooth(amp), smooth(amp), smooth(0.5 * amp) - 3], 1)
    eul = np.stack([smooth(0.05 * amp), smooth(0.05 * amp), smooth(1.5)], 1)
    meas = np.zeros((n, 21), np.float32)
    meas[:, 0:3] = pos
    meas[:, 6:10] = np.array([euler_to_quat(*e) for e in eul])
    meas[:, 13:17] = np.clip(0.2 + np.stack([smooth(0.03) for _ in range(4)], 1), 0.15, 0.25)
    meas[:, 17:21] = np.clip(np.stack([smooth(fold_amp) for _ in range(4)], 1), -0.78, 0.78)
    sp = np.zeros((n, 4), np.float32)
    mode = np.zeros(n, np.int32)
    armed = np.ones(n, np.int32)
    sp[:] = [0.5 * amp, -0.3 * amp, -3.0 - 0.5 * amp, 0.4]
    sp[n // 3:] = [amp, 0.5 * amp, -3.0, 3.0]                 # yaw setpoint across +-pi
    mode[n // 2:2 * n // 3] = K.MODE_ATTITUDE
    sp[n // 2:2 * n // 3] = [0.05, -0.05, 0.3, 360.0]
    armed[:20] = 0
    return meas, sp, mode, armed


def run_c(meas, sp, mode, armed, params=None):
    c = K.AdrcController(params)
    n = len(meas)
    out = np.zeros((n, 4), np.float32)
    fl = np.zeros(n, np.uint32)
    c.run_trace(meas, sp, mode, armed, out, fl)
    return out, fl, c


def run_ref(meas, sp, mode, armed, params=None):
    r = R.ReferenceController(K.paper_params() if params is None else params)
    n = len(meas)
    out = np.zeros((n, 4))
    fl = np.zeros(n, int)
    m = meas.astype(np.float64)
    for k in range(n):
        o = r.tick(m[k, 0:3], m[k, 3:6], m[k, 6:10], m[k, 10:13], m[k, 13:17], m[k, 17:21],
                   sp[k].astype(np.float64), int(mode[k]), bool(armed[k]))
        out[k] = o.rotor_cmd
        fl[k] = o.flags
    return out, fl, r


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def smooth_params() -> np.ndarray:
    """A gain set the paper airframe can follow without saturating (linear-zone ESO
    bandwidths 10 and 30 rad/s, NLSEF equivalent to PD with w_n 0.7 and 3 rad/s, TD filter
    factor h0 = 10 dt so that it does not chatter by r dt on a moving reference), so that
    the comparison is not dominated by saturation: Table 3's NLSEF r = 4 rad/s^2 exceeds
    the airframe's roll authority (about 3 rad/s^2) and its yaw authority (0.1 rad/s^2)
    (docs/kernels.md)."""
    p = K.paper_params()
    idx = K.PARAM_INDEX

    def chan(c, w_o, delta, td_r, h1, cc, r, k1=0.0, k2=0.0):
        vals = dict(td_r=td_r, td_h=0.01, delta=delta, beta01=3 * w_o, beta02=3 * w_o ** 2 * math.sqrt(delta),
                    beta03=w_o ** 3 * delta ** 0.75, b=1.0, nl_h=h1, nl_c=cc, nl_r=r, k1=k1, k2=k2)
        for f, v in vals.items():
            p[idx[f"{c}.{f}"]] = v

    # the paper airframe has little moment authority (about 3 rad/s^2 of roll acceleration
    # at hover), so the attitude loop is slow and its fhan saturates at r = 2 rad/s^2
    for c in ("x", "y"):
        chan(c, 10.0, 1.0, 1.0, 1.41, 0.89, 1.5)
    chan("z", 10.0, 1.0, 3.0, 1.0, 1.0, 1.0, k1=2.0, k2=2.5)
    for c in ("roll", "pitch"):
        chan(c, 30.0, 0.5, 5.0, 1.0 / 3.0, 0.8, 2.0)
    chan("yaw", 10.0, 0.5, 0.5, 1.0, 1.0, 0.08)       # about 0.1 rad/s^2 of yaw authority
    return p


def closed_loop_trace(seed: int, n: int, params=None):
    """Fly the float64 reference on a rigid-body plant (mass/inertia 10 % off the model, a
    wind force, arm 1 folding 30 deg and arm 2 extending, a setpoint change, an attitude-mode
    segment) and record what it measured (rounded to float32) and what it commanded."""
    g = np.random.Generator(np.random.PCG64(seed))
    from prunefc import geometry
    mass, inertia = 37.06 * 1.1, np.array([16.38, 16.38, 30.65]) * 0.9
    p = np.array([0.0, 0.0, -2.0]); v = np.zeros(3); q = np.array([1.0, 0, 0, 0]); w = np.zeros(3)
    L = np.full(4, 0.2); D = np.zeros(4)
    wind = g.normal(size=3) * 5.0
    params = smooth_params() if params is None else params
    ref = R.ReferenceController(params)
    meas = np.zeros((n, 21), np.float32)
    sp = np.zeros((n, 4), np.float32)
    mode = np.zeros(n, np.int32)
    armed = np.ones(n, np.int32)
    armed[:20] = 0
    out = np.zeros((n, 4))
    flags = np.zeros(n, int)
    dt = 0.001
    for k in range(n):
        t = k * dt
        D[0] = min(math.radians(30), max(0.0, (t - 0.5) * math.radians(30)))
        L[1] = min(0.25, 0.2 + max(0.0, t - 0.8) * 0.05)
        sp[k] = (0.5, -0.3, -2.5, 0.5) if t < 1.5 else (0.0, 0.2, -2.2, -0.3)
        if 2.0 <= t < 2.4:
            mode[k], sp[k] = K.MODE_ATTITUDE, (0.03, -0.02, 0.0, mass * 9.76)
        meas[k, 0:3], meas[k, 3:6], meas[k, 6:10], meas[k, 10:13] = p, v, q, w
        meas[k, 13:17], meas[k, 17:21] = L, D
        m = meas[k].astype(np.float64)
        o = ref.tick(m[0:3], m[3:6], m[6:10], m[10:13], m[13:17], m[17:21], sp[k].astype(np.float64),
                     int(mode[k]), bool(armed[k]))
        out[k], flags[k] = o.rotor_cmd, o.flags
        n2 = o.rotor_cmd ** 2 if armed[k] else np.full(4, (37.06 * 9.76 / (4 * 6.33e-5)))
        W = geometry.wrench_map(6.33e-5, 6.1e-7, geometry.rotor_positions(L, D)) @ n2
        acc = (rot(q) @ np.array([0.0, 0.0, -W[0]]) + wind) / mass + np.array([0.0, 0.0, 9.76])
        v = v + acc * dt
        p = p + v * dt
        w = w + (W[1:] - np.cross(w, inertia * w)) / inertia * dt
        q = quat_mul(q, np.concatenate([[1.0], 0.5 * w * dt]))
        q /= np.linalg.norm(q)
    return meas, sp, mode, armed, out, flags, ref


@pytest.mark.parametrize("seed", [0, 1])
def test_c_tick_equals_reference_tick_on_closed_loop_trace(seed):
    """Replaying a closed-loop trace, the C tick's rotor speeds equal the float64 reference's
    within 5e-4 of speed_max^2 in squared speed (the allocation's own unit; a speed itself is
    ill-conditioned near zero), flags agree on >= 99.9 % of ticks, the ESO states agree."""
    meas, sp, mode, armed, ref_out, ref_flags, ref = closed_loop_trace(seed, 3000)
    a, fa, c = run_c(meas, sp, mode, armed, smooth_params())
    err = np.abs(a.astype(np.float64) ** 2 - ref_out ** 2).max(axis=1) / 1800.0 ** 2
    assert err.max() < 5e-4, f"max |n2_c - n2_ref| / smax^2 = {err.max():.2e} at tick {err.argmax()}"
    assert np.median(err) < 1e-4
    assert (fa == ref_flags).mean() >= 0.999
    # the trace really flew: it ended near its setpoint and exercised arming, both modes
    assert (fa & K.FLAG_DISARMED).any() and (mode == K.MODE_ATTITUDE).any()
    assert np.abs(meas[-1, 0:3] - sp[-1, :3]).max() < 1.0
    np.testing.assert_allclose(c.eso_z1, ref.eso[:, 0], atol=1e-4)
    np.testing.assert_allclose(c.eso_z2, ref.eso[:, 1], atol=2e-3)
    np.testing.assert_allclose(c.eso_z3, ref.eso[:, 2], atol=1e-2 * np.abs(ref.eso[:, 2]).max() + 1e-3)


@pytest.mark.parametrize("seed", [0, 1])
def test_fixed_point_tick_follows_reference_on_closed_loop_trace(seed):
    """The Q-format tick on the same replayed trace: squared speeds within 3e-3 of
    speed_max^2 (median 5e-4), flags on >= 99.5 % of ticks, ESO states close."""
    meas, sp, mode, armed, ref_out, ref_flags, ref = closed_loop_trace(seed, 3000)
    c = K.AdrcController(smooth_params(), kernels="fixed")
    out = np.zeros((len(meas), 4), np.float32)
    fl = np.zeros(len(meas), np.uint32)
    c.run_trace(meas, sp, mode, armed, out, fl)
    err = np.abs(out.astype(np.float64) ** 2 - ref_out ** 2).max(axis=1) / 1800.0 ** 2
    assert err.max() < 3e-3 and np.median(err) < 5e-4
    assert (fl == ref_flags).mean() >= 0.995
    z1, z2, z3, _ = c.eso_state()
    np.testing.assert_allclose(z1, ref.eso[:, 0], atol=1e-5)
    np.testing.assert_allclose(z2, ref.eso[:, 1], atol=2e-4)
    np.testing.assert_allclose(z3, ref.eso[:, 2], atol=5e-3)


def test_kernels_switch_at_run_time():
    c = K.AdrcController()
    assert c.kernels == "float32"
    c.set_armed(True)
    c.set_position_target(0.2, 0.0, -2.0, 0.0)
    args = hover_inputs()
    for _ in range(100):
        c.tick(*args)
    f32 = c.rotor_cmd.copy()
    c.kernels = "fixed"            # re-seeds the fixed build from the next measurement
    for _ in range(100):
        c.tick(*args)
    assert c.kernels == "fixed"
    fx = c.rotor_cmd.copy()
    assert not np.array_equal(fx, f32)          # it really is another implementation ...
    np.testing.assert_allclose(fx, f32, rtol=2e-3, atol=5.0)   # ... of the same control law
    with pytest.raises(ValueError):
        c.kernels = "double"


def test_c_tick_follows_reference_on_saturating_open_loop_trace():
    """On an open-loop random trace the commands saturate on most ticks (the ESOs wind up
    against a plant that does not respond).  Strict priority (thrust before roll/pitch) is
    discontinuous in the sign of the roll/pitch share of a rotor that thrust alone saturates
    (docs/kernels.md), so float32 and float64 can land on different sides on isolated ticks
    and the ESOs then differ for a while: held to agreement on 90 % of ticks and on the flags."""
    meas, sp, mode, armed = make_trace(0, 3000, 1.0)
    a, fa, c = run_c(meas, sp, mode, armed)
    b, fb, r = run_ref(meas, sp, mode, armed)
    err = np.abs(a.astype(np.float64) ** 2 - b ** 2).max(axis=1) / 1800.0 ** 2
    assert (fa & K.FLAG_SATURATED).mean() > 0.5
    assert (err < 2e-3).mean() >= 0.9
    assert (fa == fb).mean() >= 0.99


def hover_inputs():
    z3 = np.zeros(3, np.float32)
    return (np.array([0, 0, -2], np.float32), z3, np.array([1, 0, 0, 0], np.float32), z3,
            np.full(4, 0.2, np.float32), np.zeros(4, np.float32))


def test_disarmed_commands_speed_min_and_seeds_from_measurement():
    c = K.AdrcController()
    c.set_param("speed_min", 100.0)
    c.set_position_target(1.0, 2.0, -3.0, 0.0)
    pos, vel, q, w, L, D = hover_inputs()
    flags = c.tick(pos, vel, q, w, L, D)
    assert flags & K.FLAG_DISARMED
    np.testing.assert_array_equal(c.rotor_cmd, 100.0)
    np.testing.assert_allclose(c.eso_z1[:3], pos)
    np.testing.assert_allclose(c.td_v1[:3], pos)
    c.set_armed(True)
    flags = c.tick(pos, vel, q, w, L, D)
    assert not flags & K.FLAG_DISARMED
    # first armed tick from rest near hover: thrust close to the weight (the TD starts at the measurement)
    assert abs(c.wrench[0] - 37.06 * 9.76) < 0.1 * 37.06 * 9.76


def test_singular_arm_state_is_refused_and_last_good_inverse_used():
    c = K.AdrcController()
    c.set_armed(True)
    c.set_position_target(0.0, 0.0, -2.0, 0.0)
    pos, vel, q, w, L, D = hover_inputs()
    c.tick(pos, vel, q, w, L, D)
    good = c.rotor_cmd.copy()
    c.reset()
    c.tick(pos, vel, q, w, L, D)                                 # re-seed, accept the nominal map
    sing = np.radians(np.array([45, -45, 45, -45], np.float32)).astype(np.float32)
    flags = c.tick(pos, vel, q, w, L, sing)
    assert flags & K.FLAG_ALLOC_REFUSE and c.guard < 0.006
    assert np.all(np.isfinite(c.rotor_cmd)) and np.all(c.rotor_cmd > 0)
    np.testing.assert_allclose(c.rotor_cmd, good, rtol=1e-3)   # same request, same (last good) inverse
    flags = c.tick(pos, vel, q, w, L, D)
    assert not flags & K.FLAG_ALLOC_REFUSE


def test_parameters_take_effect_between_ticks():
    c = K.AdrcController()
    assert c.get_param("z.k1") == pytest.approx(45.9)
    assert len(K.PARAM_NAMES) == K.PFC_PARAMS_NFIELDS if hasattr(K, "PFC_PARAMS_NFIELDS") else True
    assert max(len(n) for n in K.PARAM_NAMES) <= 16
    c.set_armed(True)
    pos, vel, q, w, L, D = hover_inputs()
    c.set_position_target(0.0, 0.0, -2.5, 0.0)
    c.tick(pos, vel, q, w, L, D)
    c.tick(pos, vel, q, w, L, D)
    t1 = float(c.wrench[0])
    c.set_param("z.k1", 4 * 45.9)
    c.tick(pos, vel, q, w, L, D)
    t2 = float(c.wrench[0])
    assert t2 > t1 + 1.0        # 0.5 m below the target: a stiffer z loop asks for more thrust


def test_tick_creates_no_python_objects():
    c = K.AdrcController()
    c.set_armed(True)
    c.set_position_target(0.0, 0.0, -2.0, 0.3)
    args = hover_inputs()
    for _ in range(100):
        c.tick(*args)
    before = sys.getallocatedblocks()
    for _ in range(20_000):
        c.tick(*args)
    assert sys.getallocatedblocks() - before < 50


def test_packed_and_unpacked_tick_agree_and_sizes():
    a, b = K.AdrcController(), K.AdrcController()
    for x in (a, b):
        x.set_armed(True)
        x.set_position_target(0.3, -0.2, -2.0, 0.1)
    args = hover_inputs()
    packed = np.concatenate(args[:4] + (args[4], args[5])).astype(np.float32)
    for _ in range(50):
        fa = a.tick(*args)
        fb = b.tick_packed(packed)
    assert fa == fb
    np.testing.assert_array_equal(a.rotor_cmd, b.rotor_cmd)
    assert K.STATE_SIZE == 4 * (12 + 18 + 6 + 16 + 4 + 1)


def test_yaw_wraps_across_pi():
    """A yaw setpoint of +3.1 rad seen from -3.1 rad is a 0.08 rad turn, not 6.2 rad."""
    c = K.AdrcController()
    c.set_armed(True)
    pos, vel, _, w, L, D = hover_inputs()
    q = euler_to_quat(0, 0, -3.1).astype(np.float32)
    c.set_position_target(0.0, 0.0, -2.0, 3.1)
    for _ in range(200):
        c.tick(pos, vel, q, w, L, D)
    # the TD heads the short way: through -pi (decreasing yaw), by less than 0.09 rad
    d = R.wrap_pi(float(c.td_v1[5]) - (-3.1))
    assert -0.09 < d < 0.0


@pytest.mark.parametrize("kernels", ["float32", "fixed"])
@pytest.mark.parametrize("tilt_max,bound", [(0.2, 0.2), (2.0, 1.4)])
def test_tilt_limit_bounds_the_attitude_reference_and_keeps_direction(kernels, tilt_max, bound):
    """A far +x (north) target pitches the nose down (theta_d < 0 in NED/FRD) by at most
    tilt_max, which is clamped below 90 deg (a tan that changed sign would flip the command)."""
    c = K.AdrcController(kernels=kernels)
    c.set_param("tilt_max", tilt_max)
    c.set_param("x.nl_r", 500.0)           # a demand far beyond any tilt limit
    c.set_param("x.td_r", 500.0)
    c.set_armed(True)
    c.set_position_target(50.0, 0.0, -2.0, 0.0)
    args = hover_inputs()
    flags = 0
    for _ in range(300):
        flags |= c.tick(*args)
    assert flags & K.FLAG_TILT_LIMIT
    assert -bound - 1e-5 <= c.att_ref[1] < -0.5 * bound
    assert abs(c.att_ref[0]) < 1e-4


@pytest.mark.parametrize("kernels", ["float32", "fixed"])
def test_tick_stays_finite_and_in_range_on_random_inputs(kernels):
    """50,000 ticks of unrelated random measurements and setpoints (positions +-300 m, any
    attitude, any admissible arm state, mode and arming toggling): every rotor command is
    finite and inside [speed_min, speed_max] and the observers stay finite."""
    g = np.random.Generator(np.random.PCG64(5))
    n = 50_000
    meas = np.zeros((n, 21), np.float32)
    meas[:, 0:3] = g.uniform(-300, 300, (n, 3))
    q = g.normal(size=(n, 4))
    meas[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    meas[:, 13:17] = g.uniform(0.15, 0.25, (n, 4))
    meas[:, 17:21] = g.uniform(-math.pi / 4, math.pi / 4, (n, 4))
    sp = np.zeros((n, 4), np.float32)
    sp[:, :3] = g.uniform(-300, 300, (n, 3))
    sp[:, 3] = g.uniform(-4, 4, n)
    mode = (g.random(n) < 0.2).astype(np.int32)
    sp[mode == 1, 3] = g.uniform(-100, 2000, (mode == 1).sum())
    armed = (g.random(n) < 0.95).astype(np.int32)
    c = K.AdrcController(kernels=kernels)
    out = np.zeros((n, 4), np.float32)
    fl = np.zeros(n, np.uint32)
    c.run_trace(meas, sp, mode, armed, out, fl)
    assert np.isfinite(out).all()
    assert out.min() >= 0.0 and out.max() <= 1800.0
    assert all(np.isfinite(a).all() for a in c.eso_state())
    assert (fl & K.FLAG_SATURATED).any() and (fl & K.FLAG_DISARMED).any()
