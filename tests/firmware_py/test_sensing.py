"""The sensor frames across the HIL link: sim encoder -> wire -> the firmware's drivers.

Oracles: the geodesy's own closed forms (NED <-> lat/lon/alt about home, the ISA
pressure law and its inverse), the wire's quantisation steps (1e-7 deg, 1 mm,
1 cm/s, float32), and the HIL_SENSOR ``fields_updated`` convention.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from firmware_py.sensing import SENS_BARO, SENS_GPS, SENS_GPS_YAW, SENS_IMU, SENS_MAG, SensorInput
from prunefc.dialect import mavlink
from prunefc.geodesy import (
    EARTH_RADIUS_M,
    HOME_ALT_M,
    altitude_from_pressure,
    geodetic,
    ned_from_geodetic,
    pressure_hpa,
)
from prunefc.mavwire import Scanner
from sim_bridge.encoders import SensorEncoder

m = mavlink()
CLASSES = [m.MAVLink_hil_gps_message, m.MAVLink_hil_sensor_message, m.MAVLink_prunefc_hil_encoders_message]


@dataclass
class Fix:
    time_usec: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    vel_ned: tuple
    eph_m: float = 0.012
    epv_m: float = 0.031
    fix_type: int = 6
    satellites: int = 24
    yaw_deg: float | None = None


@dataclass
class Readings:
    time_usec: int
    gyro: tuple = (0.01, -0.02, 0.03)
    accel: tuple = (0.1, -0.2, -9.8)
    mag: tuple | None = None
    pressure_hpa: float | None = None
    temperature_c: float | None = None
    gps: Fix | None = None
    enc_lengths: tuple = (0.2, 0.21, 0.22, 0.23)
    enc_folds: tuple = (0.0, 0.1, -0.1, 0.2)


def _through_the_link(enc: SensorEncoder, r: Readings) -> list:
    """What the firmware's scanner yields for the encoder's bytes."""
    sc = Scanner(CLASSES)
    return [(mid, f) for mid, _, _, f in sc.feed(enc.frames(r))]


def test_geodesy_inverses_are_exact_to_float_rounding():
    for p in [(0.0, 0.0, 0.0), (123.4, -56.7, -8.9), (-1500.0, 2500.0, 30.0)]:
        assert ned_from_geodetic(*geodetic(*p)) == pytest.approx(p, abs=1e-9)
    for alt in (0.0, 488.0, 1234.5):
        assert altitude_from_pressure(pressure_hpa(alt)) == pytest.approx(alt, abs=1e-9)
    assert math.isnan(altitude_from_pressure(0.0)) and math.isnan(altitude_from_pressure(float("nan")))


def test_wire_fields_are_what_the_link_delivers_and_the_order_ends_with_the_encoders():
    enc_link, enc_inproc = SensorEncoder(m), SensorEncoder(m)
    lat, lon, alt = geodetic(3.21, -4.56, -7.89)
    r = Readings(5000, mag=(0.2, 0.01, 0.43), pressure_hpa=pressure_hpa(alt + 0.05), temperature_c=21.5,
                 gps=Fix(5000, lat, lon, alt, (1.23, -0.45, 0.06)))
    got = _through_the_link(enc_link, r)
    assert [mid for mid, _ in got] == [c.id for c in CLASSES]        # GPS, sensor, encoders (the trigger)
    assert got == enc_inproc.wire_fields(r)


def test_drivers_turn_the_wire_back_into_ned_within_its_quantisation():
    p_true = (3.21, -4.56, -7.89)
    v_true = (1.234, -0.456, 0.061)
    lat, lon, alt = geodetic(*p_true)
    r = Readings(5000, mag=(0.2, 0.01, 0.43), pressure_hpa=pressure_hpa(alt + 0.05), temperature_c=21.5,
                 gps=Fix(5000, lat, lon, alt, v_true))
    sens = SensorInput()
    for mid, f in _through_the_link(SensorEncoder(m), r):
        sens.feed(mid, f)
    assert sens.updated == SENS_IMU | SENS_MAG | SENS_BARO | SENS_GPS
    assert sens.complete_time == 5000
    # degE7 latitude: 1.1 cm steps; longitude 1.1 cm * cos(lat); altitude 1 mm; each rounded to nearest
    step_n = math.radians(1e-7) * EARTH_RADIUS_M
    assert abs(sens.gps_pos[0] - p_true[0]) <= step_n / 2 + 1e-6
    assert abs(sens.gps_pos[1] - p_true[1]) <= step_n / 2 + 1e-6
    assert abs(sens.gps_pos[2] - p_true[2]) <= 0.0005 + 1e-6
    assert np.allclose(sens.gps_vel, v_true, atol=0.005 + 1e-6)      # cm/s
    assert sens.gps_eph == pytest.approx(0.01, abs=1e-6) and sens.gps_epv == pytest.approx(0.03, abs=1e-6)  # cm
    # height above home from the static pressure (float32 pressure: well under a millimetre)
    assert float(sens.baro_alt) == pytest.approx(-p_true[2] + 0.05, abs=2e-3)
    assert np.array_equal(sens.gyro, np.float32(r.gyro)) and np.array_equal(sens.accel, np.float32(r.accel))
    assert np.array_equal(sens.mag, np.float32(r.mag))
    assert np.array_equal(sens.enc_lengths, np.float32(r.enc_lengths))
    assert np.array_equal(sens.enc_folds, np.float32(r.enc_folds))
    sens.consumed()
    assert sens.updated == 0


@pytest.mark.parametrize("yaw_deg,cdeg,rad", [(0.0, 36000, 0.0), (359.996, 36000, 0.0), (90.0, 9000, math.pi / 2),
                                              (180.0, 18000, math.pi), (270.0, 27000, -math.pi / 2),
                                              (12.346, 1235, math.radians(12.35)), (None, 0, None)])
def test_a_dual_antenna_heading_crosses_as_hil_gps_yaw_in_centidegrees(yaw_deg, cdeg, rad):
    """HIL_GPS.yaw: 0 means no heading, so north goes as 36000; the driver gives radians in
    (-pi, pi] and the SENS_GPS_YAW bit only when a heading came."""
    lat, lon, alt = geodetic(0.0, 0.0, 0.0)
    r = Readings(0, gps=Fix(0, lat, lon, alt, (0.0, 0.0, 0.0), yaw_deg=yaw_deg))
    sens = SensorInput()
    got = _through_the_link(SensorEncoder(m), r)
    for mid, f in got:
        sens.feed(mid, f)
    assert dict(got)[m.MAVLINK_MSG_ID_HIL_GPS][14] == cdeg
    if rad is None:
        assert sens.updated & (SENS_GPS | SENS_GPS_YAW) == SENS_GPS
    else:
        assert sens.updated & SENS_GPS_YAW
        assert float(sens.gps_yaw) == pytest.approx(rad, abs=1e-6)


def test_only_the_sensors_that_sampled_are_marked_updated():
    enc = SensorEncoder(m)
    sens = SensorInput()
    first = Readings(0, mag=(0.2, 0.0, 0.4), pressure_hpa=960.0)
    for mid, f in enc.wire_fields(first):
        sens.feed(mid, f)
    sens.consumed()
    later = Readings(1000, gyro=(0.5, 0.0, 0.0))            # IMU only: mag and baro fields repeat, bits clear
    fields = dict(enc.wire_fields(later))
    sensor = fields[m.MAVLINK_MSG_ID_HIL_SENSOR]
    assert sensor[14] == 0x3F and sensor[7:10] == tuple(float(np.float32(v)) for v in first.mag)
    for mid, f in fields.items():
        sens.feed(mid, f)
    assert sens.updated == SENS_IMU and sens.gyro[0] == np.float32(0.5)


def test_a_fix_worse_than_3d_and_a_bad_pressure_are_refused_and_counted():
    enc = SensorEncoder(m)
    sens = SensorInput()
    lat, lon, alt = geodetic(0.0, 0.0, 0.0)
    r = Readings(0, pressure_hpa=-1.0, gps=Fix(0, lat, lon, alt, (0.0, 0.0, 0.0), fix_type=2))
    for mid, f in enc.wire_fields(r):
        sens.feed(mid, f)
    assert sens.updated == SENS_IMU and sens.rejected == 2
    assert float(sens.baro_alt) == 0.0 and not sens.gps_pos.any()


def test_home_is_the_local_origin():
    lat, lon, alt = geodetic(0.0, 0.0, 0.0)
    assert alt == HOME_ALT_M
    assert ned_from_geodetic(lat, lon, alt) == (0.0, 0.0, 0.0)


def test_a_non_finite_encoder_reading_is_refused_and_the_last_good_one_kept():
    """One NaN in the allocation's inputs would be every rotor's command: the driver keeps the last arm state."""
    sens = SensorInput()
    sens.on_encoders((1000, 0.2, 0.21, 0.22, 0.23, 0.0, 0.1, -0.1, 0.2))
    good = (sens.enc_lengths.copy(), sens.enc_folds.copy())
    for bad in (math.nan, math.inf, -math.inf):
        sens.on_encoders((2000, 0.3, bad, 0.3, 0.3, 0.0, 0.0, 0.0, 0.0))
        sens.on_encoders((3000, 0.3, 0.3, 0.3, 0.3, 0.0, 0.0, bad, 0.0))
        assert np.array_equal(sens.enc_lengths, good[0]) and np.array_equal(sens.enc_folds, good[1])
        assert sens.t_encoders == 3000       # the tick still completes on the frame
    assert sens.rejected == 6
    sens.on_encoders((4000, 0.3, 0.3, 0.3, 0.3, 0.0, 0.0, 0.0, 0.0))
    assert np.allclose(sens.enc_lengths, 0.3) and sens.rejected == 6
