"""The firmware's sensor drivers in C: a twin of :class:`firmware_py.sensing.SensorInput`.

``SensorInput`` (Python) is the definition; :class:`CSensorInput` does the same
on the same wire fields and leaves the same float32 numbers, ``updated`` bits,
times and counters, with the per-tick frames (``HIL_SENSOR``, the encoders)
handled in typed C: the float fields are C ``(float)`` casts of the fields'
doubles, which round as numpy's float32 cast and ``struct``'s ``f`` do, and the
height from the static pressure is the double arithmetic of
``prunefc.geodesy.altitude_from_pressure`` in the same order (the module is
compiled with ``-ffp-contract=off``; Python's float ``**`` is libm's ``pow``
for the positive finite bases it meets here).  ``HIL_GPS`` (5-10 Hz) reuses the
Python arithmetic of the geodesy module.

:meth:`CSensorInput.imu_tick` is an extra entry for the in-process loop: one
call that leaves the state feeding ``SensorEncoder.wire_fields`` of a tick
without a GNSS fix would, without building the fields.

``tests/firmware_py/test_cdrivers.py`` compares it with ``SensorInput`` frame by
frame, buffer bytes included.
"""
from cpython.long cimport PyLong_AsLongAndOverflow, PyLong_CheckExact
from cpython.tuple cimport PyTuple_GET_ITEM, PyTuple_GET_SIZE
from libc.math cimport NAN, isfinite, isinf, pow

import math

import numpy as np

from cext._kernels import SENS_LAYOUT, SENS_NFLOATS
from prunefc import geodesy as _geodesy
from prunefc.dialect import mavlink

_m = mavlink()
# the ids as Python ints (for any msgid object) and as C longs (the fast path for an exact int)
_MSG_HIL_SENSOR = _m.MAVLINK_MSG_ID_HIL_SENSOR
_MSG_HIL_GPS = _m.MAVLINK_MSG_ID_HIL_GPS
_MSG_PRUNEFC_HIL_ENCODERS = _m.MAVLINK_MSG_ID_PRUNEFC_HIL_ENCODERS
cdef long MSG_HIL_SENSOR = _MSG_HIL_SENSOR
cdef long MSG_HIL_GPS = _MSG_HIL_GPS
cdef long MSG_PRUNEFC_HIL_ENCODERS = _MSG_PRUNEFC_HIL_ENCODERS

# the estimator's ``updated`` bits and the HIL_SENSOR groups, as firmware_py.sensing has them
cdef enum:
    SENS_IMU = 1
    SENS_MAG = 2
    SENS_BARO = 4
    SENS_GPS = 8
    SENS_GPS_YAW = 16
    IMU_BITS = 0x3F
    MAG_BITS = 0x1C0
    ABS_PRESSURE_BIT = 0x200
    FIX_3D = 3

# the ISA constants and the home altitude, the geodesy module's own values (runtime globals, so that
# the C compiler folds nothing the Python arithmetic does at run time)
cdef double P0_HPA = _geodesy._P0_HPA
cdef double K_ISA = _geodesy._K
cdef double E_ISA = _geodesy._E
cdef double HOME_ALT_M = _geodesy.HOME_ALT_M
_ned_from_geodetic = _geodesy.ned_from_geodetic
_radians = math.radians
_F32 = np.float32

# pfc_sens_t word offsets (cext._kernels.SENS_LAYOUT, the one definition of the struct's layout)
cdef Py_ssize_t W_GYRO = SENS_LAYOUT["gyro"].start
cdef Py_ssize_t W_ACCEL = SENS_LAYOUT["accel"].start
cdef Py_ssize_t W_MAG = SENS_LAYOUT["mag"].start
cdef Py_ssize_t W_BARO = SENS_LAYOUT["baro_alt"]
cdef Py_ssize_t W_GPS_POS = SENS_LAYOUT["gps_pos"].start
cdef Py_ssize_t W_GPS_VEL = SENS_LAYOUT["gps_vel"].start
cdef Py_ssize_t W_EPH = SENS_LAYOUT["gps_eph"]
cdef Py_ssize_t W_EPV = SENS_LAYOUT["gps_epv"]
cdef Py_ssize_t W_YAW = SENS_LAYOUT["gps_yaw"]
#: the scalar readings by name -> their slot in CSensorInput._sc
_SCALARS = {"baro_alt": 0, "gps_eph": 1, "gps_epv": 2, "gps_yaw": 3}
cdef Py_ssize_t N_SENS = SENS_NFLOATS

cdef object _VECTORS = ("gyro", "accel", "mag", "gps_pos", "gps_vel")


cdef inline double _altitude(double p_hpa) noexcept nogil:
    """``prunefc.geodesy.altitude_from_pressure``: the same double operations in the same order."""
    if not p_hpa > 0.0:
        return NAN
    return (1.0 - pow(p_hpa / P0_HPA, 1.0 / E_ISA)) / K_ISA


cdef inline double _height(double p_hpa) noexcept nogil:
    """Height above home from the static pressure, as ``SensorInput.on_hil_sensor`` computes it."""
    return _altitude(p_hpa) - HOME_ALT_M


cdef inline bint _packs(double x) noexcept nogil:
    """``struct.pack('<f', x)`` accepts ``x``: not a finite double that rounds beyond float32 range."""
    return not (isinf(<float> x) and not isinf(x))


cdef tuple _fields(object f, Py_ssize_t n, str name):
    """A frame's wire fields as a tuple of at least ``n`` (IndexError before anything is applied)."""
    if type(f) is not tuple:
        f = tuple(f)
    if PyTuple_GET_SIZE(f) < n:
        raise IndexError(f"{name} fields: tuple index out of range")
    return <tuple> f


cdef float *_vec_ptr(object arr, Py_ssize_t n) except NULL:
    """The data of a writable C-contiguous float32 array of ``n`` words (a view the drivers write through)."""
    cdef float[::1] v = arr
    if v.shape[0] != n:
        raise ValueError(f"expected a float32 array of {n}, got shape ({v.shape[0]},)")
    return &v[0]


cdef class CSensorInput:
    """:class:`firmware_py.sensing.SensorInput` in C: the same public surface and the same numbers.

    ``gyro``, ``accel``, ``mag``, ``gps_pos``, ``gps_vel`` are float32 arrays (after
    :meth:`bind`, the bound struct's own views); ``baro_alt``, ``gps_eph``, ``gps_epv``,
    ``gps_yaw`` read as numpy float32 scalars; ``enc_lengths`` and ``enc_folds`` are
    float32 arrays this object owns.  See ``SensorInput`` for what each frame does.
    """
    # the vectors: the numpy arrays shown as attributes and the pointers the drivers write through
    cdef readonly object gyro, accel, mag, gps_pos, gps_vel
    cdef float *_pg
    cdef float *_pa
    cdef float *_pm
    cdef float *_pgp
    cdef float *_pgv
    cdef readonly object enc_lengths, enc_folds
    cdef float *_pel
    cdef float *_pef
    # the scalars as SensorInput holds them (its attributes); the bound struct gets them when SensorInput's do
    cdef float _sc[4]              # baro_alt, gps_eph, gps_epv, gps_yaw (_SCALARS)
    cdef object _sample
    cdef object _sbuf_obj          # the bound struct's float32 buffer (kept alive), or None
    cdef float *_sbuf              # its data: the scalars are written there; NULL: by setattr on the sample
    cdef public int updated
    cdef public long long rejected
    cdef public object t_sensor, t_encoders, gps_raw

    def __init__(self):
        """Zero readings, nothing updated, no tick yet (times -1), unbound."""
        self.gyro, self.accel, self.mag = (np.zeros(3, dtype=np.float32) for _ in range(3))
        self.gps_pos, self.gps_vel = np.zeros(3, dtype=np.float32), np.zeros(3, dtype=np.float32)
        self._pg, self._pa, self._pm = _vec_ptr(self.gyro, 3), _vec_ptr(self.accel, 3), _vec_ptr(self.mag, 3)
        self._pgp, self._pgv = _vec_ptr(self.gps_pos, 3), _vec_ptr(self.gps_vel, 3)
        self.enc_lengths = np.zeros(4, dtype=np.float32)
        self.enc_folds = np.zeros(4, dtype=np.float32)
        self._pel, self._pef = _vec_ptr(self.enc_lengths, 4), _vec_ptr(self.enc_folds, 4)
        self._sc[0] = self._sc[1] = self._sc[2] = self._sc[3] = 0.0
        self._sample = None
        self._sbuf_obj = None
        self._sbuf = NULL
        self.updated = 0
        self.rejected = 0
        self.t_sensor = -1
        self.t_encoders = -1
        self.gps_raw = None

    def __getattr__(self, name):
        # the four scalars, read as numpy float32 scalars as SensorInput holds them (only reports read them:
        # the drivers write the bound struct directly)
        i = _SCALARS.get(name)
        if i is None:
            raise AttributeError(f"'CSensorInput' object has no attribute {name!r}")
        return _F32(self._sc[i])

    # ------------------------------------------------------------------ binding
    def bind(self, sample) -> None:
        """From now on write every reading straight into ``sample``, the estimator's own input struct
        (``OnboardEstimator.sens``), so that its step copies nothing; the readings so far go with them.

        The vectors become ``sample``'s views (writable C-contiguous float32 arrays of 3).  When
        ``sample`` exposes its float32 buffer (``_buf`` of ``firmware_py.estimator.SensorSample``, or
        ``sens_buffer`` of ``cext._kernels.Estimator``) and its views sit at the ``SENS_LAYOUT``
        offsets, the scalars are written into that buffer by pointer; otherwise by setting
        ``sample``'s attributes, as ``SensorInput`` does.
        """
        cdef float *new_ptrs[5]
        cdef float *base = NULL
        cdef Py_ssize_t offs[5]
        cdef Py_ssize_t i
        cdef float[::1] bv
        views = [getattr(sample, name) for name in _VECTORS]
        for i in range(5):
            new_ptrs[i] = _vec_ptr(views[i], 3)
        # the struct's buffer, if the views are the layout's words of it
        buf = getattr(sample, "_buf", None)
        if buf is None:
            buf = getattr(sample, "sens_buffer", None)
        if isinstance(buf, np.ndarray) and buf.dtype == np.float32 and buf.ndim == 1 and buf.flags.c_contiguous \
                and buf.flags.writeable and buf.shape[0] >= N_SENS:
            bv = buf
            base = &bv[0]
            offs[0], offs[1], offs[2], offs[3], offs[4] = W_GYRO, W_ACCEL, W_MAG, W_GPS_POS, W_GPS_VEL
            for i in range(5):
                if new_ptrs[i] != base + offs[i]:
                    base = NULL
                    break
        # as SensorInput.bind: the readings so far into the views, then the scalars by attribute
        cdef float *old_ptrs[5]
        old_ptrs[0], old_ptrs[1], old_ptrs[2], old_ptrs[3], old_ptrs[4] = self._pg, self._pa, self._pm, \
            self._pgp, self._pgv
        cdef float tmp[15]
        for i in range(5):                # through a copy: the old and the new views may overlap
            tmp[3 * i], tmp[3 * i + 1], tmp[3 * i + 2] = old_ptrs[i][0], old_ptrs[i][1], old_ptrs[i][2]
        for i in range(5):
            new_ptrs[i][0], new_ptrs[i][1], new_ptrs[i][2] = tmp[3 * i], tmp[3 * i + 1], tmp[3 * i + 2]
        self.gyro, self.accel, self.mag, self.gps_pos, self.gps_vel = views
        self._pg, self._pa, self._pm, self._pgp, self._pgv = new_ptrs[0], new_ptrs[1], new_ptrs[2], \
            new_ptrs[3], new_ptrs[4]
        sample.baro_alt, sample.gps_eph = _F32(self._sc[0]), _F32(self._sc[1])
        sample.gps_epv, sample.gps_yaw = _F32(self._sc[2]), _F32(self._sc[3])
        self._sample = sample
        self._sbuf_obj = buf if base != NULL else None
        self._sbuf = base

    @property
    def bound_to(self):
        """The estimator input struct this writes into (:meth:`bind`), or None."""
        return self._sample

    @property
    def complete_time(self):
        """The time of the latest complete tick of readings, or -1."""
        return self.t_sensor if self.t_sensor == self.t_encoders else -1

    cdef int _baro(self, double p_hpa) except -1:
        """An absolute pressure reading (hPa, as the wire gives it): the height above the origin, or refused."""
        cdef double h = _height(p_hpa)
        if isfinite(h):
            self._sc[0] = <float> h
            self._put_baro()
            self.updated |= SENS_BARO
        else:
            self.rejected += 1
        return 0

    cdef int _put_baro(self) except -1:
        """The new height into the bound struct (where SensorInput sets ``sample.baro_alt``)."""
        if self._sbuf != NULL:
            self._sbuf[W_BARO] = self._sc[0]
        elif self._sample is not None:
            self._sample.baro_alt = _F32(self._sc[0])
        return 0

    # ------------------------------------------------------------------ the frames
    cdef int _sensor(self, tuple f) except -1:
        """HIL_SENSOR on a tuple of at least 15 fields (checked by the caller)."""
        cdef long long bits = f[14]
        cdef float *p
        cdef double h
        if (bits & IMU_BITS) == IMU_BITS:
            p = self._pa
            p[0] = <float> <double> <object> PyTuple_GET_ITEM(f, 1)
            p[1] = <float> <double> <object> PyTuple_GET_ITEM(f, 2)
            p[2] = <float> <double> <object> PyTuple_GET_ITEM(f, 3)
            p = self._pg
            p[0] = <float> <double> <object> PyTuple_GET_ITEM(f, 4)
            p[1] = <float> <double> <object> PyTuple_GET_ITEM(f, 5)
            p[2] = <float> <double> <object> PyTuple_GET_ITEM(f, 6)
            self.updated |= SENS_IMU
        if (bits & MAG_BITS) == MAG_BITS:
            p = self._pm
            p[0] = <float> <double> <object> PyTuple_GET_ITEM(f, 7)
            p[1] = <float> <double> <object> PyTuple_GET_ITEM(f, 8)
            p[2] = <float> <double> <object> PyTuple_GET_ITEM(f, 9)
            self.updated |= SENS_MAG
        if bits & ABS_PRESSURE_BIT:
            self._baro(<double> <object> PyTuple_GET_ITEM(f, 10))
        self.t_sensor = <object> PyTuple_GET_ITEM(f, 0)
        return 0

    cdef int _encoders(self, tuple f) except -1:
        """PRUNEFC_HIL_ENCODERS on a tuple of at least 9 fields (checked by the caller)."""
        cdef double v[8]
        cdef double s = 0.0
        cdef int i
        for i in range(8):
            v[i] = <double> <object> PyTuple_GET_ITEM(f, i + 1)
        for i in range(8):               # SensorInput's sum(): the same additions in the same order
            s += v[i]
        if isfinite(s):
            for i in range(4):
                self._pel[i] = <float> v[i]
                self._pef[i] = <float> v[i + 4]
        else:
            self.rejected += 1
        self.t_encoders = <object> PyTuple_GET_ITEM(f, 0)
        return 0

    def on_hil_sensor(self, f) -> None:
        """``HIL_SENSOR`` wire fields: time, acc[3], gyro[3], mag[3], abs, diff, alt, temp, fields_updated, id."""
        self._sensor(_fields(f, 15, "HIL_SENSOR"))

    def on_encoders(self, f) -> None:
        """``PRUNEFC_HIL_ENCODERS`` wire fields: time, length[4], fold[4].

        A non-finite reading is refused (counted in ``rejected``) and the last good one kept; the
        tick still completes on this frame (see ``SensorInput.on_encoders``)."""
        self._encoders(_fields(f, 9, "PRUNEFC_HIL_ENCODERS"))

    def on_hil_gps(self, f) -> None:
        """``HIL_GPS`` wire fields: time, lat, lon, alt, eph, epv, vel, vn, ve, vd, cog, fix_type, sats, id, yaw.

        5-10 Hz: the Python arithmetic of ``SensorInput.on_hil_gps`` (Python objects), float32 by C casts."""
        self.gps_raw = f
        if f[11] < FIX_3D:
            self.rejected += 1
            return
        pos = _ned_from_geodetic(f[1] * 1e-7, f[2] * 1e-7, f[3] * 1e-3)
        vel = (f[7] * 0.01, f[8] * 0.01, f[9] * 0.01)
        cdef float *p = self._pgp
        p[0], p[1], p[2] = <float> <double> pos[0], <float> <double> pos[1], <float> <double> pos[2]
        p = self._pgv
        p[0], p[1], p[2] = <float> <double> vel[0], <float> <double> vel[1], <float> <double> vel[2]
        self._sc[1] = <float> <double> (f[4] * 0.01)
        self._sc[2] = <float> <double> (f[5] * 0.01)
        self.updated |= SENS_GPS
        yaw_cdeg = f[14]
        if 0 < yaw_cdeg <= 36000:              # HIL_GPS.yaw: 0 unknown, 36000 north
            deg = (yaw_cdeg % 36000) * 0.01
            self._sc[3] = <float> <double> _radians(deg - 360.0 if deg > 180.0 else deg)
            self.updated |= SENS_GPS_YAW
        if self._sbuf != NULL:
            self._sbuf[W_EPH], self._sbuf[W_EPV], self._sbuf[W_YAW] = self._sc[1], self._sc[2], self._sc[3]
        elif self._sample is not None:
            smp = self._sample
            smp.gps_eph, smp.gps_epv, smp.gps_yaw = _F32(self._sc[1]), _F32(self._sc[2]), _F32(self._sc[3])

    def feed(self, msgid, fields) -> bool:
        """Apply one frame's fields; True if it was a sensor frame."""
        cdef int overflow = 0
        cdef long m = -1
        if PyLong_CheckExact(msgid):
            m = PyLong_AsLongAndOverflow(msgid, &overflow)
            if overflow:
                return False
        elif msgid == _MSG_HIL_SENSOR:     # another kind of number: Python's == decides, as in SensorInput
            m = MSG_HIL_SENSOR
        elif msgid == _MSG_HIL_GPS:
            m = MSG_HIL_GPS
        elif msgid == _MSG_PRUNEFC_HIL_ENCODERS:
            m = MSG_PRUNEFC_HIL_ENCODERS
        if m == MSG_HIL_SENSOR:
            self._sensor(_fields(fields, 15, "HIL_SENSOR"))
        elif m == MSG_PRUNEFC_HIL_ENCODERS:
            self._encoders(_fields(fields, 9, "PRUNEFC_HIL_ENCODERS"))
        elif m == MSG_HIL_GPS:
            self.on_hil_gps(fields)
        else:
            return False
        return True

    def consumed(self) -> None:
        """The estimator has used the new readings."""
        self.updated = 0

    # ------------------------------------------------------------------ the in-process loop's tick
    def imu_tick(self, t_usec, accel, gyro, mag, double pressure_hpa, fields_updated, enc_lengths, enc_folds,
                 double temperature_c=15.0) -> bool:
        """One tick without a GNSS fix from the readings themselves: the state that feeding the fields of
        ``sim_bridge.encoders.SensorEncoder.wire_fields`` (``HIL_SENSOR``, then the encoders) would leave.

        ``accel``, ``gyro``, ``mag`` (the latched magnetometer) are 3-sequences, ``enc_lengths`` and
        ``enc_folds`` 4-sequences of floats, ``pressure_hpa`` and ``temperature_c`` the latched
        barometer, ``fields_updated`` the ``HIL_SENSOR`` bits.  Every float goes through float32 as
        the wire's ``struct`` does, the pressure before the height is computed from it.  Returns False,
        changing nothing, where that ``struct`` would refuse the fields (a finite value beyond float32
        range, the pressure altitude the encoder derives included, or a time or bit mask out of its
        field's range): the caller then takes the Python path.  True otherwise.
        """
        cdef double v[17]                  # accel, gyro, mag, lengths, folds
        cdef int i
        cdef unsigned long long bits
        cdef double p_alt, h
        cdef bint ok = True
        if not PyLong_CheckExact(t_usec):
            t_usec = t_usec.__index__()    # struct's Q takes any integer; the wire gives back an int
        if not 0 <= t_usec <= 0xFFFFFFFFFFFFFFFF:
            return False
        if not PyLong_CheckExact(fields_updated):
            fields_updated = fields_updated.__index__()
        if not 0 <= fields_updated <= 0xFFFFFFFF:
            return False
        bits = fields_updated
        v[0], v[1], v[2] = accel[0], accel[1], accel[2]
        v[3], v[4], v[5] = gyro[0], gyro[1], gyro[2]
        v[6], v[7], v[8] = mag[0], mag[1], mag[2]
        v[9], v[10], v[11], v[12] = enc_lengths[0], enc_lengths[1], enc_lengths[2], enc_lengths[3]
        v[13], v[14], v[15], v[16] = enc_folds[0], enc_folds[1], enc_folds[2], enc_folds[3]
        for i in range(17):
            ok &= _packs(v[i])
        # the encoder's pressure-altitude field: altitude_from_pressure of the unrounded pressure, 0 if not finite
        p_alt = _altitude(pressure_hpa)
        if not isfinite(p_alt):
            p_alt = 0.0
        ok &= _packs(pressure_hpa) & _packs(p_alt) & _packs(temperature_c)
        if not ok:
            return False
        t = t_usec
        # HIL_SENSOR
        if (bits & IMU_BITS) == IMU_BITS:
            for i in range(3):
                self._pa[i] = <float> v[i]
                self._pg[i] = <float> v[3 + i]
            self.updated |= SENS_IMU
        if (bits & MAG_BITS) == MAG_BITS:
            for i in range(3):
                self._pm[i] = <float> v[6 + i]
            self.updated |= SENS_MAG
        if bits & ABS_PRESSURE_BIT:
            self._baro(<double> <float> pressure_hpa)
        self.t_sensor = t
        # PRUNEFC_HIL_ENCODERS: 8 float32 magnitudes sum to a finite double iff each is finite
        ok = True
        for i in range(9, 17):
            ok &= isfinite(<float> v[i])
        if ok:
            for i in range(4):
                self._pel[i] = <float> v[9 + i]
                self._pef[i] = <float> v[13 + i]
        else:
            self.rejected += 1
        self.t_encoders = t
        return True
