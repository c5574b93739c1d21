"""Plant state and sensor readings -> MAVLink bytes, for both of the sim's links.

:class:`StateEncoder` packs the three truth frames the firmware gets each tick
(for logs, metrics and the ``truth`` state source), three ways that give the
same bytes (C, plain Python, and the reference through ``prunefc.hilcodec``);
:class:`SensorEncoder` packs what the sensors read (``HIL_GPS`` when a fix is
due, ``HIL_SENSOR``, ``PRUNEFC_HIL_ENCODERS``), the frames the firmware flies
on, and gives the in-process loop the very field values the firmware unpacks;
:class:`ReportEncoder` packs the plant report sent to control-port peers.
"""
from __future__ import annotations

import math
import struct
import sys

import numpy as np

from prunefc import hilcodec
from prunefc.mavwire import Framer, Layout

from .sensors import (
    COS_HOME_LAT,
    EARTH_RADIUS_M,
    HOME_ALT_M,
    HOME_LAT_DEG,
    HOME_LON_DEG,
    geodetic,
    ground_speed_cm,
)
from prunefc.geodesy import altitude_from_pressure

#: the sim's MAVLink identity, on the HIL link and the control port alike
SIM_SYSID = 1
SIM_COMPID = 25          # MAV_COMP_ID_USER1: the plant is not an autopilot component

_F32x6 = struct.Struct("<6f")
_INF = math.inf
_K_MG = 1000.0 / 9.80665   # m/s^2 -> milli-g (HIL_STATE_QUATERNION's accelerations)


def _clip_int(value: float, lo: int, hi: int) -> int:
    """Round half away from zero, clipped to ``[lo, hi]``; non-finite -> 0."""
    if not -_INF < value < _INF:      # NaN or infinite
        return 0
    v = int(value + 0.5) if value >= 0 else -int(-value + 0.5)
    return lo if v < lo else hi if v > hi else v


def _c_packer(enc: "StateEncoder"):
    """``sim_bridge._hilwire.pack_state`` set up for ``enc``, or None (not built, or it disagrees with Python).

    The C packer is checked once against the Python path on a sample tilted,
    moving state; on any difference the sim says so and stays in Python.
    """
    try:
        from . import _hilwire
    except ImportError:
        return None
    m = enc.m
    classes = (m.MAVLink_hil_state_quaternion_message, m.MAVLink_prunefc_hil_state_message,
               m.MAVLink_prunefc_hil_truth_message)
    if [c.unpacker.size for c in classes] != [64, 64, 32]:
        return None                                   # a dialect whose layout the C does not know
    _hilwire.configure(HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M, EARTH_RADIUS_M, COS_HOME_LAT, 180.0 / math.pi,
                       _K_MG, [c.id for c in classes], [c.crc_extra for c in classes],
                       sys.byteorder == "little")

    class Sample:                                     # a plant-like state with every field non-trivial
        time_usec = 123_456_789
        state = np.array([12.3, -45.6, -7.8, 1.25, -2.5, 0.75, 0.9, 0.1, -0.2, 0.3, 0.5, -1.5, 2.5, 800, 810, 820, 830.])
        arm_lengths = np.array([0.15, 0.18, 0.21, 0.25])
        fold_angles = np.array([0.3, -0.2, 0.0, 0.7])
        accel_body = np.array([0.4, -0.3, -9.9])

        def disturbance(self):
            return np.array([1.5, -2.5, 0.25]), np.array([0.01, -0.02, 0.03])

    plant = Sample()
    plant.state[6:10] /= np.linalg.norm(plant.state[6:10])
    force, moment = plant.disturbance()
    got = _hilwire.pack_state(plant.time_usec, 7, enc.framer.sysid, enc.framer.compid, plant.state,
                              plant.arm_lengths, plant.fold_angles,
                              plant.accel_body, force, moment)
    ref = StateEncoder(m, enc.framer.sysid, enc.framer.compid, use_c=False)
    ref.framer.seq = 7
    if got != ref.frames_python(plant):
        print("sim: the C state packer disagrees with the Python one on this host; using Python", file=sys.stderr)
        return None
    return _hilwire.pack_state


class StateEncoder:
    """Packs the plant's true state at ``t_k`` into the three truth frames, as one bytes object.

    :meth:`frames` is the per-tick path: ``sim_bridge._hilwire`` (C, built with
    the other Cython modules) when available, else :meth:`frames_python`: the
    plant's arrays are read once and
    turned into Python floats with one ``tolist`` each, and the four frames are
    packed with precomputed layouts (:class:`prunefc.mavwire.Layout`) into one
    preallocated buffer.  The float32 rounding of ``prunefc.hilcodec`` (what the
    in-process loop sees) is done by ``struct``'s ``f`` fields themselves, which
    round exactly as numpy's float32 cast does; only position and velocity,
    which also feed integer and derived fields, are rounded explicitly.
    :meth:`frames_reference` is the plain version through ``hilcodec`` and
    per-message encoders; all three give the same bytes (tests/sim_bridge/test_hil.py).
    The C packer hands any edge case (a non-finite value, a value beyond float32
    range) to :meth:`frames_python`, which hands a state beyond float32 range
    (``struct`` refuses what numpy turns into inf) to :meth:`frames_reference`.
    """

    def __init__(self, mav_module, sysid: int = SIM_SYSID, compid: int = SIM_COMPID, use_c: bool = True) -> None:
        self.m = mav_module
        self.framer = Framer(sysid, compid)
        classes = (mav_module.MAVLink_hil_state_quaternion_message, mav_module.MAVLink_prunefc_hil_state_message,
                   mav_module.MAVLink_prunefc_hil_truth_message)
        self._hsq, self._state, self._truth = (self.framer.encoder(c) for c in classes)
        self._layouts = tuple(Layout(c) for c in classes)
        self._buf = bytearray(sum(lay.max_frame for lay in self._layouts))
        self._c = _c_packer(self) if use_c else None

    def frames(self, plant) -> bytes:
        """``HIL_STATE_QUATERNION + PRUNEFC_HIL_STATE + PRUNEFC_HIL_TRUTH`` at the plant's time."""
        if self._c is not None:
            views = plant.views() if hasattr(plant, "views") else None
            if views is not None:             # the C engine's arrays in place
                x, lengths, folds, acc, force, moment = views
            else:
                force, moment = plant.disturbance()
                x, lengths, folds, acc = plant.state, plant.arm_lengths, plant.fold_angles, plant.accel_body
            try:
                data = self._c(plant.time_usec, self.framer.seq, self.framer.sysid, self.framer.compid, x,
                               lengths, folds, acc, force, moment)
            except (ValueError, TypeError):   # arrays not contiguous float64 (a plant-like object of another kind)
                data = None
            if data is not None:
                self.framer.seq = (self.framer.seq + 3) & 0xFF
                return data
        return self.frames_python(plant)

    def frames_python(self, plant) -> bytes:
        """:meth:`frames` in Python: plain floats and precomputed layouts (no C packer, or an edge case)."""
        x = plant.state.tolist()                  # [p, v, q, omega, n], float64
        try:
            p32v32 = _F32x6.unpack(_F32x6.pack(*x[0:6]))   # the float32 position and velocity the firmware gets
        except OverflowError:
            return self.frames_reference(plant)
        t = plant.time_usec
        px, py, pz, vx, vy, vz = p32v32
        qw, qx, qy, qz, wx, wy, wz = x[6:13]
        ax, ay, az = acc = plant.accel_body.tolist()
        force, moment = plant.disturbance()
        lat, lon, alt = geodetic(px, py, pz)
        speed_cm = ground_speed_cm(vx, vy, vz)
        hsq = (t, qw, qx, qy, qz, wx, wy, wz,
               _clip_int(lat * 1e7, -900000000, 900000000), _clip_int(lon * 1e7, -1800000000, 1800000000),
               _clip_int(alt * 1000.0, -2**31, 2**31 - 1),
               _clip_int(vx * 100, -32768, 32767), _clip_int(vy * 100, -32768, 32767),
               _clip_int(vz * 100, -32768, 32767), speed_cm, speed_cm,
               _clip_int(ax * _K_MG, -32768, 32767), _clip_int(ay * _K_MG, -32768, 32767),
               _clip_int(az * _K_MG, -32768, 32767))
        state = (t, *p32v32, *plant.arm_lengths.tolist(), *plant.fold_angles.tolist())
        truth = (t, *force.tolist(), *moment.tolist())
        buf, pack, (l_hsq, l_state, l_truth) = self._buf, self.framer.pack_into, self._layouts
        seq = self.framer.seq
        try:
            n = pack(buf, 0, l_hsq, hsq)
            n = pack(buf, n, l_state, state)
            n = pack(buf, n, l_truth, truth)
        except OverflowError:              # a float beyond float32 range: numpy makes it inf, struct refuses
            self.framer.seq = seq
            return self.frames_reference(plant)
        return bytes(buf[:n])

    def frames_reference(self, plant) -> bytes:
        """The same three frames through ``prunefc.hilcodec`` and per-message encoders (the oracle of :meth:`frames`)."""
        t = plant.time_usec
        x = plant.state                       # one copy of [p, v, q, omega, n]
        pos, vel, quat, omega, lengths, folds = hilcodec.measurement_from_plant(
            x[0:3], x[3:6], x[6:10], x[10:13], plant.arm_lengths, plant.fold_angles)
        px, py, pz = pos.tolist()
        vx, vy, vz = vel.tolist()
        wx, wy, wz = omega.tolist()
        ax, ay, az = plant.accel_body.tolist()
        force, moment = plant.disturbance()
        lat, lon, alt = geodetic(px, py, pz)
        speed_cm = ground_speed_cm(vx, vy, vz)
        return b"".join((
            self._hsq(t, quat.tolist(), wx, wy, wz,
                      _clip_int(lat * 1e7, -900000000, 900000000), _clip_int(lon * 1e7, -1800000000, 1800000000),
                      _clip_int(alt * 1000.0, -2**31, 2**31 - 1),
                      _clip_int(vx * 100, -32768, 32767), _clip_int(vy * 100, -32768, 32767),
                      _clip_int(vz * 100, -32768, 32767), speed_cm, speed_cm,
                      _clip_int(ax * _K_MG, -32768, 32767), _clip_int(ay * _K_MG, -32768, 32767),
                      _clip_int(az * _K_MG, -32768, 32767)),
            self._state(t, (px, py, pz), (vx, vy, vz), lengths.tolist(), folds.tolist()),
            self._truth(t, force.tolist(), moment.tolist()),
        ))


#: HIL_SENSOR.fields_updated bits (MAVLink HIL_SENSOR_UPDATED_FLAGS): accel + gyro, magnetometer, barometer
SENSOR_IMU_BITS = 0x3F
SENSOR_MAG_BITS = 0x1C0
SENSOR_BARO_BITS = 0x200 | 0x800 | 0x1000      # abs pressure, pressure altitude, temperature
_GPS_COG_UNKNOWN = 65535


class SensorEncoder:
    """What the sensors read at one tick -> ``HIL_GPS`` (when a fix is due), ``HIL_SENSOR``, ``PRUNEFC_HIL_ENCODERS``.

    As PX4's simulators do, ``HIL_SENSOR`` goes every tick with the IMU and
    carries the magnetometer and barometer only in the ticks they sampled, said
    by ``fields_updated``; between samples their fields repeat the last reading.
    The order (GPS first, encoders last) lets the firmware run its tick on the
    encoders frame.  :meth:`wire_fields` is what the in-process loop feeds the
    firmware's decoder: each message's fields packed and unpacked with its own
    ``struct``, exactly what the link delivers.
    """

    def __init__(self, mav_module, sysid: int = SIM_SYSID, compid: int = SIM_COMPID, use_c: bool = True) -> None:
        self.m = mav_module
        self.framer = Framer(sysid, compid)
        self._classes = (mav_module.MAVLink_hil_gps_message, mav_module.MAVLink_hil_sensor_message,
                         mav_module.MAVLink_prunefc_hil_encoders_message)
        self._l_gps, self._l_sensor, self._l_enc = (Layout(c) for c in self._classes)
        self._buf = bytearray(sum(lay.max_frame for lay in (self._l_gps, self._l_sensor, self._l_enc)))
        self._mag = (0.0, 0.0, 0.0)
        self._baro = (0.0, 0.0, 15.0)          # pressure hPa, pressure altitude m, temperature degC
        self._c = _c_sensor_packer(mav_module) if use_c else None

    def _latch(self, r) -> int:
        """Latch the slow sensors' new readings (repeated between samples); the tick's ``fields_updated``."""
        bits = SENSOR_IMU_BITS
        if r.mag is not None:
            self._mag = tuple(r.mag)
            bits |= SENSOR_MAG_BITS
        if r.pressure_hpa is not None:
            alt = altitude_from_pressure(r.pressure_hpa)
            self._baro = (r.pressure_hpa, alt if math.isfinite(alt) else 0.0,
                          15.0 if r.temperature_c is None else r.temperature_c)
            bits |= SENSOR_BARO_BITS
        return bits

    def values(self, r) -> list[tuple]:
        """``(layout, declared-order field values)`` of the tick's messages for readings ``r``."""
        bits = self._latch(r)
        t = r.time_usec
        p_hpa, p_alt, temp = self._baro
        out = []
        if r.gps is not None:
            out.append((self._l_gps, gps_fields(t, r.gps)))
        out.append((self._l_sensor, (t, *r.accel, *r.gyro, *self._mag, p_hpa, 0.0, p_alt, temp, bits, 0)))
        out.append((self._l_enc, (t, *r.enc_lengths, *r.enc_folds)))
        return out

    def frames(self, r) -> bytes:
        """The tick's sensor frames as one bytes object (in the encoder's own sequence).

        ``HIL_SENSOR`` and the encoders go through ``sim_bridge._hilwire.pack_sensors`` (C, the same
        bytes) when it is built; a GNSS fix, and any reading the C leaves to Python, through
        :meth:`frames_python`.
        """
        c = self._c
        if c is None or r.gps is not None:
            return self.frames_python(r)
        fr = self.framer
        mag_before, baro_before = self._mag, self._baro
        bits = self._latch(r)
        p_hpa, p_alt, temp = self._baro
        data = c(r.time_usec, fr.seq, fr.sysid, fr.compid, tuple(r.accel), tuple(r.gyro), self._mag, p_hpa, p_alt,
                 temp, bits, tuple(r.enc_lengths), tuple(r.enc_folds))
        if data is None:
            self._mag, self._baro = mag_before, baro_before     # frames_python latches them again
            return self.frames_python(r)
        fr.seq = (fr.seq + 2) & 0xFF
        return data

    def frames_python(self, r) -> bytes:
        """:meth:`frames` packed in Python with the dialect's own layouts (the definition of the bytes)."""
        buf, pack, n = self._buf, self.framer.pack_into, 0
        for layout, vals in self.values(r):
            n = pack(buf, n, layout, vals)
        return bytes(buf[:n])

    def drive(self, r, drivers) -> bool:
        """Hand a tick without a GNSS fix straight to C drivers (``firmware_py._cdrivers.CSensorInput``):
        their ``imu_tick`` leaves them as :meth:`wire_fields` fed to them would, without building the fields.
        False (nothing fed) for a tick with a fix, drivers without ``imu_tick``, or readings the wire
        would refuse: the caller then feeds :meth:`wire_fields`."""
        tick = getattr(drivers, "imu_tick", None)
        if r.gps is not None or tick is None:
            return False
        bits = self._latch(r)           # latching again on the fallback path gives the same values
        p_hpa, _alt, temp = self._baro
        return tick(r.time_usec, r.accel, r.gyro, self._mag, p_hpa, bits, r.enc_lengths, r.enc_folds, temp)

    def wire_fields(self, r) -> list[tuple[int, tuple]]:
        """``(msgid, wire-order fields)`` as the firmware's HIL scanner yields them for :meth:`frames`."""
        out = []
        for layout, vals in self.values(r):
            st = layout.struct
            out.append((layout.msgid, st.unpack(st.pack(*layout.to_wire(vals)))))
        return out


def _c_sensor_packer(m):
    """``sim_bridge._hilwire.pack_sensors`` configured for the dialect ``m``, or None (not built, another layout)."""
    try:
        from . import _hilwire
    except ImportError:
        return None
    classes = (m.MAVLink_hil_sensor_message, m.MAVLink_prunefc_hil_encoders_message)
    if [c.unpacker.format for c in classes] != ["<Q" + "f" * 13 + "IB", "<Q4f4f"]:
        return None                                   # a layout the C does not know
    _hilwire.configure_sensors([c.id for c in classes], [c.crc_extra for c in classes], sys.byteorder == "little")
    return _hilwire.pack_sensors


def gps_fields(t_usec: int, fix) -> tuple:
    """``HIL_GPS`` in declared order for a :class:`sim_bridge.sensor_models.GpsFix` sent at ``t_usec``.

    Position as degE7 / mm, velocity in cm/s, accuracies in cm, as a receiver
    driver reports them (so the wire quantisation of ~1 cm is part of the GNSS
    error the firmware sees); ``time_usec`` is the time the fix is delivered,
    its age is the receiver's latency, which the estimator knows as a parameter.
    """
    vn, ve, vd = fix.vel_ned
    speed = min(65535, int(math.hypot(vn, ve) * 100.0 + 0.5))
    cog = int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000 if speed else _GPS_COG_UNKNOWN
    return (t_usec, int(fix.fix_type),
            _clip_int(fix.lat_deg * 1e7, -900000000, 900000000), _clip_int(fix.lon_deg * 1e7, -1800000000, 1800000000),
            _clip_int(fix.alt_m * 1000.0, -2**31, 2**31 - 1),
            _clip_int(fix.eph_m * 100.0, 0, 65535), _clip_int(fix.epv_m * 100.0, 0, 65535), speed,
            _clip_int(vn * 100.0, -32768, 32767), _clip_int(ve * 100.0, -32768, 32767),
            _clip_int(vd * 100.0, -32768, 32767), cog, int(fix.satellites), 0, _yaw_cdeg(getattr(fix, "yaw_deg", None)))


def _yaw_cdeg(yaw_deg: float | None) -> int:
    """``HIL_GPS.yaw``: centidegrees from true north, 0 for "no heading", so north is sent as 36000."""
    if yaw_deg is None:
        return 0
    c = int(round(yaw_deg * 100.0)) % 36000
    return c if c else 36000


class ReportEncoder:
    """The plant report for control-port peers: ``PRUNEFC_HIL_STATE + PRUNEFC_HIL_TRUTH`` (position, arms, truth).

    Packed in the sequence of the control link's pymavlink instance ``mav``, which
    the link's other messages (heartbeats, acks, status texts) share.
    """

    def __init__(self, mav_module, mav) -> None:
        self.m = mav_module
        self.mav = mav
        self._framer = Framer(mav.srcSystem, mav.srcComponent)
        self._state = self._framer.encoder(mav_module.MAVLink_prunefc_hil_state_message)
        self._truth = self._framer.encoder(mav_module.MAVLink_prunefc_hil_truth_message)

    def messages(self, plant) -> list:
        """The report as pymavlink messages, through ``prunefc.hilcodec``'s float32 rounding."""
        pos, vel, _, _, lengths, folds = hilcodec.measurement_from_plant(
            plant.position_ned, plant.velocity_ned, plant.quaternion, plant.omega_body, plant.arm_lengths,
            plant.fold_angles)
        force, moment = plant.disturbance()
        return [self.m.MAVLink_prunefc_hil_state_message(plant.time_usec, pos.tolist(), vel.tolist(),
                                                         lengths.tolist(), folds.tolist()),
                self.m.MAVLink_prunefc_hil_truth_message(plant.time_usec, np.asarray(force, np.float32).tolist(),
                                                         np.asarray(moment, np.float32).tolist())]

    def datagram(self, plant) -> bytes:
        """:meth:`messages` as one datagram of two frames, packed with :mod:`prunefc.mavwire` (the periodic report).

        Same bytes as packing :meth:`messages` with pymavlink (struct's float32 fields round as hilcodec
        does), in the control link's own sequence; beyond float32 range it falls back to that path.
        """
        fr = self._framer
        fr.seq = self.mav.seq
        x = plant.state.tolist()
        force, moment = plant.disturbance()
        try:
            data = (self._state(plant.time_usec, x[0:3], x[3:6], plant.arm_lengths.tolist(),
                                plant.fold_angles.tolist())
                    + self._truth(plant.time_usec, force.tolist(), moment.tolist()))
        except OverflowError:
            return b"".join(msg.pack(self.mav) for msg in self.messages(plant))
        self.mav.seq = fr.seq
        return data
