"""The float32 C kernels against the float64 reference (lab/kernel_reference.py) and closed forms.

Every comparison is on >= 100,000 seeded random inputs; tolerances are float32
rounding bounds derived from the operations each kernel performs (docs/kernels.md).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cext import _kernels as K
from cext import _probes as KP
from lab import kernel_reference as R
from prunefc import geometry

EPS = float(np.finfo(np.float32).eps)      # 1.19e-7
N = 100_000
KF, KM, LREF = 6.33e-5, 6.1e-7, 0.2


def rng(seed: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(seed))


def f64(a) -> np.ndarray:
    """float32 values seen as float64: the reference gets exactly the C's inputs."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def signed_logspace(g, n, lo, hi):
    return (g.choice([-1.0, 1.0], n) * 10.0 ** g.uniform(lo, hi, n)).astype(np.float32)


# ------------------------------------------------------------------ trig
@pytest.mark.parametrize("name,fn,lo,hi,bound", [
    ("sin", np.sin, -100.0, 100.0, 2e-7),
    ("cos", np.cos, -100.0, 100.0, 2e-7),
    ("atan", np.arctan, -1e3, 1e3, 3e-7),
    ("asin", np.arcsin, -1.0, 1.0, 3e-7),
])
def test_trig_error_bound(name, fn, lo, hi, bound):
    x = rng(1).uniform(lo, hi, N).astype(np.float32)
    err = np.abs(KP.trig(name, x).astype(np.float64) - fn(f64(x)))
    assert err.max() <= bound, f"{name}: max abs error {err.max():.3g} > {bound}"


def test_atan2_all_quadrants():
    g = rng(2)
    y = g.normal(size=N).astype(np.float32)
    x = g.normal(size=N).astype(np.float32)
    err = np.abs(KP.trig("atan2", y, x).astype(np.float64) - np.arctan2(f64(y), f64(x)))
    assert err.max() <= 4e-7
    # every quadrant and both axes
    edge = np.array([0.0, 1.0, 0.0, -1.0, 0.0], np.float32), np.array([1.0, 0.0, -1.0, 0.0, 0.0], np.float32)
    np.testing.assert_allclose(KP.trig("atan2", *edge), [0.0, math.pi / 2, math.pi, -math.pi / 2, 0.0], atol=3e-7)


# ------------------------------------------------------------------ fal
@pytest.mark.parametrize("alpha,kernel,ops", [(0.5, KP.fal_half, 3), (0.25, KP.fal_quarter, 5)])
def test_fal_matches_reference_both_branches(alpha, kernel, ops):
    g = rng(3)
    e = signed_logspace(g, N, -6.0, 3.0)
    for delta in (1e-3, 0.002, 0.004, 0.1, 1.0):
        c = kernel(e, np.float32(delta)).astype(np.float64)
        d32 = float(np.float32(delta))
        ref = np.array([R.fal(v, alpha, d32) for v in f64(e)])
        inside = np.abs(f64(e)) <= d32
        assert inside.mean() > 0.05 and (~inside).mean() > 0.05, "both branches must be exercised"
        rel = np.abs(c - ref) / np.abs(ref)
        assert rel.max() <= ops * EPS, f"alpha={alpha} delta={delta}: rel err {rel.max():.3g}"


def test_fal_is_continuous_with_finite_slope_at_zero():
    """Erratum 2: Han's fal is linear (slope delta^(alpha-1)) near 0, continuous at |e| = delta."""
    d = np.float32(0.004)
    e = np.array([1e-7, -1e-7, d, np.nextafter(d, np.float32(1))], np.float32)
    h = KP.fal_half(e, d)
    np.testing.assert_allclose(h[:2], e[:2] / math.sqrt(d), rtol=1e-6)
    assert abs(h[2] - h[3]) < 1e-5
    q = KP.fal_quarter(e, d)
    np.testing.assert_allclose(q[:2], e[:2] / d ** 0.75, rtol=1e-6)
    assert abs(q[2] - q[3]) < 1e-5


# ------------------------------------------------------------------ fhan
def fhan_inputs(seed: int):
    """Random (x1, x2, r, h) mixing all four branch combinations."""
    g = rng(seed)
    r = 10.0 ** g.uniform(-1.0, 2.0, N)
    h = 10.0 ** g.uniform(-3.0, 0.8, N)
    d0 = r * h * h
    # x1 scaled around d0, x2 around d = r h so every branch is populated
    x1 = g.choice([-1, 1], N) * d0 * 10.0 ** g.uniform(-2.0, 2.5, N)
    x2 = g.normal(size=N) * r * h * 10.0 ** g.uniform(-1.0, 1.5, N)
    return [np.asarray(v, np.float32) for v in (x1, x2, r, h)]


def fhan_tolerance(x1, x2, r, h):
    """float32 rounding bound of fhan: a few eps on r plus the slope r/d times the error of a."""
    x1, x2, r, h = (f64(v) for v in (x1, x2, r, h))
    d = r * h
    y = x1 + h * x2
    a0 = np.sqrt(d * d + 8.0 * r * np.abs(y))
    err_a = 8.0 * EPS * (np.abs(x2) + np.abs(x1) / h + np.abs(x2) + a0 + d)
    return 8.0 * EPS * r + (r / d) * err_a


def test_fhan_matches_reference_every_branch():
    x1, x2, r, h = fhan_inputs(4)
    c = KP.fhan(x1, x2, r, h).astype(np.float64)
    ref = np.array([R.fhan(*v) for v in zip(f64(x1), f64(x2), f64(r), f64(h))])
    branch = np.array([R.fhan_branch(*v) for v in zip(f64(x1), f64(x2), f64(r), f64(h))])
    counts = np.bincount(branch, minlength=4)
    assert (counts > N // 50).all(), f"branch coverage {counts}"
    # the C takes the same branch as the reference on (almost) every input
    assert (KP.fhan_branch(x1, x2, r, h) == branch).mean() > 0.999
    tol = fhan_tolerance(x1, x2, r, h)
    ratio = np.abs(c - ref) / tol
    assert ratio.max() <= 1.0, f"worst error {ratio.max():.2f} x bound"
    assert np.all(np.abs(c) <= f64(r) * (1 + 2 * EPS))


def test_fhan_two_forms_agree():
    x1, x2, r, h = fhan_inputs(5)
    han = KP.fhan(x1, x2, r, h, form="han").astype(np.float64)
    fsg = KP.fhan(x1, x2, r, h, form="fsg").astype(np.float64)
    ref_fsg_domain = 2.0 * fhan_tolerance(x1, x2, r, h)
    assert (np.abs(han - fsg) <= ref_fsg_domain).all()


def test_fhan_is_odd_and_saturates():
    x1, x2, r, h = fhan_inputs(6)
    np.testing.assert_array_equal(KP.fhan(-x1, -x2, r, h), -KP.fhan(x1, x2, r, h))
    big = KP.fhan(np.float32(1e3), np.float32(0.0), np.float32(2.0), np.float32(0.01))
    assert big == -2.0


# ------------------------------------------------------------------ TD, eq. 31
@pytest.mark.parametrize("step,r", [(1.0, 0.98), (-3.0, 21.0), (0.5, 5.81), (2.0, 0.42), (6.0, 21.0)])
def test_td_step_response_overshoot_and_settling(step, r):
    """Han's TD reaches a step time-optimally: overshoot <= r h^2, settled by 2 sqrt(|S|/r) + 3h."""
    h = 0.001
    t_settle = 2.0 * math.sqrt(abs(step) / r) + 3.0 * h
    n = int((t_settle + 1.0) / h)
    t = np.arange(1, n + 1) * h
    # float64 reference: the exact bound
    v1, v2, ref = 0.0, 0.0, np.empty(n)
    for k in range(n):
        v1, v2 = R.td_step(v1, v2, step, r, h, h)
        ref[k] = v1
    over = np.max((ref - step) * np.sign(step))
    assert over <= r * h * h + 1e-12
    assert np.abs(ref[t >= t_settle] - step).max() <= r * h * h + 1e-12
    # float32 C: the same plus the rounding of n additions v1 += h v2 (half an ulp of |S| each)
    c1, _ = KP.td_run(np.full(n, step, np.float32), r, h, h)
    slack = r * h * h + int(t_settle / h) * 0.5 * float(np.spacing(np.float32(abs(step))))
    assert np.max((c1 - step) * np.sign(step)) <= slack
    assert np.abs(c1[t >= t_settle] - step).max() <= slack
    # and it does not get there much earlier than the time-optimal bound (it is a real limit)
    assert np.abs(ref[t < 0.8 * (t_settle - 3 * h)] - step).min() > r * h * h


def test_td_step_matches_reference():
    """One TD step on random states: the fhan bound plus the rounding of the two updates."""
    x1, x2, r, h = fhan_inputs(17)
    g = rng(18)
    v = g.normal(size=N).astype(np.float32)
    v1 = (f64(v) + f64(x1)).astype(np.float32)
    dt = 0.001
    c1, c2 = KP.td_step_many(v1, x2, v, r, h, dt)
    ref = np.array([R.td_step(a, b, c, rr, hh, float(np.float32(dt)))
                    for a, b, c, rr, hh in zip(f64(v1), f64(x2), f64(v), f64(r), f64(h))])
    # the error of v1 - v enters fhan like an error of x1
    tol_fh = fhan_tolerance((f64(v1) - f64(v)), x2, r, h) + f64(r) / (f64(r) * f64(h)) ** 2 * EPS * np.abs(f64(v1))
    assert np.all(np.abs(c1 - ref[:, 0]) <= 2 * EPS * (np.abs(f64(v1)) + dt * np.abs(f64(x2))))
    assert np.all(np.abs(c2 - ref[:, 1]) <= 2 * EPS * np.abs(f64(x2)) + dt * (tol_fh + 2 * EPS * f64(r)))


def test_td_c_follows_reference_on_random_reference():
    """Over 5 s of a random-walk reference the float32 TD stays within 2e-3 of the float64 one.

    (Rounding of v1 += h v2 accumulates and shifts the bang-bang switching instants; the
    error stays a small fraction of the signal, it does not grow without bound.)"""
    g = rng(7)
    v = (np.cumsum(g.normal(size=5000)) * 0.01).astype(np.float32)
    c1, c2 = KP.td_run(v, 5.81, 0.001, 0.001)
    v1 = v2 = 0.0
    r1 = np.empty(v.size)
    for k, vk in enumerate(f64(v)):
        v1, v2 = R.td_step(v1, v2, vk, float(np.float32(5.81)), float(np.float32(0.001)), float(np.float32(0.001)))
        r1[k] = v1
    assert np.abs(c1 - r1).max() < 2e-3 * max(1.0, np.abs(r1).max())


# ------------------------------------------------------------------ ESO, eq. 32
def eso_gains(omega: float, delta: float):
    """beta = (3w, 3w^2 sqrt(delta), w^3 delta^0.75): bandwidth w inside the fal linear zone."""
    return 3 * omega, 3 * omega ** 2 * math.sqrt(delta), omega ** 3 * delta ** 0.75


def test_eso_step_matches_reference():
    g = rng(8)
    z = g.normal(size=(N, 3)).astype(np.float32)
    err = signed_logspace(g, N, -5, 1)
    u = g.normal(size=N).astype(np.float32)
    b1, b2, b3 = 1000.0, 17380.0, 133820.0
    out = KP.eso_step_many(z, err, u, b1, b2, b3, 0.98, 0.004, 0.001).astype(np.float64)
    b1, b2, b3 = (float(np.float32(v)) for v in (b1, b2, b3))
    ref = np.array([R.eso_step(zz, e, uu, b1, b2, b3, float(np.float32(0.98)), float(np.float32(0.004)),
                               float(np.float32(0.001)))
                    for zz, e, uu in zip(f64(z), f64(err), f64(u))])
    ae = np.abs(f64(err))[:, None]
    scale = np.abs(f64(z)) + 0.001 * (np.abs(f64(z)).sum(axis=1, keepdims=True) + b1 * ae + b2 * 16 * ae ** 0.5
                                      + b3 * 63 * ae ** 0.25 + np.abs(f64(u))[:, None] + 1.0)
    assert (np.abs(out - ref) <= 8 * EPS * scale).all()


@pytest.mark.parametrize("kind", ["constant", "sinusoid"])
def test_eso_estimates_disturbance_of_double_integrator(kind):
    """y'' = d(t) + b u in closed form; z3 must converge to d(t).

    omega_o = 50 rad/s: the linear ESO's disturbance error for a 1 rad/s sinusoid is
    about 3 w_d / w_o = 6 % of its amplitude; tolerance 10 % after 1 s.  A constant
    must be estimated within 0.5 % after 1 s.
    """
    dt, b, w = 0.001, 1.2, 50.0
    delta = 0.01
    b1, b2, b3 = eso_gains(w, delta)
    t = np.arange(1, 3001) * dt
    u = 0.5 * np.sin(3.0 * t)
    y_u = b * 0.5 * (t / 3.0 - np.sin(3.0 * t) / 9.0)
    if kind == "constant":
        d = np.full_like(t, 2.0)
        y = y_u + 0.5 * 2.0 * t * t
        tol = 0.005 * 2.0
    else:
        d = 1.5 * np.sin(t)
        y = y_u + 1.5 * (t - np.sin(t))
        tol = 0.10 * 1.5
    # the ESO sees y_k and the input applied over the previous step
    u_prev = np.concatenate([[0.0], u[:-1]])
    z = KP.eso_run(y, u_prev, b1, b2, b3, b, delta, dt)
    # row k of z is the estimate after the step that used y[k], i.e. the prediction for t[k+1]
    late = t[:-1] >= 1.0
    err = np.abs(z[:-1][late, 2] - d[1:][late])
    assert err.max() <= tol, f"{kind}: max |z3 - d| = {err.max():.4f} > {tol}"
    assert np.abs(z[:-1][late, 0] - y[1:][late]).max() < 1e-3
    # and the float64 reference agrees with the C run
    zr = np.zeros(3)
    for k in range(0, 3000):
        zr = R.eso_step(zr, zr[0] - y[k], u_prev[k], b1, b2, b3, b, delta, dt)
    assert abs(zr[2] - z[-1, 2]) < 1e-2 * max(1.0, abs(zr[2]))


# ------------------------------------------------------------------ NLSEF, eqs. 33, 35
def test_nlsef_matches_reference():
    g = rng(9)
    e1 = signed_logspace(g, N, -4, 1)
    e2 = signed_logspace(g, N, -4, 1)
    z3 = g.normal(size=N).astype(np.float32)
    for pd in (False, True):
        c = KP.nlsef_many(e1, e2, 7.0, 4.0, 1.0, 45.9, 25.0, z3, 1.84, pd).astype(np.float64)
        cc, rr, hh, k1, k2, b = (float(np.float32(v)) for v in (7.0, 4.0, 1.0, 45.9, 25.0, 1.84))
        u0 = (np.array([R.nlsef_pd(a, bb, k1, k2) for a, bb in zip(f64(e1), f64(e2))]) if pd else
              np.array([R.nlsef_fhan(a, bb, cc, rr, hh) for a, bb in zip(f64(e1), f64(e2))]))
        ref = np.array([R.nlsef_compensate(a, zz, b) for a, zz in zip(u0, f64(z3))])
        scale = (np.abs(f64(e1)) * 64 + np.abs(f64(e2)) * 64 + np.abs(f64(z3)) + 4.0) / b
        assert (np.abs(c - ref) <= 16 * EPS * scale).all(), f"pd={pd}"
    # sign (erratum 4): a positive tracking error gives a positive control
    assert KP.nlsef_many(np.float32([0.1]), np.float32([0.0]), 7, 4, 1, 0, 0, np.float32([0.0]), 1.0, False)[0] > 0


# ------------------------------------------------------------------ eq. 30 and W
def random_quats(g, n):
    q = g.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.astype(np.float32)


def test_euler_from_quat_matches_reference():
    q = random_quats(rng(10), N)
    c = KP.euler_from_quat(q).astype(np.float64)
    ref = np.array([R.euler_from_quat(v) for v in f64(q)])
    d = c - ref
    d[:, [0, 2]] = (d[:, [0, 2]] + np.pi) % (2 * np.pi) - np.pi   # +-pi are the same angle
    # pitch loses precision near +-90 deg (asin slope): bound by the asin conditioning
    cond = 1.0 / np.sqrt(np.maximum(1e-12, 1.0 - np.sin(ref[:, 1]) ** 2))
    assert np.abs(d[:, 1]).max() <= (8 * EPS * cond + 1e-6).max()
    ok = np.abs(np.cos(ref[:, 1])) > 0.05      # roll/yaw are ill-defined at gimbal lock
    assert np.abs(d[ok][:, [0, 2]]).max() < 5e-5


def test_attitude_sines_from_quaternion_match_reference_angles():
    """The tick takes sin/cos of roll, pitch, yaw from the rotation matrix (no trig)."""
    q = random_quats(rng(19), N)
    sc = KP.att_trig_from_quat(q).astype(np.float64)
    eul = np.array([R.euler_from_quat(v) for v in f64(q)])
    ref = np.column_stack([np.sin(eul[:, 0]), np.cos(eul[:, 0]), np.sin(eul[:, 1]), np.cos(eul[:, 1]),
                           np.sin(eul[:, 2]), np.cos(eul[:, 2])])
    # away from gimbal lock they are the sines and cosines of the reference's angles
    ok = np.cos(eul[:, 1]) > 0.1
    assert ok.mean() > 0.8
    assert np.abs(sc[ok] - ref[ok]).max() < 2e-6
    # everywhere: sin(theta) exactly, and (s, c) pairs on the unit circle
    assert np.abs(sc[:, 2] - ref[:, 2]).max() < 1e-6
    for a, b in ((0, 1), (4, 5)):
        assert np.abs(sc[:, a] ** 2 + sc[:, b] ** 2 - 1.0).max() < 1e-6
    lock = KP.att_trig_from_quat(np.array([[math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0]], np.float32))[0]
    np.testing.assert_allclose(lock, [0.0, 1.0, 1.0, 0.0, 0.0, 1.0], atol=1e-3)


def test_virtual_to_thrust_matches_reference_and_reconstructs_force():
    g = rng(11)
    n = N
    u = np.column_stack([g.normal(size=n) * 3, g.normal(size=n) * 3, g.normal(size=n) * 4]).astype(np.float32)
    psi = g.uniform(-np.pi, np.pi, n).astype(np.float32)
    m, grav, tt, mu = 37.06, 9.76, math.tan(0.5), 1.0
    out, used, lim = KP.virtual_to_thrust(u, psi, m, grav, tt, mu)
    m32, g32, tt32, mu32 = (float(np.float32(v)) for v in (m, grav, tt, mu))
    refs = [R.virtual_to_thrust(uu, p, m32, g32, tt32, mu32) for uu, p in zip(f64(u), f64(psi))]
    ref = np.array([r[0] for r in refs])
    rlim = np.array([r[2] for r in refs])
    assert (lim.astype(bool) == rlim).mean() > 0.999
    same = lim.astype(bool) == rlim
    assert np.all(np.abs(out[same, 0] - ref[same, 0]) <= 8 * EPS * ref[same, 0])
    assert np.abs(out[same, 1:] - ref[same, 1:]).max() < 3e-6
    assert rlim.mean() > 0.1 and (~rlim).mean() > 0.1
    # independent check: thrust -U1 R(phi_d, theta_d, psi) e_z equals m [u1, u2, u3 - g] (as limited)
    for (U1, ph, th), uu, p in list(zip(ref, [r[1] for r in refs], f64(psi)))[:2000]:
        zb = np.array([math.cos(ph) * math.sin(th) * math.cos(p) + math.sin(ph) * math.sin(p),
                       math.cos(ph) * math.sin(th) * math.sin(p) - math.sin(ph) * math.cos(p),
                       math.cos(ph) * math.cos(th)])
        np.testing.assert_allclose(-U1 * zb, m32 * np.array([uu[0], uu[1], uu[2] - g32]), atol=1e-9)
    # tilt limit honoured
    tilt = np.arccos(np.cos(ref[:, 1]) * np.cos(ref[:, 2]))
    assert tilt.max() <= math.atan(tt32) + 1e-9


def test_moments_from_virtual_and_back():
    g = rng(12)
    u = (g.normal(size=(N, 3)) * 2).astype(np.float32)
    eul = np.column_stack([g.uniform(-1, 1, N), g.uniform(-1.2, 1.2, N), g.uniform(-3, 3, N)]).astype(np.float32)
    inertia = np.array([16.38, 16.38, 30.65], np.float32)
    M = KP.moments_from_virtual(u, eul, inertia).astype(np.float64)
    ref = np.array([R.moments_from_virtual(a, e, f64(inertia)) for a, e in zip(f64(u), f64(eul))])
    assert np.abs(M - ref).max() <= 16 * EPS * (np.abs(ref).max())
    back = KP.moments_from_virtual(M.astype(np.float32), eul, inertia, inverse=True).astype(np.float64)
    assert np.abs(back - f64(u)).max() < 1e-4 * np.abs(f64(u)).max()
    # independent oracle: Euler-angle acceleration from body angular acceleration at zero rates
    # is W Omega_dot with Omega_dot = I^-1 M
    for a, e, mm in list(zip(f64(u), f64(eul), ref))[:500]:
        np.testing.assert_allclose(R.w_matrix(e) @ (mm / f64(inertia)), a, atol=1e-9)


# ------------------------------------------------------------------ wrench map and allocation
def random_arms(g, n):
    lengths = g.uniform(0.15, 0.25, (n, 4))
    folds = g.uniform(-math.pi / 4, math.pi / 4, (n, 4))
    return lengths.astype(np.float32), folds.astype(np.float32)


def test_wrench_map_equals_shared_geometry():
    lengths, folds = random_arms(rng(13), 20_000)
    C = K.wrench_map(lengths, folds, KF, KM).astype(np.float64)
    for c, l, f in zip(C, f64(lengths), f64(folds)):
        ref = geometry.wrench_map(KF, KM, geometry.rotor_positions(l, f))
        assert np.abs(c - ref).max() <= 4 * EPS * np.abs(ref).max(axis=1, keepdims=True).max()
        np.testing.assert_allclose(c, ref, rtol=8 * EPS, atol=4 * EPS * KF * 0.25)


def test_guard_is_lower_bound_of_min_singular_value():
    lengths, folds = random_arms(rng(14), 20_000)
    C = K.wrench_map(lengths, folds, KF, KM)
    guard, _ = K.alloc_invert(C, KF, KM, LREF, 0.0)
    smin = np.array([geometry.min_singular_value(c.astype(np.float64), LREF) for c in C])
    assert np.all(guard <= smin * (1 + 1e-4))
    # the documented relation: sigma_min / guard stays within [1, 8.9] on the admissible box,
    # so the default threshold 0.006 never refuses a map with sigma_min >= 0.054
    ratio = smin / guard
    assert ratio.max() < 8.9
    assert np.all(smin[guard < 0.006] < 0.054)


@pytest.mark.parametrize("fold_deg", [(45, -45, 45, -45), (-45, 45, -45, 45), (44.5, -44.5, 44.5, -44.5),
                                      (45, -45, 44, -45)])
def test_singular_and_ill_conditioned_states_are_refused(fold_deg):
    folds = np.radians(np.array(fold_deg, np.float64)).astype(np.float32)
    C = K.wrench_map(np.full(4, 0.2, np.float32), folds, KF, KM)
    guard, inv = K.alloc_invert(C, KF, KM, LREF, 0.006)
    smin = geometry.min_singular_value(R.wrench_map(np.full(4, 0.2), f64(folds), KF, KM), LREF)
    assert smin < 0.06
    assert guard[0] < 0.006 and np.isnan(inv).all()


def test_allocation_reproduces_wrench_when_not_saturated():
    g = rng(15)
    lengths, folds = random_arms(g, 20_000)
    C = K.wrench_map(lengths, folds, KF, KM)
    guard, inv = K.alloc_invert(C, KF, KM, LREF, 0.006)
    ok = guard >= 0.006
    assert ok.mean() > 0.98
    n2_true = g.uniform(0.6, 1.4, (C.shape[0], 4)) * 1.43e6
    U = np.einsum("nij,nj->ni", C.astype(np.float64), n2_true)
    n2, flags = K.alloc_saturate(inv[ok], U[ok], KF, KM, LREF, 0.0, 1800.0 ** 2)
    assert (flags == 0).all()
    W = np.einsum("nij,nj->ni", C[ok].astype(np.float64), n2.astype(np.float64))
    rel = np.abs(W - U[ok]) / np.array([1.0, LREF, LREF, KM / KF]) / (KF * 1.43e6 * 4)
    assert rel.max() < 2e-4 / np.sqrt(guard[ok].min())


def saturate_at_hover(U):
    """Saturate the request U with all arms at 0.2 m, unfolded, rotors up to 1800 rad/s.

    Returns (n2, flags, the wrench the rotors then give)."""
    C = K.wrench_map(np.full(4, 0.2, np.float32), np.zeros(4, np.float32), KF, KM)
    _, inv = K.alloc_invert(C, KF, KM, LREF, 0.0)
    n2, flags = K.alloc_saturate(inv, U, KF, KM, LREF, 0.0, 1800.0 ** 2)
    return n2, flags, KP.wrench_apply(C[None] if C.ndim == 2 else C, n2)[0]


def test_saturation_sacrifices_yaw_first():
    U = np.array([[37.06 * 9.76, 20.0, -15.0, 30.0]])      # yaw far beyond what km can give
    n2, flags, W = saturate_at_hover(U)
    assert flags[0] & K.FLAG_SAT_YAW and not flags[0] & (K.FLAG_SAT_RP | K.FLAG_SAT_THRUST)
    np.testing.assert_allclose(W[:3], U[0, :3], rtol=1e-4)
    assert 0 < W[3] < U[0, 3]
    assert np.isclose(n2.max(), 1800.0 ** 2, rtol=1e-5) or np.isclose(n2.min(), 0.0, atol=1.0)


def test_saturation_keeps_thrust_before_roll_pitch():
    U = np.array([[37.06 * 9.76, 200.0, 0.0, 1.0]])        # roll beyond the rotor range
    n2, flags, W = saturate_at_hover(U)
    assert flags[0] & K.FLAG_SAT_RP and flags[0] & K.FLAG_SAT_YAW
    assert not flags[0] & K.FLAG_SAT_THRUST
    assert abs(W[0] - U[0, 0]) < 1e-3 * U[0, 0]
    assert abs(W[2]) < 1e-2
    # the roll moment is scaled to the most the rotors can give at this thrust, not dropped:
    # two rotors at zero and two at twice hover, Mx = 4 kf y n_hover^2
    n_hover2 = U[0, 0] / (4 * KF)
    assert abs(W[1] - 4 * KF * 0.2 * math.sqrt(0.5) * n_hover2) < 1e-3 * W[1]
    assert np.isclose(n2.min(), 0.0, atol=1.0)


def test_saturation_scales_thrust_when_it_alone_exceeds_the_limit():
    U = np.array([[4 * KF * 2000.0 ** 2, 0.0, 0.0, 0.0]])
    n2, flags, _ = saturate_at_hover(U)
    assert flags[0] & K.FLAG_SAT_THRUST
    np.testing.assert_allclose(n2[0], 1800.0 ** 2, rtol=1e-6)


def test_saturate_matches_reference_on_random_requests():
    g = rng(16)
    lengths, folds = random_arms(g, 20_000)
    C = K.wrench_map(lengths, folds, KF, KM)
    guard, inv = K.alloc_invert(C, KF, KM, LREF, 0.006)
    ok = guard >= 0.006
    U = np.column_stack([g.uniform(150, 700, ok.sum()), g.normal(size=ok.sum()) * 15,
                         g.normal(size=ok.sum()) * 15, g.normal(size=ok.sum()) * 0.5]).astype(np.float32)
    n2, flags = K.alloc_saturate(inv[ok], U, KF, KM, LREF, 0.0, 1800.0 ** 2)
    agree = 0
    for k in range(0, ok.sum(), 7):
        c = f64(C[ok][k])
        _, rinv = R.alloc_invert(c, KF, KM, LREF, 0.0)
        rn2, rfl = R.alloc_saturate(rinv, f64(U[k]), KF, KM, LREF, 0.0, 1800.0 ** 2)
        agree += rfl == flags[k]
        if rfl == flags[k]:
            assert np.abs(n2[k] - rn2).max() <= 2e-4 * 1800.0 ** 2
    assert agree / len(range(0, ok.sum(), 7)) > 0.99
    assert (flags != 0).mean() > 0.1 and (flags == 0).mean() > 0.1
