"""The onboard state estimator (cext/include/pfc_est.h, docs/estimator.md) against an independent oracle.

The oracle is a closed-form figure-eight (position, velocity, acceleration, jerk from
sin/cos of a smoothly ramped phase; roll and pitch that follow the acceleration, a
swinging yaw; body rates from the Euler rates), from which the ideal IMU (specific
force in body axes, gyro), the delayed GPS, the baro and the magnetometer are formed,
then seeded noise of the RTK class.  Nothing of the estimator's C is reused: the
oracle's kinematics is checked by finite differences below.

The default set runs in a few seconds (short runs, 20 seeds for the NEES); the long
Monte Carlo is behind ``-m slow``.
"""
from __future__ import annotations

import math
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

k = pytest.importorskip("cext._kernels", reason="cext not built (make setup)")
Estimator = k.Estimator

G = 9.80665
MAG_NED = np.array([0.216, 0.0, 0.424])       # sim_bridge.sensors.MAG_NED_GAUSS
ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------ the oracle
def _ramp(x):
    """Quintic smooth step s(x) on [0, 1], its integral and two derivatives."""
    x = np.clip(x, 0.0, 1.0)
    return (x**6 - 3 * x**5 + 2.5 * x**4, 6 * x**5 - 15 * x**4 + 10 * x**3,
            30 * x**4 - 60 * x**3 + 30 * x**2, 120 * x**3 - 180 * x**2 + 60 * x)


def _phase(t, t0=1.0, ramp=4.0, omega=0.5):
    """phi(t) and its first three derivatives: at rest until t0, rate ramped to omega over `ramp` s."""
    tau = np.maximum(np.asarray(t, float) - t0, 0.0)
    x = tau / ramp
    i, s, s1, s2 = _ramp(x)
    inside = x <= 1.0
    return (np.where(inside, omega * ramp * i, omega * (0.5 * ramp + tau - ramp)), np.where(inside, omega * s, omega),
            np.where(inside, omega * s1 / ramp, 0.0), np.where(inside, omega * s2 / ramp**2, 0.0))


def _chain(f, ph, d1, d2, d3):
    """f(phi(t)) and its time derivatives up to the third (f returns f, f', f'', f''')."""
    f0, f1, f2, f3 = f(ph)
    return f0, f1 * d1, f2 * d1**2 + f1 * d2, f3 * d1**3 + 3 * f2 * d1 * d2 + f1 * d3


def _sin(c, w):
    return lambda ph: (c * np.sin(w * ph), c * w * np.cos(w * ph), -c * w**2 * np.sin(w * ph),
                       -c * w**3 * np.cos(w * ph))


def _one_minus_cos(c, w):
    return lambda ph: (c * (1 - np.cos(w * ph)), c * w * np.sin(w * ph), c * w**2 * np.cos(w * ph),
                       -c * w**3 * np.sin(w * ph))


def euler_to_quat(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r / 2), np.sin(r / 2), np.cos(p / 2), np.sin(p / 2), np.cos(y / 2), np.sin(y / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def quat_to_dcm(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def truth(t, amp=(3.0, 3.0, 0.5), omega=0.5, yaw_amp=1.2, yaw0=0.3):
    """Closed-form pos, vel, acc (NED), quat [w,x,y,z] body->NED and body rates at times t."""
    ph, d1, d2, d3 = _phase(t, omega=omega)
    comps = [_chain(_sin(amp[0], 1.0), ph, d1, d2, d3), _chain(_sin(amp[1] / 2, 2.0), ph, d1, d2, d3),
             _chain(_one_minus_cos(-amp[2], 1.0), ph, d1, d2, d3)]
    pos, vel, acc, jerk = (np.stack([c[i] for c in comps], -1) for i in range(4))
    roll, droll = acc[:, 1] / G, jerk[:, 1] / G            # bank into the east acceleration
    pitch, dpitch = -acc[:, 0] / G, -jerk[:, 0] / G        # nose down to accelerate north
    y0, dyaw, _, _ = _chain(_sin(yaw_amp, 1.0), ph, d1, d2, d3)
    yaw = yaw0 + y0
    w = np.stack([droll - dyaw * np.sin(pitch),
                  dpitch * np.cos(roll) + dyaw * np.sin(roll) * np.cos(pitch),
                  -dpitch * np.sin(roll) + dyaw * np.cos(roll) * np.cos(pitch)], -1)
    return dict(pos=pos, vel=vel, acc=acc, quat=euler_to_quat(roll, pitch, yaw), omega=w)


#: RTK-class noise of the brief / sensing notes: IMU densities (ICM-42688-P), GPS 1.5 cm h,
#: 2.5 cm v, 2 cm/s, lat/lon quantised (1e-7 deg), baro 0.1 m + 8 mm/sqrt(s) drift, mag 3 mG.
NOISE = dict(gyro_nd=4.9e-5, accel_nd=6.9e-4, gps_h=0.015, gps_v=0.025, gps_vel=0.02, baro_sd=0.1,
             baro_rw=0.008, mag_sd=0.003)


def sensors(n, gps_delay=0.08, seed=0, noise=1.0, gyro_bias=(0, 0, 0), accel_bias=(0, 0, 0), t0_us=5_000_000,
            gps_edit=None, gps_yaw_sd=None, mag_heading_offset=0.0):
    """A 1 kHz sensor trace of n ticks: (time_usec, sens (n, SENS_NFLOATS) float32, updated bits, truth).

    IMU every tick, mag every 10 (from tick 0), baro every 20 (from tick 0), GPS every 100
    (from tick 50) describing the state gps_delay earlier.  gps_edit(gp, gv) may alter the
    GPS columns in place (outliers).  ``gps_yaw_sd`` (rad): the fixes carry a dual-antenna
    heading of the body x axis with this white noise (same time as the fix).
    ``mag_heading_offset`` (rad): the field the magnetometer sees is turned about down by
    this, so the mag heading is off by exactly that at any attitude (a hard-iron-like bias)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    tr = truth(t)
    R = quat_to_dcm(tr["quat"])
    f_b = np.einsum("nji,nj->ni", R, tr["acc"] - np.array([0.0, 0.0, G]))
    co, so = math.cos(mag_heading_offset), math.sin(mag_heading_offset)
    mag_seen = np.array([co * MAG_NED[0] - so * MAG_NED[1], so * MAG_NED[0] + co * MAG_NED[1], MAG_NED[2]])
    m_b = np.einsum("nji,j->ni", R, mag_seen)
    c = NOISE
    s = np.zeros((n, k.SENS_NFLOATS))
    s[:, 0:3] = tr["omega"] + np.asarray(gyro_bias) + noise * rng.normal(0, c["gyro_nd"] * math.sqrt(1000), (n, 3))
    s[:, 3:6] = f_b + np.asarray(accel_bias) + noise * rng.normal(0, c["accel_nd"] * math.sqrt(1000), (n, 3))
    s[:, 6:9] = m_b + noise * rng.normal(0, c["mag_sd"], (n, 3))
    drift = np.cumsum(rng.normal(0, c["baro_rw"] * math.sqrt(1e-3), n))
    s[:, 9] = -tr["pos"][:, 2] + noise * (rng.normal(0, c["baro_sd"], n) + drift + 0.7)
    idx = np.arange(n)
    upd = np.full(n, k.SENS_IMU, dtype=np.uint32)
    upd[idx % 10 == 0] |= k.SENS_MAG
    upd[idx % 20 == 0] |= k.SENS_BARO
    upd[idx % 100 == 50] |= k.SENS_GPS
    tg = truth(np.maximum(t - gps_delay, 0.0))
    gp = tg["pos"] + noise * rng.normal(0, 1, (n, 3)) * np.array([c["gps_h"], c["gps_h"], c["gps_v"]])
    gv = tg["vel"] + noise * rng.normal(0, c["gps_vel"], (n, 3))
    if noise > 0:
        gp[:, 0] = np.round(gp[:, 0] / 0.0111) * 0.0111     # 1e-7 deg of latitude
        gp[:, 1] = np.round(gp[:, 1] / 0.0075) * 0.0075     # 1e-7 deg of longitude at 47.4 deg
        gv = np.round(gv / 0.01) * 0.01                     # cm/s on the wire
    if gps_edit is not None:
        gps_edit(gp, gv)
    s[:, 10:13], s[:, 13:16] = gp, gv
    s[:, 16], s[:, 17] = c["gps_h"], c["gps_v"]
    if gps_yaw_sd is not None:
        Rg = quat_to_dcm(tg["quat"])
        s[:, 18] = np.arctan2(Rg[:, 1, 0], Rg[:, 0, 0]) + rng.normal(0, gps_yaw_sd, n)
        upd[idx % 100 == 50] |= k.SENS_GPS_YAW
    return (t0_us + idx * 1000).astype(np.uint64), np.ascontiguousarray(s, dtype=np.float32), upd, tr


def att_error(q_true, q_est):
    """dtheta (NED frame) with R_true = Exp(dtheta) R_est, small-angle, from quaternions."""
    q_est = np.asarray(q_est, float)
    w1, v1, w2, v2 = q_true[:, :1], q_true[:, 1:], q_est[:, :1], -q_est[:, 1:]
    w = w1 * w2 - np.sum(v1 * v2, 1, keepdims=True)
    v = w1 * v2 + w2 * v1 + np.cross(v1, v2)
    return 2.0 * v * np.where(w < 0, -1.0, 1.0)


def run(est, trace, cov_every=0, jobs=False):
    """Estimator.run over a trace: (out (n, 32), status (n,), cov or None, jobs or None)."""
    tus, sens, upd = trace[:3]
    n = len(tus)
    out = np.zeros((n, k.EST_OUTPUT_NFLOATS), np.float32)
    st = np.zeros(n, np.uint32)
    cov = np.zeros((n // cov_every, 15, 15), np.float32) if cov_every else None
    jb = np.zeros(n, np.int32) if jobs else None
    est.run(tus, sens, upd, out, st, cov, cov_every, jb)
    return out, st, cov, jb


def errors(out, tr, start=0):
    s = slice(start, None)
    return (out[s, 0:3] - tr["pos"][s], out[s, 3:6] - tr["vel"][s], att_error(tr["quat"][s], out[s, 6:10]))


def rms(e):
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def matched(est, **extra):
    """Filter noise parameters set to the trace's (constant biases: small random walks)."""
    for name, v in dict(mag_noise=NOISE["mag_sd"], gyr_b_noise=1e-5, acc_b_noise=1e-4, **extra).items():
        est.set_param(name, v)
    return est


# ------------------------------------------------------------------ the oracle itself
def test_oracle_kinematics_are_consistent_by_finite_differences():
    """v = dp/dt, a = dv/dt, and the body rates integrate the quaternion: q' = q (x) [0, w]/2."""
    t = np.linspace(0.5, 30.0, 4000)
    h = 1e-5
    a, b, m = truth(t - h), truth(t + h), truth(t)
    assert np.max(np.abs((b["pos"] - a["pos"]) / (2 * h) - m["vel"])) < 1e-6
    assert np.max(np.abs((b["vel"] - a["vel"]) / (2 * h) - m["acc"])) < 1e-6
    dq = (b["quat"] - a["quat"]) / (2 * h)
    q, w = m["quat"], m["omega"]
    qw = np.stack([-np.sum(q[:, 1:] * w, 1), q[:, 0] * w[:, 0] + q[:, 2] * w[:, 2] - q[:, 3] * w[:, 1],
                   q[:, 0] * w[:, 1] + q[:, 3] * w[:, 0] - q[:, 1] * w[:, 2],
                   q[:, 0] * w[:, 2] + q[:, 1] * w[:, 1] - q[:, 2] * w[:, 0]], -1) * 0.5
    assert np.max(np.abs(dq - qw)) < 1e-6
    assert np.max(np.linalg.norm(m["vel"], axis=1)) > 1.0 and np.max(np.abs(w[:, 2])) > 0.5   # it does move


# ------------------------------------------------------------------ interface and header numbers
def test_header_status_bits_are_mavlink_estimator_status_flags():
    """Bits 0..15 are MAVLink's ESTIMATOR_STATUS_FLAGS numbers, ours are above them."""
    assert (k.EST_ATTITUDE, k.EST_VELOCITY_HORIZ, k.EST_VELOCITY_VERT, k.EST_POS_HORIZ_REL, k.EST_POS_HORIZ_ABS,
            k.EST_POS_VERT_ABS, k.EST_GPS_GLITCH, k.EST_ACCEL_ERROR) == (1, 2, 4, 8, 16, 32, 1024, 2048)
    ours = (k.EST_ALIGNED, k.EST_DIVERGED, k.EST_BAD_INPUT, k.EST_MAG_REJECT, k.EST_HGT_REJECT, k.EST_GPS_TIMEOUT,
            k.EST_NUMERIC, k.EST_CF_ACTIVE)
    assert all(b >= 1 << 16 and b & (b - 1) == 0 for b in ours) and len(set(ours)) == len(ours)
    assert (k.SENS_IMU, k.SENS_MAG, k.SENS_BARO, k.SENS_GPS) == (1, 2, 4, 8)
    header = (ROOT / "cext" / "include" / "pfc_est.h").read_text()
    assert re.search(r"float gyro\[3\];.*float accel\[3\];.*float mag\[3\];.*float baro_alt;.*float gps_pos\[3\];"
                     r".*float gps_vel\[3\];.*float gps_eph;.*float gps_epv;.*uint32_t updated;", header, re.S)


def test_first_tick_is_aligned_at_the_origin_tilted_and_turned():
    """Tick 0: roll/pitch from the accel, yaw from the mag, origin, at rest: a usable estimate at once."""
    q_true = euler_to_quat(np.array([0.2]), np.array([-0.15]), np.array([2.5]))
    R = quat_to_dcm(q_true)[0]
    est = Estimator()
    st = est.step_values(0, np.zeros(3, np.float32), (R.T @ [0, 0, -G]).astype(np.float32),
                         (R.T @ MAG_NED).astype(np.float32), 0.0, np.zeros(3, np.float32), np.zeros(3, np.float32),
                         0.0, 0.0, k.SENS_IMU | k.SENS_MAG)
    assert st & k.EST_ALIGNED and st & k.EST_ATTITUDE and not st & k.EST_DIVERGED
    assert np.max(np.abs(att_error(q_true, est.quat[None, :]))) < 2e-6
    assert np.all(est.pos == 0) and np.all(est.vel == 0)
    assert np.allclose(np.sqrt(est.var_pos), est.get_param("init_pos"), rtol=1e-6)
    assert st & k.EST_POS_HORIZ_ABS and st & k.EST_POS_VERT_ABS     # the origin prior is an absolute fix


def test_without_mag_on_the_first_tick_yaw_is_zero_until_the_first_mag():
    q_true = euler_to_quat(np.array([0.1]), np.array([0.05]), np.array([-1.0]))
    R = quat_to_dcm(q_true)[0]
    est = Estimator()
    acc, mag = (R.T @ [0, 0, -G]).astype(np.float32), (R.T @ MAG_NED).astype(np.float32)
    z = np.zeros(3, np.float32)
    st = est.step_values(0, z, acc, mag, 0.0, z, z, 0.0, 0.0, k.SENS_IMU)
    assert not st & k.EST_ALIGNED and not st & k.EST_ATTITUDE
    e0 = att_error(q_true, est.quat[None, :])[0]
    assert abs(e0[2] + 1.0) < 0.1 and np.hypot(e0[0], e0[1]) < 1e-3     # tilt right, yaw 0
    st = est.step_values(1000, z, acc, mag, 0.0, z, z, 0.0, 0.0, k.SENS_IMU | k.SENS_MAG)
    assert st & k.EST_ALIGNED
    assert np.max(np.abs(att_error(q_true, est.quat[None, :]))) < 1e-4


# ------------------------------------------------------------------ accuracy
def test_noise_free_estimate_matches_the_truth():
    """(1) Ideal sensors: position sub-mm, velocity < 1 mm/s, attitude < 0.01 deg once converged."""
    trace = sensors(20000, noise=0.0)
    out, st, _, _ = run(Estimator(), trace)
    pe, ve, ae = errors(out, trace[3], start=5000)
    assert np.max(np.linalg.norm(pe, axis=1)) < 1e-3
    assert np.max(np.linalg.norm(ve, axis=1)) < 1e-3
    assert np.degrees(np.max(np.linalg.norm(ae, axis=1))) < 0.01
    assert np.all(st & k.EST_ALIGNED) and not np.any(st & (k.EST_DIVERGED | k.EST_GPS_GLITCH))


@pytest.mark.parametrize("seed", [1, 2])
def test_rtk_class_noise_rmse(seed):
    """(2) RTK-class noise, default parameters: RMSE position < 1.5 cm, attitude < 0.5 deg, velocity < 3 cm/s."""
    trace = sensors(25000, seed=seed)
    out, st, _, _ = run(Estimator(), trace)
    pe, ve, ae = errors(out, trace[3], start=5000)
    assert rms(pe) < 0.015, rms(pe)
    assert np.degrees(rms(ae)) < 0.5, np.degrees(rms(ae))
    assert rms(ve) < 0.03, rms(ve)
    assert not np.any(st & k.EST_DIVERGED)
    print(f"seed {seed}: pos {100 * rms(pe):.2f} cm, vel {100 * rms(ve):.2f} cm/s, att {np.degrees(rms(ae)):.3f} deg")


def _nees(seeds, n, start, every=500):
    """Per seed and sample time: NEES of position (3 dof) and attitude (3 dof)."""
    out_p, out_a = [], []
    for seed in seeds:
        rng = np.random.default_rng(1000 + seed)
        gb, ab = rng.normal(0, 0.005, 3), rng.normal(0, 0.05, 3)   # drawn from the filter's prior
        trace = sensors(n, seed=seed, gyro_bias=gb, accel_bias=ab)
        # P describes the filter's state, not the smoothed output (the output predictor's offset
        # trails each correction by EKF_TAU_OUT): judged with the output equal to the state
        est = matched(Estimator(), init_gb=0.005, init_ab=0.05, out_tau=0.0)
        out, _, cov, _ = run(est, trace, cov_every=every)
        ks = np.arange(every - 1, n, every)
        keep = ks >= start
        ks, cov = ks[keep], cov[keep].astype(float)
        tr = trace[3]
        pe = out[ks, 0:3] - tr["pos"][ks]
        ae = att_error(tr["quat"][ks], out[ks, 6:10])
        out_p.append(np.einsum("ni,nij,nj->n", pe, np.linalg.inv(cov[:, 6:9, 6:9]), pe))
        out_a.append(np.einsum("ni,nij,nj->n", ae, np.linalg.inv(cov[:, 0:3, 0:3]), ae))
    return np.array(out_p), np.array(out_a)


#: chi-square 99 % interval of the seed-mean NEES per dof, N = 20 independent seeds x 3 dof:
#: chi2.ppf([0.005, 0.995], 60) / 60.  The time average of the seed-means (samples correlated
#: in time) varies less than one instant's, so this interval is a conservative envelope for it.
CHI2_60_99 = (35.534 / 60, 91.952 / 60)


def test_nees_of_position_and_attitude_is_consistent_over_20_seeds():
    """(3) The filter's covariance describes its errors: mean NEES / dof in the chi-square interval."""
    try:
        from scipy.stats import chi2
        assert np.allclose(chi2.ppf([0.005, 0.995], 60) / 60, CHI2_60_99, atol=1e-4)
    except ImportError:
        pass
    nees_p, nees_a = _nees(range(20), 12000, start=6000)
    lo, hi = CHI2_60_99
    mp, ma = nees_p.mean() / 3, nees_a.mean() / 3
    print(f"NEES/dof: position {mp:.2f}, attitude {ma:.2f} (interval {lo:.2f}..{hi:.2f})")
    assert lo < mp < hi
    assert lo < ma < hi


@pytest.mark.slow
def test_nees_long_monte_carlo():
    """100 seeds x 40 s: every sample time's seed-mean NEES per dof within the 99.9 % chi2(300) band
    (widened by the number of sample times checked, Bonferroni).

    The attitude is held to the upper bound only: the heading fusion is a Schmidt (consider) update
    that leaves every state but the heading and the gyro bias about body down at its variance, so P
    over-covers the attitude by construction as the run goes on (per-time NEES/dof ~1.0 early, 0.7 by
    40 s); over-confidence, the side that makes a filter reject good measurements, is still excluded."""
    from scipy.stats import chi2
    nees_p, nees_a = _nees(range(100), 40000, start=8000, every=1000)
    times = nees_p.shape[1]
    lo, hi = chi2.ppf([0.0005 / times, 1 - 0.0005 / times], 300) / 300
    per_time = nees_p.mean(0) / 3
    assert np.all((per_time > lo) & (per_time < hi)), (per_time.min(), per_time.max(), lo, hi)
    assert 0.8 < nees_p.mean() / 3 < 1.25
    per_time = nees_a.mean(0) / 3
    assert np.all(per_time < hi), (per_time.max(), hi)
    assert 0.6 < nees_a.mean() / 3 < 1.25


# ------------------------------------------------------------------ delayed GPS
def test_gps_delay_compensation_beats_a_filter_told_no_delay():
    """(4) GPS 0.1 s late during the figure-eight's accelerations: the delay-compensated filter's
    position error is several times smaller than the same filter told the delay is 0 (gates
    opened in both, so that the uncompensated one keeps fusing instead of rejecting)."""
    trace = sensors(15000, seed=3, gps_delay=0.1)
    acc = np.linalg.norm(trace[3]["acc"], axis=1)
    res = {}
    for delay in (0.1, 0.0):
        est = Estimator()
        for name, v in dict(gps_delay=delay, gps_p_gate=1000.0, gps_v_gate=1000.0).items():
            est.set_param(name, v)
        out, st, _, _ = run(est, trace)
        pe = np.linalg.norm(out[:, 0:3] - trace[3]["pos"], axis=1)
        moving = (np.arange(len(pe)) > 2000) & (acc > 0.5)
        res[delay] = float(np.sqrt(np.mean(pe[moving] ** 2)))
    print(f"position RMSE under acceleration: compensated {1000 * res[0.1]:.1f} mm, told 0 s {1000 * res[0.0]:.1f} mm")
    assert res[0.0] > 4.0 * res[0.1]
    assert res[0.1] < 0.015


def test_gps_delay_beyond_one_gps_period_is_consistent():
    """0.3 s of delay (three GPS periods in flight): the buffer carries every later correction."""
    trace = sensors(15000, seed=4, gps_delay=0.3)
    est = Estimator()
    est.set_param("gps_delay", 0.3)
    out, st, _, _ = run(est, trace)
    pe, ve, ae = errors(out, trace[3], start=5000)
    assert rms(pe) < 0.015 and not np.any(st & (k.EST_DIVERGED | k.EST_GPS_GLITCH))


# ------------------------------------------------------------------ gates
def _gps_ticks(trace):
    return np.flatnonzero(trace[2] & k.SENS_GPS)


def test_a_5_m_gps_outlier_is_rejected_and_moves_nothing():
    """(5) One sample 5 m off: test ratio > 1, GPS_GLITCH, and the estimate moves < 1 mm against the
    same run with that sample right (ideal sensors isolate the outlier's effect exactly)."""
    n = 12000
    k_out = _gps_ticks(sensors(n, noise=0.0))[80]

    def edit(gp, gv):
        gp[k_out] += [5.0, 0.0, 0.0]

    clean, bad = sensors(n, noise=0.0), sensors(n, noise=0.0, gps_edit=edit)
    out_c, st_c, _, _ = run(Estimator(), clean)
    out_b, st_b, _, _ = run(Estimator(), bad)
    win = slice(k_out, k_out + 4)                  # the GPS job runs on the next free tick
    assert np.max(out_b[win, 29]) > 1.0            # test_ratio_pos
    assert np.any(st_b[win] & k.EST_GPS_GLITCH) and not np.any(st_c & k.EST_GPS_GLITCH)
    assert np.max(np.abs(out_b[:, 0:3] - out_c[:, 0:3])) < 1e-3
    assert not np.any(st_b[k_out + 100:] & k.EST_GPS_GLITCH)      # the next good sample clears it
    assert not np.any(st_b & k.EST_DIVERGED)


def test_outlier_rejected_under_noise_too():
    n = 12000
    k_out = _gps_ticks(sensors(n, noise=0.0))[80]

    def edit(gp, gv):
        gp[k_out] += [0.0, -5.0, 0.0]

    out, st, _, _ = run(Estimator(), sensors(n, seed=7, gps_edit=edit))
    win = slice(k_out, k_out + 4)
    assert np.max(out[win, 29]) > 1.0 and np.any(st[win] & k.EST_GPS_GLITCH)
    pe = np.linalg.norm(out[:, 0:3] - sensors(n, seed=7)[3]["pos"], axis=1)
    assert np.max(pe[k_out:k_out + 500]) < 0.03


# ------------------------------------------------------------------ biases
def test_constant_gyro_and_accel_biases_are_learnt_within_10_percent():
    """(6) 0.02 rad/s and 0.1 m/s^2 on every axis (signs mixed), learnt to 10 % of their size."""
    gb, ab = np.array([0.02, -0.02, 0.02]), np.array([0.1, -0.1, 0.1])
    trace = sensors(25000, seed=5, gyro_bias=gb, accel_bias=ab)
    out, st, _, _ = run(Estimator(), trace)
    last = slice(-1000, None)
    est_gb, est_ab = out[last, 13:16].mean(0), out[last, 16:19].mean(0)
    print("gyro bias error %", 100 * (est_gb - gb) / np.abs(gb), "accel bias error %", 100 * (est_ab - ab) / np.abs(ab))
    assert np.all(np.abs(est_gb - gb) < 0.1 * np.abs(gb))
    assert np.all(np.abs(est_ab - ab) < 0.1 * np.abs(ab))
    assert np.allclose(out[-1, 10:13], trace[1][-1, 0:3] - out[-1, 13:16], atol=1e-6)   # omega = gyro - bias


# ------------------------------------------------------------------ robustness
def test_non_finite_inputs_are_flagged_and_never_reach_the_state():
    """(7) NaN / inf in every field at some ticks: BAD_INPUT (ACCEL_ERROR for the accel) on those
    ticks, the state stays finite and on the truth (ideal sensors otherwise)."""
    n = 12000
    tus, sens, upd, tr = sensors(n, noise=0.0)
    sens = sens.copy()
    bad = {3001: (0, np.nan), 3002: (4, np.inf), 4000: (7, np.nan), 4020: (9, -np.inf), 4050: (11, np.nan),
           4150: (14, np.inf), 4250: (16, np.nan)}
    for kk, (col, v) in bad.items():
        sens[kk, col] = v
    upd = upd.copy()
    upd[4000] |= k.SENS_MAG
    upd[4020] |= k.SENS_BARO
    out, st, _, _ = run(Estimator(), (tus, sens, upd))
    assert np.all(np.isfinite(out))
    for kk in bad:
        assert st[kk] & k.EST_BAD_INPUT, kk
    assert st[3002] & k.EST_ACCEL_ERROR and not st[3001] & k.EST_ACCEL_ERROR
    assert np.sum(st & k.EST_BAD_INPUT > 0) == len(bad)
    pe, ve, ae = errors(out, tr, start=3000)
    assert np.max(np.abs(pe)) < 1e-3 and np.degrees(np.max(np.abs(ae))) < 0.01
    assert not np.any(st & k.EST_DIVERGED)


def test_a_non_finite_state_latches_diverged_and_the_output_stays_finite():
    """(7) Forced divergence, numerically: a NaN written into the covariance / the state."""
    tus, sens, upd, tr = sensors(3000, noise=0.0)
    for where in ("P", "nominal"):
        est = Estimator()
        out, st, _, _ = run(est, (tus[:1000], sens[:1000], upd[:1000]))
        assert not st[-1] & k.EST_DIVERGED
        if where == "P":
            est.P[7, 3] = np.nan
            est.P[3, 7] = np.nan
        else:
            est.nominal[5] = np.inf                   # v_y
        out, st, _, _ = run(est, (tus[1000:], sens[1000:], upd[1000:]))
        assert np.all(st[10:] & k.EST_DIVERGED) and np.all(st[10:] & k.EST_NUMERIC), where
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(est.P))
        est.reset()
        out, st, _, _ = run(est, (tus[:100], sens[:100], upd[:100]))
        assert not np.any(st & k.EST_DIVERGED)        # only a reset clears it


def test_gps_rejected_longer_than_the_timeout_latches_diverged():
    """(7) Forced divergence by the aiding: every GPS sample 10 m off from t = 6 s on."""
    n = 12000
    k0 = 6000

    def edit(gp, gv):
        gp[k0:] += [10.0, 0.0, 0.0]

    est = Estimator()
    est.set_param("gps_tout", 2.0)
    out, st, _, _ = run(est, sensors(n, seed=2, gps_edit=edit))
    first_bad = _gps_ticks(sensors(n, noise=0.0))[_gps_ticks(sensors(n, noise=0.0)) >= k0][0]
    div = np.flatnonzero(st & k.EST_DIVERGED)
    assert len(div) and np.all(st[div[0]:] & k.EST_DIVERGED) and np.all(st[div[0]:] & k.EST_GPS_TIMEOUT)
    assert 2000 <= div[0] - first_bad <= 2000 + 110      # > EKF_GPS_TOUT after the first rejection
    assert np.all(st[first_bad + 5:] & k.EST_GPS_GLITCH)
    assert np.all(np.isfinite(out))


def test_covariance_beyond_bounds_is_diverged():
    est = Estimator()
    trace = sensors(200, noise=0.0)
    run(est, trace)
    est.P[6, 6] = 1e7          # (3 km)^2
    out, st, _, _ = run(est, sensors(20, noise=0.0, t0_us=5_200_000))
    assert np.all(st[4:] & k.EST_DIVERGED)


# ------------------------------------------------------------------ complementary filter
def test_complementary_filter_meets_its_looser_bounds():
    """(8) EST_TYPE 1.  Ideal sensors: position < 1 mm, attitude < 0.02 deg; RTK noise: RMSE
    position < 3 cm, velocity < 4 cm/s, attitude < 0.5 deg; gyro bias to 35 % with the accel
    bias present (no accel bias state in the body frame: the horizontal accel bias is taken
    as tilt, docs/estimator.md)."""
    est = Estimator()
    est.set_param("type", 1)
    trace = sensors(20000, noise=0.0)
    out, st, _, _ = run(est, trace)
    pe, ve, ae = errors(out, trace[3], start=5000)
    assert np.all(st & k.EST_CF_ACTIVE)
    assert np.max(np.linalg.norm(pe, axis=1)) < 1e-3 and np.degrees(np.max(np.linalg.norm(ae, axis=1))) < 0.02
    est.reset()
    trace = sensors(25000, seed=1)
    out, st, _, _ = run(est, trace)
    pe, ve, ae = errors(out, trace[3], start=5000)
    print(f"CF: pos {100 * rms(pe):.2f} cm, vel {100 * rms(ve):.2f} cm/s, att {np.degrees(rms(ae)):.3f} deg")
    assert rms(pe) < 0.03 and rms(ve) < 0.04 and np.degrees(rms(ae)) < 0.5
    gb, ab = np.array([0.02, -0.02, 0.02]), np.array([0.1, -0.1, 0.1])
    est.reset()
    out, st, _, _ = run(est, sensors(30000, seed=5, gyro_bias=gb, accel_bias=ab))
    assert np.all(np.abs(out[-1000:, 13:16].mean(0) - gb) < 0.35 * np.abs(gb))
    assert abs(out[-1000:, 18].mean() - ab[2]) < 0.35 * ab[2]      # vertical: observable


def _heading_error_deg(out, tr, start):
    """The estimate's heading error about NED down (deg), per tick from ``start``."""
    return np.degrees(att_error(tr["quat"][start:], out[start:, 6:10])[:, 2])


#: the dual-antenna heading's white 1-sigma in these traces: the RTK pair's default (0.8 deg)
GPS_YAW_SD = 0.014


@pytest.mark.parametrize("est_type", [0, 1])
def test_a_gnss_heading_removes_a_magnetometer_heading_bias(est_type):
    """A mag whose heading is 3 deg off at every attitude (hard iron) leaves the filter more
    than 1.5 deg off in heading: only the trace's horizontal accelerations observe a little
    of it (through the GPS velocity).  With the receiver's heading fused (and the mag
    then not), the heading error is centred on zero and small, through the trace's yaw
    manoeuvres (up to 0.6 rad/s, which the delay compensation must carry)."""
    off = math.radians(3.0)
    n, start = 20000, 5000
    bias_only = sensors(n, seed=3, mag_heading_offset=off)
    both = sensors(n, seed=3, mag_heading_offset=off, gps_yaw_sd=GPS_YAW_SD)
    est = Estimator()
    est.set_param("type", est_type)
    out, st, _, _ = run(est, bias_only)
    e_mag = _heading_error_deg(out, bias_only[3], start)
    assert not np.any(st & k.EST_GPS_YAW)
    assert abs(np.mean(e_mag)) > 1.5, np.mean(e_mag)     # most of the mag bias (the motion observes a little)
    est.reset()
    out, st, _, jobs = run(est, both, jobs=True)
    e = _heading_error_deg(out, both[3], start)
    print(f"type {est_type}: heading error mag only {np.mean(e_mag):.2f} deg, with GNSS {np.mean(e):.3f} "
          f"+- {np.std(e):.3f} deg")
    assert abs(np.mean(e)) < 0.1 and np.sqrt(np.mean(e * e)) < (0.25 if est_type == 0 else 0.4)
    assert np.all(st[start:] & k.EST_GPS_YAW)
    assert not np.any(st[start:] & (k.EST_GPS_YAW_REJECT | k.EST_DIVERGED))
    names = {v: kk for kk, v in k.EST_JOBS.items()}
    if est_type == 0:                      # the mag is no longer fused once the GNSS heading is in use
        assert np.count_nonzero(jobs[start:] == names["mag"]) == 0
        assert np.count_nonzero(jobs[start:] == names["gps_yaw"]) == np.count_nonzero(both[2][start:] & k.SENS_GPS_YAW)


@pytest.mark.parametrize("est_type", [0, 1])
def test_a_gnss_heading_far_from_the_mags_resets_the_heading_at_once(est_type):
    """A mag 40 deg off (far outside any gate): the first GNSS heading resets the heading to
    it instead of being rejected (a gate alone would keep the filter on the wrong heading
    for ever).  After the first fix (tick 50) the heading is within 2 deg."""
    trace = sensors(3000, seed=4, mag_heading_offset=math.radians(40.0), gps_yaw_sd=GPS_YAW_SD)
    est = Estimator()
    est.set_param("type", est_type)
    out, st, _, _ = run(est, trace)
    e = _heading_error_deg(out, trace[3], 0)
    assert abs(abs(e[40]) - 40.0) < 1.0                  # before the first fix: the mag's heading
    assert np.max(np.abs(e[60:])) < 2.0, np.max(np.abs(e[60:]))
    assert np.all(st[60:] & k.EST_GPS_YAW) and not np.any(st & k.EST_DIVERGED)


def test_the_mag_takes_over_when_the_gnss_heading_stops():
    """Headings for the first 8 s, then fixes without one: after EKF_AID_TOUT the GNSS_YAW bit
    clears and the magnetometer is fused again (its mag jobs come back); with an unbiased mag
    the heading stays right."""
    n = 14000
    trace = sensors(n, seed=6, gps_yaw_sd=GPS_YAW_SD)
    upd = trace[2].copy()
    upd[8000:] &= ~np.uint32(k.SENS_GPS_YAW)
    trace = (trace[0], trace[1], upd, trace[3])
    out, st, _, jobs = run(Estimator(), trace, jobs=True)
    names = {v: kk for kk, v in k.EST_JOBS.items()}
    last = max(i for i in range(n) if upd[i] & k.SENS_GPS_YAW)
    assert np.all(st[2000:last] & k.EST_GPS_YAW)
    assert not np.any(st[last + 1200:] & k.EST_GPS_YAW)      # aid_tout 1 s after the last accepted heading
    assert np.count_nonzero(jobs[2000:last] == names["mag"]) == 0
    assert np.count_nonzero(jobs[last + 1200:] == names["mag"]) > 100
    assert np.max(np.abs(_heading_error_deg(out, trace[3], 2000))) < 1.5


def test_a_non_finite_or_absurd_gnss_heading_is_refused():
    """NaN, inf or 10 rad in gps_yaw with the heading bit: BAD_INPUT, and the estimate equals
    a run where those fixes carried no heading."""
    trace = sensors(4000, seed=7, gps_yaw_sd=GPS_YAW_SD)
    bad = trace[1].copy()
    ticks = [i for i in range(4000) if trace[2][i] & k.SENS_GPS_YAW]
    for i, v in zip(ticks[5:8], (np.nan, np.inf, 10.0)):
        bad[i, 18] = v
    out_bad, st_bad, _, _ = run(Estimator(), (trace[0], bad, trace[2]))
    upd = trace[2].copy()
    for i in ticks[5:8]:
        upd[i] &= ~np.uint32(k.SENS_GPS_YAW)
    out_ref, _, _, _ = run(Estimator(), (trace[0], trace[1], upd))
    for i in ticks[5:8]:
        assert st_bad[i] & k.EST_BAD_INPUT
    np.testing.assert_array_equal(out_bad, out_ref)


def test_complementary_filter_rejects_the_outlier_too():
    n = 12000
    k_out = _gps_ticks(sensors(n, noise=0.0))[80]

    def edit(gp, gv):
        gp[k_out] += [5.0, 0.0, 0.0]

    outs = []
    for trace in (sensors(n, noise=0.0), sensors(n, noise=0.0, gps_edit=edit)):
        est = Estimator()
        est.set_param("type", 1)
        outs.append(run(est, trace))
    assert np.max(outs[1][0][k_out:k_out + 2, 29]) > 1 and np.any(outs[1][1][k_out:k_out + 2] & k.EST_GPS_GLITCH)
    assert np.max(np.abs(outs[1][0][:, 0:3] - outs[0][0][:, 0:3])) < 1e-3


def test_switching_filter_type_in_flight_keeps_the_state():
    trace = sensors(16000, seed=1)
    est = Estimator()
    tus, sens, upd, tr = trace
    out1, _, _, _ = run(est, (tus[:8000], sens[:8000], upd[:8000]))
    est.set_param("type", 1)
    out2, st2, _, _ = run(est, (tus[8000:12000], sens[8000:12000], upd[8000:12000]))
    est.set_param("type", 0)
    out3, st3, _, _ = run(est, (tus[12000:], sens[12000:], upd[12000:]))
    assert np.linalg.norm(out2[0, 0:3] - out1[-1, 0:3]) < 0.005       # one tick of motion, no jump
    assert np.linalg.norm(out3[0, 0:3] - out2[-1, 0:3]) < 0.005
    assert np.all(st2 & k.EST_CF_ACTIVE) and not np.any(st3 & k.EST_CF_ACTIVE)
    pe = np.linalg.norm(out3[:, 0:3] - tr["pos"][12000:], axis=1)
    assert np.max(pe) < 0.05 and not np.any(st3 & k.EST_DIVERGED)


# ------------------------------------------------------------------ cost structure
def test_one_heavy_job_per_tick_and_the_schedule():
    """Covariance prediction every EKF_PRED_DIV ticks; GPS in two halves on two ticks; every
    sample fused once; never more than one heavy job in a tick (pred_div >= 2)."""
    trace = sensors(10000, seed=1)
    out, st, _, jobs = run(Estimator(), trace, jobs=True)
    names = {v: kk for kk, v in k.EST_JOBS.items()}
    count = {name: int(np.sum(jobs == names[name])) for name in names}
    assert count["predict"] == (len(jobs) - 1) // 4          # tick 0 aligns, then every 4th tick
    assert count["gps_vel"] == count["gps_pos"] == 100 - 1     # the first fix reset position and velocity
    assert count["mag"] == 1000 - 1           # the tick-0 sample aligned the yaw
    assert count["baro"] == 500
    # each GPS half runs within a few ticks of its sample
    g = _gps_ticks(trace)[1:]
    vel_ticks = np.flatnonzero(jobs == names["gps_vel"])
    assert np.all((vel_ticks - g >= 0) & (vel_ticks - g <= 3))


def test_step_creates_no_python_objects():
    est = Estimator()
    trace = sensors(2000, seed=1)
    tus, sens, upd = trace[:3]
    for i in range(100):
        est.step_packed(int(tus[i]), sens[i], int(upd[i]))
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for i in range(100, 2000):
        est.step_packed(int(tus[i]), sens[i], int(upd[i]))
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename") if s.size_diff > 0)
    assert grown < 4096


# ------------------------------------------------------------------ MCU cost (emulated Cortex-M4F)
SHIM = r"""
#include <stdint.h>
#include "pfc_est.h"
static pfc_est_state_t g_state; static pfc_est_params_t g_params;
static pfc_sens_t g_in; static pfc_est_output_t g_out;
uint32_t shim_info(uint32_t w) { return w == 0 ? (uint32_t)sizeof g_state : w == 1 ? 2u + sizeof g_in / 4u
                                      : w == 2 ? (uint32_t)(sizeof g_out / 4u) : 0u; }
void shim_init(void) { pfc_est_params_default(&g_params); pfc_est_reset(&g_state, &g_params); }
void *shim_state(void) { return &g_state; }
void *shim_params(void) { return &g_params; }
int32_t shim_job(void) { return g_state.job; }
void shim_tick(const void *in, void *out)
{
    const uint32_t *src = (const uint32_t *)in;
    uint64_t t = (uint64_t)src[0] | ((uint64_t)src[1] << 32);
    uint32_t *dst = (uint32_t *)&g_in;
    for (uint32_t i = 0; i < sizeof g_in / 4u; ++i) dst[i] = src[2 + i];
    (void)pfc_est_step(&g_state, &g_params, t, &g_in, &g_out);
    src = (const uint32_t *)&g_out; dst = (uint32_t *)out;
    for (uint32_t i = 0; i < sizeof g_out / 4u; ++i) dst[i] = src[i];
}
"""


@pytest.mark.mcu
def test_worst_tick_fits_the_cortex_m4f_budget(tmp_path):
    """The EKF on the emulated STM32F405 (lab.mcu cycle tables): every job's tick under 25,000
    cycles (15 % of the 1 kHz budget), the typical tick under 2,000; the CF's worst under 5,000."""
    support = pytest.importorskip("support.mcu")
    support.require_mcu_tools()
    import struct

    from lab.mcu.build import KernelSet, cext_dir, cross_build
    from lab.mcu.emulator import Counter, Machine
    from lab.mcu.targets import load_target
    (tmp_path / "shim_est.c").write_text(SHIM)
    src = cext_dir() / "src"
    ks = KernelSet("estimator", tuple(src / f for f in ("est_common.c", "est_ekf.c", "est_cf.c", "trig.c")),
                   tmp_path / "shim_est.c", (cext_dir() / "include",), "pfc_est_step", "f",
                   roots=("shim_params", "shim_job"))
    build = cross_build(load_target("stm32f405"), ks)
    assert build.warnings.strip() == ""
    trace = sensors(360, seed=1)          # 4 GPS samples, 36 mag, 18 baro, 90 predictions
    worst = {}
    for ptype, n in ((0.0, 360), (1.0, 160)):
        m, c = Machine(build, counting=True), Counter(build)
        m.write(m.call("shim_params"), struct.pack("<f", ptype))
        cycles = []
        for i in range(n):
            t = int(trace[0][i])
            words = struct.pack("<II", t & 0xFFFFFFFF, t >> 32) + trace[1][i].tobytes() + struct.pack("<I", int(trace[2][i]))
            _, tr, stack = m.traced_tick(words)
            cyc = c.profile(tr, stack, entry="shim_tick", count="pfc_est_step").cycles
            job = k.EST_JOBS[m.call("shim_job")]
            cycles.append(cyc)
            worst[(ptype, job)] = max(worst.get((ptype, job), 0), cyc)
        worst[(ptype, "median")] = int(np.median(cycles))
    print({f"{'CF' if t else 'EKF'} {j}": v for (t, j), v in sorted(worst.items())})
    assert max(v for (t, j), v in worst.items() if t == 0.0) < 25_000
    assert {"predict", "gps_vel", "gps_pos", "mag", "baro"} <= {j for (t, j) in worst if t == 0.0}
    assert worst[(0.0, "median")] < 2_000
    assert max(v for (t, j), v in worst.items() if t == 1.0) < 5_000
