"""The firmware's sensor drivers: HIL sensor frames -> the estimator's inputs.

What a flight controller's drivers do with raw readings, done on the fields as
the HIL link delivers them (wire order, see ``prunefc.mavwire``): the IMU and
magnetometer in body axes as they are, the static pressure turned into height
above the local origin, the GNSS fix (degE7, mm, cm/s) turned into NED metres
about the same origin, the arm encoders as measured.  The in-process loop
feeds the same fields (``sim_bridge.encoders.SensorEncoder.wire_fields``), so
both paths give the estimator the same float32 numbers.

The local origin is the fixed home of ``prunefc.geodesy`` on both sides of the
link: setpoints in NED mean the same point to the plant and the firmware.
"""
from __future__ import annotations

import math

import numpy as np

from prunefc.dialect import mavlink
from prunefc.geodesy import HOME_ALT_M, altitude_from_pressure, ned_from_geodetic

_m = mavlink()
MSG_HIL_SENSOR = _m.MAVLINK_MSG_ID_HIL_SENSOR
MSG_HIL_GPS = _m.MAVLINK_MSG_ID_HIL_GPS
MSG_PRUNEFC_HIL_ENCODERS = _m.MAVLINK_MSG_ID_PRUNEFC_HIL_ENCODERS

#: the estimator's ``updated`` bits (cext/include/pfc_est.h)
SENS_IMU = 1
SENS_MAG = 2
SENS_BARO = 4
SENS_GPS = 8
SENS_GPS_YAW = 16

#: HIL_SENSOR.fields_updated groups that must all be set for a sample to count
_IMU_BITS = 0x3F
_MAG_BITS = 0x1C0
_ABS_PRESSURE_BIT = 0x200
#: a fix worse than 3D is not fused
_FIX_3D = 3

F32 = np.float32


class SensorInput:
    """The latest sensor readings as the estimator reads them: float32 buffers and the ``updated`` bits.

    ``updated`` says which readings are new since the estimator last ran;
    :meth:`consumed` clears it.  A tick is complete when the ``HIL_SENSOR``
    and ``PRUNEFC_HIL_ENCODERS`` of one time have both arrived.

    This class is the definition of the drivers.  ``firmware_py._cdrivers.CSensorInput``
    is its C twin (the same surface, the same float32 numbers, plus ``imu_tick`` for
    the in-process loop), tested frame by frame against it
    (tests/firmware_py/test_cdrivers.py); :func:`make_sensor_input` picks it when built.
    """

    def __init__(self) -> None:
        self.gyro = np.zeros(3, dtype=F32)
        self.accel = np.zeros(3, dtype=F32)
        self.mag = np.zeros(3, dtype=F32)
        self.baro_alt = F32(0.0)
        self.gps_pos = np.zeros(3, dtype=F32)
        self.gps_vel = np.zeros(3, dtype=F32)
        self.gps_eph = F32(0.0)
        self.gps_epv = F32(0.0)
        self.gps_yaw = F32(0.0)    # rad from true north, valid with SENS_GPS_YAW (a dual-antenna heading)
        self.enc_lengths = np.zeros(4, dtype=F32)
        self.enc_folds = np.zeros(4, dtype=F32)
        self.updated = 0
        self.t_sensor = -1
        self.t_encoders = -1
        self.rejected = 0          # readings refused (non-finite, no 3D fix)
        self.gps_raw: tuple | None = None   # the latest HIL_GPS wire fields as received (GPS_RAW_INT, status)

    _sample = None

    def bind(self, sample) -> None:
        """From now on write every reading straight into ``sample``, the estimator's own input struct
        (``OnboardEstimator.sens``), so that its step copies nothing; the readings so far go with them."""
        for name in ("gyro", "accel", "mag", "gps_pos", "gps_vel"):
            view = getattr(sample, name)
            view[:] = getattr(self, name)
            setattr(self, name, view)
        sample.baro_alt, sample.gps_eph = self.baro_alt, self.gps_eph
        sample.gps_epv, sample.gps_yaw = self.gps_epv, self.gps_yaw
        self._sample = sample

    @property
    def bound_to(self):
        """The estimator input struct this writes into (:meth:`bind`), or None."""
        return self._sample

    @property
    def complete_time(self) -> int:
        """The time of the latest complete tick of readings, or -1."""
        return self.t_sensor if self.t_sensor == self.t_encoders else -1

    def on_hil_sensor(self, f: tuple) -> None:
        """``HIL_SENSOR`` wire fields: time, acc[3], gyro[3], mag[3], abs, diff, alt, temp, fields_updated, id."""
        bits = f[14]
        if bits & _IMU_BITS == _IMU_BITS:
            self.accel[:] = f[1:4]
            self.gyro[:] = f[4:7]
            self.updated |= SENS_IMU
        if bits & _MAG_BITS == _MAG_BITS:
            self.mag[:] = f[7:10]
            self.updated |= SENS_MAG
        if bits & _ABS_PRESSURE_BIT:
            h = altitude_from_pressure(f[10]) - HOME_ALT_M
            if math.isfinite(h):
                self.baro_alt = F32(h)
                if self._sample is not None:
                    self._sample.baro_alt = self.baro_alt
                self.updated |= SENS_BARO
            else:
                self.rejected += 1
        self.t_sensor = f[0]

    def on_hil_gps(self, f: tuple) -> None:
        """``HIL_GPS`` wire fields: time, lat, lon, alt, eph, epv, vel, vn, ve, vd, cog, fix_type, sats, id, yaw."""
        self.gps_raw = f
        if f[11] < _FIX_3D:
            self.rejected += 1
            return
        self.gps_pos[:] = ned_from_geodetic(f[1] * 1e-7, f[2] * 1e-7, f[3] * 1e-3)
        self.gps_vel[:] = (f[7] * 0.01, f[8] * 0.01, f[9] * 0.01)
        self.gps_eph = F32(f[4] * 0.01)
        self.gps_epv = F32(f[5] * 0.01)
        self.updated |= SENS_GPS
        yaw_cdeg = f[14]
        if 0 < yaw_cdeg <= 36000:              # HIL_GPS.yaw: 0 unknown, 36000 north
            deg = (yaw_cdeg % 36000) * 0.01
            self.gps_yaw = F32(math.radians(deg - 360.0 if deg > 180.0 else deg))
            self.updated |= SENS_GPS_YAW
        if self._sample is not None:
            smp = self._sample
            smp.gps_eph, smp.gps_epv, smp.gps_yaw = self.gps_eph, self.gps_epv, self.gps_yaw

    def on_encoders(self, f: tuple) -> None:
        """``PRUNEFC_HIL_ENCODERS`` wire fields: time, length[4], fold[4].

        A non-finite reading is refused (counted in ``rejected``) and the last good one kept: the
        control allocation is built from these, and one NaN there would be every rotor's command.
        The tick still completes on this frame."""
        # one sum is non-finite iff some reading is (8 float32 magnitudes cannot overflow a double)
        if math.isfinite(sum(f[1:9])):
            self.enc_lengths[:] = f[1:5]
            self.enc_folds[:] = f[5:9]
        else:
            self.rejected += 1
        self.t_encoders = f[0]

    def feed(self, msgid: int, fields: tuple) -> bool:
        """Apply one frame's fields; True if it was a sensor frame."""
        if msgid == MSG_HIL_SENSOR:
            self.on_hil_sensor(fields)
        elif msgid == MSG_HIL_GPS:
            self.on_hil_gps(fields)
        elif msgid == MSG_PRUNEFC_HIL_ENCODERS:
            self.on_encoders(fields)
        else:
            return False
        return True

    def consumed(self) -> None:
        """The estimator has used the new readings."""
        self.updated = 0


def make_sensor_input() -> "SensorInput":
    """The drivers to run: the C twin ``firmware_py._cdrivers.CSensorInput`` when it is built and
    imports, else :class:`SensorInput` (both give the same numbers; the C one costs less a tick)."""
    try:
        from ._cdrivers import CSensorInput
    except ImportError:
        return SensorInput()
    return CSensorInput()
