"""firmware_py.estimator: the parameter rows reach the C estimator, the wrapper's tick contract."""
from __future__ import annotations

import math
import tracemalloc
from types import SimpleNamespace

import numpy as np
import pytest

from firmware_py import params as P

kernels = pytest.importorskip("cext._kernels", reason="cext not built (make setup)")
from firmware_py.estimator import PARAM_FIELDS, OnboardEstimator, param_vector  # noqa: E402

F32 = np.float32
G = 9.80665
MAG = np.array([0.216, 0.0, 0.424], F32)


def test_every_estimator_row_is_a_c_field_with_the_c_default():
    """Two transcriptions of the defaults (the table, pfc_est_params_default) agree, and every C
    field but the fixed tick period has a row."""
    c_defaults = dict(zip(kernels.EST_PARAM_NAMES, kernels.est_default_params()))
    assert set(PARAM_FIELDS.values()) == set(kernels.EST_PARAM_NAMES) - {"dt"}
    for name, field in PARAM_FIELDS.items():
        if name == "EST_GRAVITY":
            # the table's 0 means "the airframe's gravity" (resolved by the core); the C keeps the standard g
            assert P.PARAMS[name].default == 0.0 and c_defaults[field] == pytest.approx(G)
            continue
        assert P.PARAMS[name].default == pytest.approx(float(c_defaults[field]), rel=1e-6), name
        assert len(name) <= P.MAX_NAME
    assert P.PARAMS["EST_TYPE"].integer and P.PARAMS["EKF_PRED_DIV"].integer and P.PARAMS["EKF_BARO_FUSE"].integer


def test_the_core_gives_the_estimator_the_airframes_gravity_unless_set():
    from firmware_py.core import FlightCore
    from prunefc.airframe import load_airframe
    af = load_airframe("paper")
    core = FlightCore(af)
    assert core.get_param("EST_GRAVITY") == 0.0
    assert core.estimator.params()["g"] == pytest.approx(af.g) and af.g != pytest.approx(G)
    assert core.set_param("EST_GRAVITY", 9.81)
    assert core.estimator.params()["g"] == pytest.approx(9.81)


def test_param_vector_takes_the_rows_present_and_keeps_dt():
    v = dict(P.preset())
    v["EKF_GPS_DELAY"] = 0.12
    v["CF_POS_W"] = 2.0
    vec = param_vector(v)
    idx = kernels.EST_PARAM_INDEX
    assert vec[idx["gps_delay"]] == pytest.approx(0.12) and vec[idx["cf_pos_w"]] == pytest.approx(2.0)
    assert vec[idx["dt"]] == pytest.approx(0.001)
    assert np.array_equal(param_vector({}), param_vector(None))


def _sample(updated=1 | 2 | 4 | 8):
    return SimpleNamespace(gyro=np.array([0.01, -0.02, 0.005], F32), accel=np.array([0.1, 0.0, -G], F32),
                           mag=MAG.copy(), baro_alt=F32(0.05), gps_pos=np.array([0.01, 0.0, -0.02], F32),
                           gps_vel=np.zeros(3, F32), gps_eph=F32(0.015), gps_epv=F32(0.025), gps_yaw=F32(0.02),
                           updated=updated)


def test_the_three_input_forms_give_the_same_estimate():
    """sens as an object with attributes (SensorInput), as the wrapper's own input views, packed."""
    outs = []
    for form in ("object", "views", "packed"):
        est = OnboardEstimator(P.preset())
        for i in range(300):
            s = _sample(1 | (2 if i % 10 == 0 else 0) | (4 if i % 20 == 0 else 0) | (8 | 16 if i % 100 == 50 else 0))
            if form == "object":
                est.step(i * 1000, s)
            elif form == "views":
                v = est.sens
                v.gyro[:], v.accel[:], v.mag[:] = s.gyro, s.accel, s.mag
                v.gps_pos[:], v.gps_vel[:] = s.gps_pos, s.gps_vel
                v.baro_alt, v.gps_eph, v.gps_epv, v.updated = s.baro_alt, s.gps_eph, s.gps_epv, s.updated
                v.gps_yaw = s.gps_yaw
                est.step(i * 1000, v)
            else:
                packed = np.concatenate([s.gyro, s.accel, s.mag, [s.baro_alt], s.gps_pos, s.gps_vel,
                                         [s.gps_eph, s.gps_epv, s.gps_yaw], [s.updated]]).astype(F32)
                est.step(i * 1000, packed)
        outs.append(np.concatenate([est.pos, est.vel, est.quat, est.omega, est.gyro_bias, est.accel_bias]))
    assert np.array_equal(outs[0], outs[1]) and np.array_equal(outs[0], outs[2])


def test_first_tick_healthy_and_report_shape():
    est = OnboardEstimator(P.preset())
    assert not est.healthy                         # nothing seen yet
    st = est.step(0, _sample(1 | 2))
    assert est.healthy and est.aligned and st == est.status
    flags, ratios, acc = est.report()
    assert flags == st and len(ratios) == 4 and len(acc) == 2
    assert acc[0] == pytest.approx(math.sqrt(2) * 0.03, rel=1e-5) and acc[1] == pytest.approx(0.03, rel=1e-5)
    assert flags & 0xFFFF == flags & 0x0C3F        # MAVLink part: validity bits (+ glitch/accel error)


def test_set_params_changes_the_filter_without_a_reset():
    est = OnboardEstimator(P.preset())
    for i in range(200):
        est.step(i * 1000, _sample(1 | (8 if i % 100 == 50 else 0)))
    pos = est.pos.copy()
    v = dict(P.preset())
    v["EKF_GPS_DELAY"] = 0.2
    v["EST_TYPE"] = 1
    est.set_params(v)
    assert est.params()["gps_delay"] == pytest.approx(0.2)
    est.step(200_000, _sample(1))
    assert np.linalg.norm(est.pos - pos) < 1e-3 and est.status & kernels.EST_CF_ACTIVE
    est.reset()
    assert not est.healthy


def test_diverged_is_not_healthy():
    est = OnboardEstimator(P.preset())
    est.step(0, _sample(1 | 2))
    est.kernel.nominal[4] = np.nan
    est.step(1000, _sample(1))
    assert est.diverged and not est.healthy and np.all(np.isfinite(est.pos))


def test_the_wrapper_tick_creates_no_python_objects():
    est = OnboardEstimator(P.preset())
    s = _sample(1)
    for i in range(100):
        est.step(i * 1000, s)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for i in range(100, 5000):
        s.updated = 1 | (8 if i % 100 == 50 else 0)
        est.step(i * 1000, s)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    assert sum(d.size_diff for d in after.compare_to(before, "filename") if d.size_diff > 0) < 4096


def test_the_drivers_sensor_input_is_accepted():
    """firmware_py.sensing.SensorInput (the HIL drivers' buffers) feeds step() as it is."""
    sensing = pytest.importorskip("firmware_py.sensing")
    s = sensing.SensorInput()
    s.accel[:] = [0.0, 0.0, -G]
    s.mag[:] = MAG
    s.updated = sensing.SENS_IMU | sensing.SENS_MAG
    est = OnboardEstimator(P.preset())
    est.step(0, s)
    assert est.healthy and est.aligned
