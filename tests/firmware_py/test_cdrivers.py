"""The C sensor drivers (firmware_py._cdrivers.CSensorInput) against their definition, SensorInput.

Oracle: ``firmware_py.sensing.SensorInput``.  Both are bound to an estimator
struct of their own (``OnboardEstimator.sens``, as the firmware and lab/loop.py
bind them) and fed the same frames; after every frame the whole bound buffer,
the encoder arrays (as bytes), the counters and the times must be the same.
``imu_tick`` is checked against ``SensorEncoder.wire_fields`` fed to SensorInput.
"""
from __future__ import annotations

import math
import struct
import warnings

import numpy as np
import pytest

from firmware_py import sensing
from firmware_py.estimator import OnboardEstimator
from firmware_py.sensing import SensorInput
from prunefc.dialect import mavlink
from sim_bridge.encoders import SENSOR_BARO_BITS, SENSOR_IMU_BITS, SENSOR_MAG_BITS, SensorEncoder
from sim_bridge.sensor_models import SensorReadings

_cdrivers = pytest.importorskip("firmware_py._cdrivers")
CSensorInput = _cdrivers.CSensorInput

m = mavlink()
HIL_SENSOR = m.MAVLINK_MSG_ID_HIL_SENSOR
HIL_GPS = m.MAVLINK_MSG_ID_HIL_GPS
ENCODERS = m.MAVLINK_MSG_ID_PRUNEFC_HIL_ENCODERS

FLT_MAX = float(np.finfo(np.float32).max)
#: FLT_MAX + half an ulp: the least double that rounds to float32 inf (ties to even)
F32_OVERFLOW = struct.unpack("<d", struct.pack("<Q", 0x47EFFFFFF0000000))[0]
NAN_PAYLOAD = struct.unpack("<d", struct.pack("<Q", 0x7FF80000DEADBEEF))[0]
NEG_NAN = struct.unpack("<d", struct.pack("<Q", 0xFFF8000000000000))[0]
#: readings a driver must not mangle: non-finite, signed zero, float32 and double denormals, the float32 edge
EDGE_FLOATS = [math.nan, NEG_NAN, NAN_PAYLOAD, math.inf, -math.inf, 0.0, -0.0, 1e-40, -1e-45, 5e-324, 1e-310,
               FLT_MAX, -FLT_MAX, np.nextafter(F32_OVERFLOW, 0.0), F32_OVERFLOW, 1e39, -1e300, 1e308]
EDGE_PRESSURES = [0.0, -0.0, -1.0, math.nan, math.inf, -math.inf, 5e-324, 1e-300, 1e-40, 1e300, 3e38, FLT_MAX,
                  1013.25, 1.0]
EDGE_BITS = [0, 0x3F, 0x3E, 0x1F, 0x1C0, 0x180, 0x200, 0x3FF, 0x1FF, 0x23F, 0x3C0, 0x1FFF, 0xFFFFFFFF, 0x400]


@pytest.fixture(autouse=True)
def _quiet_casts():
    """numpy warns when a reading beyond float32 range becomes inf (the Python driver); that is the case under test."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def _pair():
    """A SensorInput and a CSensorInput, each bound to its own estimator's input struct."""
    ests = OnboardEstimator(), OnboardEstimator()
    drivers = SensorInput(), CSensorInput()
    for d, e in zip(drivers, ests):
        d.bind(e.sens)
    return drivers, ests


def _state(d, est) -> tuple:
    """Everything a driver leaves for the estimator and the firmware, the floats as bytes."""
    return (est.kernel.sens_buffer.tobytes(), d.enc_lengths.tobytes(), d.enc_folds.tobytes(), d.updated,
            d.t_sensor, d.t_encoders, d.rejected, d.gps_raw, d.complete_time,
            b"".join(np.float32(getattr(d, n)).tobytes() for n in ("baro_alt", "gps_eph", "gps_epv", "gps_yaw")),
            b"".join(getattr(d, n).tobytes() for n in ("gyro", "accel", "mag", "gps_pos", "gps_vel")))


def _assert_same(drivers, ests, what) -> None:
    a, b = (_state(d, e) for d, e in zip(drivers, ests))
    names = ("sens buffer", "enc_lengths", "enc_folds", "updated", "t_sensor", "t_encoders", "rejected",
             "gps_raw", "complete_time", "scalars", "vectors")
    for name, x, y in zip(names, a, b):
        assert x == y, f"{what}: {name} differs: {x!r} != {y!r}"


# --------------------------------------------------------------------------- random frames
class _Frames:
    """Random wire-field tuples of the three sensor frames, with the edge cases mixed in."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.t = 0

    def _float(self, scale: float, wire: bool) -> float:
        rng = self.rng
        if rng.random() < 0.08:
            x = float(EDGE_FLOATS[rng.integers(len(EDGE_FLOATS))])
        else:
            x = float(rng.normal(0.0, scale))
        # most frames as the link delivers them (float32 values), some arbitrary doubles (the in-process feed)
        return float(np.float32(x)) if wire else x

    def _time(self) -> int:
        if self.rng.random() < 0.9:
            self.t += 1000
        return self.t

    def sensor(self) -> tuple:
        rng = self.rng
        wire = rng.random() < 0.7
        acc = [self._float(10.0, wire) for _ in range(3)]
        gyro = [self._float(1.0, wire) for _ in range(3)]
        mag = [self._float(0.5, wire) for _ in range(3)]
        if rng.random() < 0.15:
            p = float(EDGE_PRESSURES[rng.integers(len(EDGE_PRESSURES))])
        else:
            p = float(rng.uniform(850.0, 1050.0))
        p = float(np.float32(p)) if wire else p
        u = rng.random()
        bits = (int(EDGE_BITS[rng.integers(len(EDGE_BITS))]) if u < 0.5 else
                int(rng.integers(0, 2**16)) if u < 0.8 else int(rng.integers(0, 2**32)))
        return (self._time(), *acc, *gyro, *mag, p, 0.0, self._float(100.0, wire), 15.0, bits, 0)

    def gps(self) -> tuple:
        rng = self.rng
        i = lambda lo, hi: int(rng.integers(lo, hi + 1))  # noqa: E731
        edge = rng.random() < 0.1
        lat = i(-900000000, 900000000) if edge else 473977420 + i(-200000, 200000)
        lon = i(-1800000000, 1800000000) if edge else 85455940 + i(-200000, 200000)
        alt = i(-2**31, 2**31 - 1) if edge else 488000 + i(-50000, 50000)
        yaw = int(rng.choice([0, 1, 17999, 18000, 18001, 35999, 36000, 36001, 65535, i(0, 65535)]))
        fix = int(rng.choice([0, 1, 2, 3, 3, 4, 5, 6, 6, 6]))
        return (self._time(), lat, lon, alt, i(0, 65535), i(0, 65535), i(0, 65535), i(-32768, 32767),
                i(-32768, 32767), i(-32768, 32767), i(0, 65535), fix, i(0, 255), 0, yaw)

    def encoders(self) -> tuple:
        rng = self.rng
        wire = rng.random() < 0.7
        vals = [self._float(0.2, wire) for _ in range(8)]
        if not wire and rng.random() < 0.05:
            vals[rng.integers(8)] = vals[rng.integers(8)] = 1e308   # finite readings whose sum overflows
        return (self.t, *vals)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_frame_streams_leave_the_same_bytes(seed):
    drivers, ests = _pair()
    frames = _Frames(seed)
    _assert_same(drivers, ests, "bound")
    for k in range(3000):
        u = frames.rng.random()
        if u < 0.45:
            mid, f = HIL_SENSOR, frames.sensor()
        elif u < 0.85:
            mid, f = ENCODERS, frames.encoders()
        elif u < 0.97:
            mid, f = HIL_GPS, frames.gps()
        else:
            mid, f = int(frames.rng.choice([0, 30, 24404, 116])), (1, 2, 3)   # not a sensor frame
        got = [d.feed(mid, f) for d in drivers]
        assert got[0] == got[1], (k, mid)
        _assert_same(drivers, ests, f"frame {k} (msg {mid}) {f}")
        if frames.rng.random() < 0.05:                 # the estimator runs on both and consumes
            for d, e in zip(drivers, ests):
                e.step(frames.t, d)
                d.consumed()
            assert ests[0].kernel.output_buffer.tobytes() == ests[1].kernel.output_buffer.tobytes()
            _assert_same(drivers, ests, f"after step at frame {k}")


def test_the_handlers_called_directly_agree_and_the_scalars_read_as_float32():
    drivers, ests = _pair()
    frames = _Frames(7)
    for k in range(500):
        for d in drivers:
            d.updated = 3 if k == 0 else d.updated      # updated is writable, as the attribute is
        f_s, f_g, f_e = frames.sensor(), frames.gps(), frames.encoders()
        for d in drivers:
            d.on_hil_sensor(f_s)
            d.on_hil_gps(f_g)
            d.on_encoders(list(f_e))                     # any sequence, not only a tuple
        _assert_same(drivers, ests, f"round {k}")
    for name in ("baro_alt", "gps_eph", "gps_epv", "gps_yaw"):
        assert isinstance(getattr(drivers[1], name), np.float32)


def test_bind_carries_the_readings_and_makes_the_struct_views_the_attributes():
    py, c = SensorInput(), CSensorInput()
    assert c.bound_to is None and c.t_sensor == -1 and c.t_encoders == -1 and c.complete_time == -1
    assert c.gps_raw is None and c.rejected == 0 and c.updated == 0
    f_s = (5000, 0.1, -0.2, -9.8, 0.01, 0.02, -0.03, 0.2, 0.01, 0.43, 955.5, 0.0, 500.0, 15.0, 0x3FF, 0)
    f_g = (5000, 473977420, 85455940, 489000, 120, 250, 300, 150, -20, 5, 0, 3, 12, 0, 9000)
    for d in (py, c):
        d.feed(HIL_SENSOR, f_s)
        d.feed(HIL_GPS, f_g)
    ests = OnboardEstimator(), OnboardEstimator()
    for d, e in zip((py, c), ests):
        d.bind(e.sens)
    _assert_same((py, c), ests, "after bind")
    for name in ("gyro", "accel", "mag", "gps_pos", "gps_vel"):
        assert getattr(c, name) is getattr(ests[1].sens, name)
    assert c.bound_to is ests[1].sens
    assert ests[1].sens.baro_alt == float(py.baro_alt) != 0.0
    # the estimator takes the bound driver as its own struct (no copy)
    assert ests[1].step(5000, c) == ests[0].step(5000, py)
    assert ests[0].kernel.output_buffer.tobytes() == ests[1].kernel.output_buffer.tobytes()


def test_an_unbound_driver_keeps_its_own_arrays():
    drivers = SensorInput(), CSensorInput()
    frames = _Frames(11)
    for _ in range(300):
        f = frames.sensor()
        for d in drivers:
            d.feed(HIL_SENSOR, f)
        a, b = drivers
        assert a.gyro.tobytes() == b.gyro.tobytes() and a.accel.tobytes() == b.accel.tobytes()
        assert a.mag.tobytes() == b.mag.tobytes() and np.float32(a.baro_alt) == np.float32(b.baro_alt) \
            or (np.isnan(a.baro_alt) and np.isnan(b.baro_alt))
        assert (a.updated, a.rejected, a.t_sensor) == (b.updated, b.rejected, b.t_sensor)


class _LooseSample:
    """An input struct without a float32 buffer: separate arrays and plain scalar attributes."""

    def __init__(self) -> None:
        self.gyro, self.accel, self.mag, self.gps_pos, self.gps_vel = (np.zeros(3, np.float32) for _ in range(5))
        self.baro_alt = self.gps_eph = self.gps_epv = self.gps_yaw = 0.0


def test_a_sample_without_a_buffer_gets_its_scalars_by_attribute():
    drivers, samples = (SensorInput(), CSensorInput()), (_LooseSample(), _LooseSample())
    for d, smp in zip(drivers, samples):
        d.bind(smp)
    frames = _Frames(5)
    for k in range(1500):
        u = frames.rng.random()
        mid, f = ((HIL_SENSOR, frames.sensor()) if u < 0.5 else (HIL_GPS, frames.gps()) if u < 0.7
                  else (ENCODERS, frames.encoders()))
        for d in drivers:
            d.feed(mid, f)
        a, b = samples
        for name in ("gyro", "accel", "mag", "gps_pos", "gps_vel"):
            assert getattr(drivers[1], name) is getattr(b, name)
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), (k, name)
        for name in ("baro_alt", "gps_eph", "gps_epv", "gps_yaw"):
            assert np.float32(getattr(a, name)).tobytes() == np.float32(getattr(b, name)).tobytes(), (k, name)
        assert (drivers[0].updated, drivers[0].rejected) == (drivers[1].updated, drivers[1].rejected)


def test_short_fields_are_refused():
    c = CSensorInput()
    with pytest.raises(IndexError):
        c.feed(HIL_SENSOR, (1, 2.0, 3.0))
    with pytest.raises(IndexError):
        c.on_encoders((1, 0.2))
    assert c.t_sensor == -1 and c.t_encoders == -1


def test_make_sensor_input_returns_the_c_drivers_when_built():
    assert type(sensing.make_sensor_input()) is CSensorInput


# --------------------------------------------------------------------------- imu_tick
def _readings(rng, t: int) -> SensorReadings:
    """Random readings of a tick without a GNSS fix (tuples or float64 arrays, as sensor suites give)."""
    def val(scale: float) -> float:
        if rng.random() < 0.03:
            return float(EDGE_FLOATS[rng.integers(len(EDGE_FLOATS))])
        return float(rng.normal(0.0, scale))

    def vec(n: int, scale: float):
        v = tuple(val(scale) for _ in range(n))
        return np.array(v) if rng.random() < 0.3 else v

    mag = vec(3, 0.5) if rng.random() < 0.2 else None
    if rng.random() < 0.1:
        pressure = None if rng.random() < 0.7 else float(rng.uniform(900.0, 1000.0))
    elif rng.random() < 0.1:
        pressure = float(EDGE_PRESSURES[rng.integers(len(EDGE_PRESSURES))])
    else:
        pressure = float(rng.uniform(900.0, 1000.0)) if rng.random() < 0.5 else None
    temp = None if rng.random() < 0.9 else (1e39 if rng.random() < 0.1 else float(rng.normal(15.0, 5.0)))
    return SensorReadings(t if rng.random() < 0.9 else np.int64(t), vec(3, 1.0), vec(3, 10.0), mag, pressure, temp,
                          None, vec(4, 0.2), vec(4, 0.2))


def _imu_tick(c, enc: SensorEncoder, r: SensorReadings) -> bool:
    """``imu_tick`` with the encoder's latched magnetometer and barometer, as the in-process loop calls it."""
    bits = enc._latch(r)
    p_hpa, _, temp = enc._baro
    return c.imu_tick(r.time_usec, r.accel, r.gyro, enc._mag, p_hpa, bits, r.enc_lengths, r.enc_folds, temp)


@pytest.mark.parametrize("seed", [0, 1])
def test_imu_tick_is_wire_fields_fed_to_the_python_drivers(seed):
    rng = np.random.default_rng(100 + seed)
    (py, c), ests = _pair()
    enc_py, enc_c = SensorEncoder(m), SensorEncoder(m)
    refused = 0
    for k in range(4000):
        r = _readings(rng, 1000 * k)
        try:
            fields = enc_py.wire_fields(r)
        except OverflowError:                    # struct refuses a value beyond float32: nothing is fed
            fields = None
        before = _state(c, ests[1])
        ok = _imu_tick(c, enc_c, r)
        if fields is None:
            refused += 1
            assert ok is False, f"tick {k}: imu_tick took what struct refuses: {r}"
            assert _state(c, ests[1]) == before, f"tick {k}: a refused tick changed the state"
        else:
            assert [mid for mid, _ in fields] == [HIL_SENSOR, ENCODERS]
            for mid, f in fields:
                py.feed(mid, f)
            assert ok is True, f"tick {k}: {r}"
        _assert_same((py, c), ests, f"tick {k}: {r}")
        if rng.random() < 0.3:
            for d in (py, c):
                d.consumed()
    assert refused > 20                           # the overflow edge was exercised


def test_imu_tick_overflow_edges_and_range_checks():
    c = CSensorInput()
    zero3, zero4 = (0.0, 0.0, 0.0), (0.0,) * 4
    bits = SENSOR_IMU_BITS | SENSOR_MAG_BITS | SENSOR_BARO_BITS
    args = lambda **kw: {**dict(t_usec=7, accel=zero3, gyro=zero3, mag=zero3, pressure_hpa=1000.0,  # noqa: E731
                                fields_updated=bits, enc_lengths=zero4, enc_folds=zero4), **kw}
    for kw in (dict(accel=(0.0, F32_OVERFLOW, 0.0)), dict(mag=(1e39, 0.0, 0.0)), dict(enc_folds=(0, 0, 0, -1e300)),
               dict(pressure_hpa=1e300), dict(temperature_c=1e39), dict(t_usec=-1), dict(t_usec=2**64),
               dict(fields_updated=2**32)):
        assert c.imu_tick(**args(**kw)) is False, kw
        assert (c.t_sensor, c.t_encoders, c.updated, c.rejected) == (-1, -1, 0, 0)
    # the largest double that rounds to FLT_MAX, inf and NaN pack fine
    assert c.imu_tick(**args(accel=(np.nextafter(F32_OVERFLOW, 0.0), math.inf, math.nan)))
    assert c.accel.tobytes() == np.array([FLT_MAX, math.inf, math.nan], dtype=np.float32).tobytes()
    assert c.t_sensor == c.t_encoders == c.complete_time == 7


def test_imu_tick_on_a_real_sensor_suite_matches_the_link_path():
    """The in-process loop's use: a flying plant's sensor suite, ``imu_tick`` on ticks without a fix."""
    from prunefc.airframe import load_airframe
    from sim_bridge.hil import make_plant, make_sensors

    af = load_airframe("paper")
    plants = make_plant("paper", "c", 0), make_plant("paper", "c", 0)
    suites = [make_sensors(p.airframe, None, 3) for p in plants]
    for s, p in zip(suites, plants):
        p.reset(position_ned=(0.0, 0.0, -2.0), on_ground=False)
        s.reset(p)
    (py, c), ests = _pair()
    enc_py, enc_c = SensorEncoder(m), SensorEncoder(m)
    fixes = 0
    for k in range(600):
        r_py, r_c = suites[0].sample(plants[0]), suites[1].sample(plants[1])
        for mid, f in enc_py.wire_fields(r_py):
            py.feed(mid, f)
        if r_c.gps is not None:
            fixes += 1
            for mid, f in enc_c.wire_fields(r_c):
                c.feed(mid, f)
        else:
            assert _imu_tick(c, enc_c, r_c)
        _assert_same((py, c), ests, f"tick {k}")
        for d, e in zip((py, c), ests):
            e.step(r_py.time_usec, d)
            d.consumed()
        assert ests[0].kernel.output_buffer.tobytes() == ests[1].kernel.output_buffer.tobytes()
        speed = af.hover_speed * (1.0 + 0.02 * math.sin(0.01 * k))
        for p in plants:
            p.step([speed] * 4, [0.2] * 4, [0.0] * 4)
    assert fixes > 0
