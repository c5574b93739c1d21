"""The fixed-point kernels (cext/src/*_q.c) within their documented error bounds of the
float64 reference (docs/kernels.md, "Fixed point"), on >= 100,000 seeded random inputs.

Inputs are drawn as SI values, rounded to the kernel's Q-format, and the reference is
evaluated on exactly those rounded values: the bounds are the kernels' own errors.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cext import _kernels as K
from cext import _probes as KP
from lab import kernel_reference as R

N = 100_000
NF = len(K.CHANNEL_FIELDS)
PAPER = K.paper_params()
QP = KP.QParams(PAPER)
FB = {0: KP.QP, 1: KP.QP, 2: KP.QP, 3: KP.QA, 4: KP.QA, 5: KP.QA}


def rng(seed):
    return np.random.Generator(np.random.PCG64(seed))


def gain(ch, field, params=PAPER):
    return float(params[ch * NF + K.CHANNEL_FIELDS.index(field)])


def q_round(x, fb):
    """x rounded to Q fb, as float64 (what the fixed kernel actually sees)."""
    return KP.from_q(KP.to_q(x, fb), fb)


def test_paper_preset_is_representable():
    assert QP.clipped == 0


def test_isqrt64_is_exact_floor():
    g = rng(1)
    sq = g.integers(1, 2 ** 32, N // 4, dtype=np.uint64) ** 2          # perfect squares and neighbours
    v = np.concatenate([g.integers(0, 2 ** 63, N, dtype=np.uint64), g.integers(0, 2 ** 32, N // 4, dtype=np.uint64),
                        sq, sq - np.uint64(1), np.arange(0, 1000, dtype=np.uint64),
                        np.array([2 ** 64 - 1, 2 ** 62, 2 ** 62 - 1, 2 ** 32 - 1, 2 ** 32, 2 ** 32 + 1,
                                  (2 ** 32 - 1) ** 2 - 1, (2 ** 32 - 1) ** 2], dtype=np.uint64)])
    got = KP.isqrt64(v)
    want = np.array([math.isqrt(int(x)) for x in v])
    np.testing.assert_array_equal(got.astype(object), want)


@pytest.mark.parametrize("name,fn,bound", [("sin", np.sin, 1e-8), ("cos", np.cos, 1e-8)])
def test_sin_cos_q(name, fn, bound):
    xq = KP.to_q(rng(2).uniform(-100.0, 100.0, N), KP.QA)
    err = np.abs(KP.from_q(KP.trig_q(name, xq), KP.QT) - fn(KP.from_q(xq, KP.QA)))
    assert err.max() <= bound


def test_atan2_and_asin_q():
    g = rng(3)
    yq, xq = KP.to_q(g.normal(size=N), KP.QA), KP.to_q(g.normal(size=N), KP.QA)
    ref = np.arctan2(KP.from_q(yq, KP.QA), KP.from_q(xq, KP.QA))
    assert np.abs(KP.from_q(KP.trig_q("atan2", yq, xq), KP.QA) - ref).max() <= 6e-8    # one Q24 step
    aq = KP.to_q(g.uniform(-1, 1, N), KP.QT)
    assert np.abs(KP.from_q(KP.trig_q("asin", aq), KP.QA) - np.arcsin(KP.from_q(aq, KP.QT))).max() <= 6e-8


@pytest.mark.parametrize("ch", [0, 2, 3, 5])
@pytest.mark.parametrize("alpha,lsb", [(0.5, 1.0), (0.25, 4.0)])
def test_fal_q_within_bound(ch, alpha, lsb):
    """fal: <= 1 LSB (alpha 0.5) / 4 LSB (alpha 0.25) of the channel's Q, plus 2^-28 relative,
    against Han's fal of the delta representable in that Q; both branches exercised."""
    fb = FB[ch]
    g = rng(4 + ch)
    e = g.choice([-1, 1], N) * 10.0 ** g.uniform(-6, 1.5, N)
    eq = KP.to_q(e, fb)
    ee = KP.from_q(eq, fb)
    delta = float(q_round(np.float32(gain(ch, "delta")), fb))
    got = KP.from_q(KP.fal_q(eq, QP, ch, alpha), fb)
    ref = np.array([R.fal(v, alpha, delta) for v in ee])
    inside = np.abs(ee) <= delta
    assert 0.05 < inside.mean() < 0.95
    assert np.all(np.abs(got - ref) <= lsb * 2.0 ** -fb + 2.0 ** -28 * np.abs(ref))


def fhan_sample(g, r, h, fb):
    d0 = r * h * h
    x1 = g.choice([-1, 1], N) * d0 * 10.0 ** g.uniform(-1, 4, N)
    x2 = g.normal(size=N) * r * h * 10.0 ** g.uniform(-1, 2, N)
    lim = 2.0 ** (31 - fb) * 0.5
    return KP.to_q(np.clip(x1, -lim, lim), fb), KP.to_q(np.clip(x2, -lim, lim), fb)


@pytest.mark.parametrize("ch,which", [(0, "td"), (2, "td"), (3, "td"), (5, "td"), (0, "nl"), (3, "nl")])
def test_fhan_q_within_bound(ch, which):
    """fhan: <= r 2^-14 + 2 LSB (A is carried in Q16 dimensionless), every branch exercised."""
    fb = FB[ch]
    r = float(np.float32(gain(ch, "td_r" if which == "td" else "nl_r")))
    h = float(np.float32(gain(ch, "td_h" if which == "td" else "nl_h")))
    x1q, x2q = fhan_sample(rng(10 + ch), r, h, fb)
    a, b = KP.from_q(x1q, fb), KP.from_q(x2q, fb)
    got = KP.from_q(KP.fhan_q(x1q, x2q, QP, ch, which), fb)
    ref = np.array([R.fhan(u, v, r, h) for u, v in zip(a, b)])
    br = np.bincount([R.fhan_branch(u, v, r, h) for u, v in zip(a, b)], minlength=4)
    assert (br > N // 200).all(), br
    assert np.abs(got - ref).max() <= r * 2.0 ** -14 + 2 * 2.0 ** -fb


@pytest.mark.parametrize("step,ch", [(1.0, 0), (-3.0, 2), (0.5, 3)])
def test_td_q_step_oracle(step, ch):
    """Overshoot <= r h^2 and settled within 2 sqrt(|S|/r) + 3h, up to the Q rounding of
    the n additions v1 += dt v2 (half an LSB each)."""
    fb = FB[ch]
    r, h = gain(ch, "td_r"), gain(ch, "td_h")
    t_settle = 2.0 * math.sqrt(abs(step) / r) + 3.0 * h
    n = int((t_settle + 1.0) / 0.001)
    t = np.arange(1, n + 1) * 0.001
    v1, _ = KP.td_run_q(np.full(n, KP.to_q(step, fb), np.int32), QP, ch)
    v1 = KP.from_q(v1, fb)
    slack = r * h * h + int(t_settle / 0.001) * 0.5 * 2.0 ** -fb + 2.0 ** -fb
    assert np.max((v1 - step) * np.sign(step)) <= slack
    assert np.abs(v1[t >= t_settle] - step).max() <= slack


@pytest.mark.parametrize("kind", ["constant", "sinusoid"])
def test_eso_q_estimates_disturbance(kind):
    """As the float32 test: y'' = d + b u in closed form, omega_o = 50, z3 -> d."""
    w, delta, b, dt = 50.0, 0.01, 1.2, 0.001
    params = PAPER.copy()
    ch = 0
    for f, v in dict(beta01=3 * w, beta02=3 * w ** 2 * math.sqrt(delta), beta03=w ** 3 * delta ** 0.75,
                     b=b, delta=delta).items():
        params[ch * NF + K.CHANNEL_FIELDS.index(f)] = v
    qp = KP.QParams(params)
    t = np.arange(1, 3001) * dt
    u = 0.5 * np.sin(3.0 * t)
    y = b * 0.5 * (t / 3.0 - np.sin(3.0 * t) / 9.0)
    if kind == "constant":
        d, tol = np.full_like(t, 2.0), 0.005 * 2.0
        y = y + t * t
    else:
        d, tol = 1.5 * np.sin(t), 0.10 * 1.5
        y = y + 1.5 * (t - np.sin(t))
    u_prev = np.concatenate([[0.0], u[:-1]])
    z = KP.from_q(KP.eso_run_q(KP.to_q(y, KP.QP), KP.to_q(u_prev, KP.QP), qp, ch), KP.QP)
    late = t[:-1] >= 1.0
    assert np.abs(z[:-1][late, 2] - d[1:][late]).max() <= tol
    assert np.abs(z[:-1][late, 0] - y[1:][late]).max() < 1e-3


@pytest.mark.parametrize("ch", [0, 2, 3])
def test_nlsef_q_within_bound(ch):
    fb = FB[ch]
    g = rng(20 + ch)
    e1 = KP.to_q(g.choice([-1, 1], N) * 10.0 ** g.uniform(-4, 1, N), fb)
    e2 = KP.to_q(g.choice([-1, 1], N) * 10.0 ** g.uniform(-4, 1, N), fb)
    z3 = KP.to_q(g.normal(size=N), fb)
    got = KP.from_q(KP.nlsef_q(e1, e2, z3, QP, ch), fb)
    a, b, z = KP.from_q(e1, fb), KP.from_q(e2, fb), KP.from_q(z3, fb)
    bb = float(np.float32(gain(ch, "b")))
    if ch == 2:
        k1, k2 = float(np.float32(gain(ch, "k1"))), float(np.float32(gain(ch, "k2")))
        u0 = k1 * a + k2 * b
        bound = 4 * 2.0 ** -fb * (1 + 1 / bb) + 2.0 ** -27 * (np.abs(k1 * a) + np.abs(k2 * b) + np.abs(z)) / bb
    else:
        c, r, h = (float(np.float32(gain(ch, f))) for f in ("nl_c", "nl_r", "nl_h"))
        u0 = np.array([R.nlsef_fhan(p, q, c, r, h) for p, q in zip(a, b)])
        bound = (r * 2.0 ** -14 + 4 * 2.0 ** -fb) / bb
    ref = (u0 - z) / bb
    # beyond the Q range (+-2^(31-fb)) the result saturates instead of wrapping
    big = np.abs(ref) >= 2.0 ** (31 - fb) * 0.999
    assert np.all(np.abs(got[big]) >= 2.0 ** (31 - fb) * 0.999) and np.all(np.sign(got[big]) == np.sign(ref[big]))
    assert np.all(np.abs(got - ref)[~big] <= (bound * np.ones(N))[~big])


def test_alloc_q_reproduces_wrench_and_refuses_singular():
    g = rng(30)
    n = 20_000
    lengths = g.uniform(0.15, 0.25, (n, 4))
    folds = g.uniform(-math.pi / 4, math.pi / 4, (n, 4))
    kf, km = 6.33e-5, 6.1e-7
    n2 = g.uniform(0.6, 1.4, (n, 4)) * 1.43e6
    C = np.array([R.wrench_map(l, f, kf, km) for l, f in zip(lengths, folds)])
    U = np.einsum("nij,nj->ni", C, n2)
    guard, w, flags, W = KP.alloc_q(lengths, folds, U, QP)
    guard_ref = np.array([R.guard_measure(c, kf, km, 0.2) for c in C])
    assert np.abs(guard - guard_ref).max() < 2e-4
    ok = flags >= 0
    assert ok.mean() > 0.98 and (flags[ok] == 0).all()
    # achieved wrench equals the request: thrust within 1e-4 relative, moments within 2e-3 N m
    assert np.abs(W[ok, 0] - U[ok, 0]).max() < 1e-4 * U[:, 0].max()
    assert np.abs(W[ok, 1:3] - U[ok, 1:3]).max() < 2e-3 / np.sqrt(guard[ok].min())
    assert np.abs(W[ok, 3] - U[ok, 3]).max() < 2e-3
    sing = np.radians([[45, -45, 45, -45], [44.5, -44.5, 44.5, -44.5], [-45, 45, -45, 45]])
    gs, _, fs, _ = KP.alloc_q(np.full((3, 4), 0.2), sing, np.tile(U[0], (3, 1)), QP)
    assert (fs == -1).all() and (gs < 0.006).all()
