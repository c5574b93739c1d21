"""The per-tick path of :class:`sim_bridge.sensor_models.SensorSuite` in C (the IMU and its bookkeeping).

:meth:`SensorSuite.sample_python` is the definition; :class:`SampleCore` repeats its
floating-point operations one for one, in the same order and in double precision
(``math.floor`` is C ``floor``, ``math.sqrt`` the correctly rounded square root either
way, ``math.cos``/``sin`` the same libm calls; setup.py compiles with
``-ffp-contract=off``, so no multiply-add is fused), so the readings are the same bit
for bit.  The magnetometer and the barometer are done
here too, at their rates.  What is rare or needs numpy stays in Python and is called
back: the noise blocks, the GNSS (its history, fixes and heading), noisy encoders, the
CoG of a plant without the closed form, the ISA pressure, and any quantisation of a
non-finite value (so that the same exception is raised).

The core owns the per-tick state (the IMU's, the r_CoG history, the magnetometer and
barometer schedules and noise positions) from ``SensorSuite.reset`` on; the suite's
Python copies of it are no longer advanced, so such a suite is sampled only through the
core.  The GNSS state stays the suite's.
"""
from cpython.object cimport PyObject, PyTypeObject, Py_TYPE
from libc.math cimport cos, fabs, floor, isfinite, sin, sqrt

cimport numpy as cnp
import dataclasses
import types

import numpy as np

cnp.import_array()

cdef tuple _NO_ARGS = ()


cdef inline double _quant(double x, double inv, double lo, double hi, double lsb):
    # as _quantiser's q: c = floor(x / lsb + 0.5) clamped to the codes, times lsb
    cdef double c = floor(x * inv + 0.5)
    return (lo if c < lo else (hi if c > hi else c)) * lsb


cdef inline double _sat(double x, double r):
    return -r if x < -r else (r if x > r else x)


cdef class SampleCore:
    """One suite's per-tick IMU state and computation; ``sample(plant)`` is ``SensorSuite.sample``."""

    cdef object suite, plant, eng, readings
    cdef object x_arr, ln_arr, fd_arr, acc_arr, rows, enc_l, enc_f
    cdef const double *xp
    cdef const double *lp
    cdef const double *fp
    cdef const double *ap
    cdef const double *rowp
    cdef bint has_views, enc_noisy, cog_fast, grounded, has_rc_new, has_rate, d_zero, ground_from_engine
    cdef bint g_q, a_q, l_q, f_q
    cdef double g_inv, g_lo, g_hi, g_lsb, g_range, a_inv, a_lo, a_hi, a_lsb, a_range
    cdef double l_inv, l_lsb, f_inv, f_lsb
    cdef double impact_max
    cdef double r_imu[3]
    cdef Py_ssize_t imu_i, imu_n
    cdef long long t_prev, next_event
    cdef long long rc_id, rc1_id, rc2_id, rc_new_id, next_id
    cdef double omega_prev[3]
    cdef double omega_dot[3]
    cdef double vel_prev[3]
    cdef double impact[3]
    cdef double rc[3]
    cdef double rc1[3]
    cdef double rc2[3]
    cdef double rc_new[3]
    cdef double rate[6]
    cdef double d_imu[3]
    cdef double key[8]
    cdef double m_tip, m_root, m_total
    cdef double body[3]
    # the IMU biases (gyro, accel) at the start of the next noise block, and their white and walk sigmas
    cdef double bias[6]
    cdef double white[2]
    cdef double walk[2]
    # the readings object: its slots set directly when it is a plain slotted dataclass
    cdef tuple slots
    # magnetometer and barometer
    cdef object mag_rows, baro_rows, pressure_fn
    cdef const double *mag_p
    cdef const double *baro_p
    cdef Py_ssize_t mag_i, mag_n, baro_i, baro_n
    cdef long long mag_due, baro_due, gnss_due, store_due, mag_period, baro_period
    cdef bint m_q, p_q, tc_q
    cdef double m_inv, m_lo, m_hi, m_lsb, m_range, p_inv, p_lsb, tc_inv, tc_lsb
    cdef double home_alt, isa_t0, isa_lapse, t_offset
    cdef double mag_ned[3]
    cdef double hard_iron[3]

    def __init__(self, suite, readings, gyro_codes, accel_codes, gyro_range, accel_range,
                 length_codes, fold_codes, impact_max, mag_codes, mag_range, pressure_codes, temperature_codes,
                 mag_ned, home_alt, isa_t0, isa_lapse, temperature_offset, pressure_fn, ground_from_engine):
        """Take the state ``suite.reset`` left.

        ``gyro/accel/mag_codes`` are ``_codes(range, lsb) + (lsb,)``; ``length/fold/pressure/temperature_codes``
        ``(1 / lsb or 0, lsb)`` as ``_rounder``; the rest the constants ``SensorSuite._slow`` uses.
        ``ground_from_engine``: the plant's ``on_ground`` is ``bool(plant._engine.on_ground)`` (read the engine's).
        """
        cdef int i
        self.suite, self.readings = suite, readings
        self.slots = _slot_setters(readings)
        self.m_inv, self.m_lo, self.m_hi, self.m_lsb = mag_codes
        self.m_q, self.m_range = self.m_inv != 0.0, mag_range
        self.p_inv, self.p_lsb = pressure_codes
        self.tc_inv, self.tc_lsb = temperature_codes
        self.p_q, self.tc_q = self.p_lsb > 0.0, self.tc_lsb > 0.0
        for i in range(3):
            self.mag_ned[i] = mag_ned[i]
            self.hard_iron[i] = suite._hard_iron[i]
        self.home_alt, self.isa_t0, self.isa_lapse, self.t_offset = home_alt, isa_t0, isa_lapse, temperature_offset
        self.pressure_fn = pressure_fn
        self.mag_rows = self.baro_rows = None
        self.mag_i = self.mag_n = self.baro_i = self.baro_n = 0
        self.mag_due, self.baro_due = suite._mag_due, suite._baro_due
        self.gnss_due, self.store_due = suite._gnss_due, suite._store_due
        self.mag_period, self.baro_period = suite._mag_period, suite._baro_period
        self.g_inv, self.g_lo, self.g_hi, self.g_lsb = gyro_codes
        self.a_inv, self.a_lo, self.a_hi, self.a_lsb = accel_codes
        self.g_q, self.a_q = self.g_inv != 0.0, self.a_inv != 0.0
        self.g_range, self.a_range = gyro_range, accel_range
        self.l_inv, self.l_lsb = length_codes
        self.f_inv, self.f_lsb = fold_codes
        self.l_q, self.f_q = self.l_lsb > 0.0, self.f_lsb > 0.0
        self.impact_max = impact_max
        for i in range(3):
            self.r_imu[i] = suite._r_imu[i]
        self.plant, self.eng = suite._plant, suite._engine
        self.ground_from_engine = ground_from_engine and self.eng is not None
        views = suite._views
        self.has_views = views is not None
        if self.has_views:
            self.x_arr, self.ln_arr, self.fd_arr, self.acc_arr = views
            self.xp = self._pointer(self.x_arr, 13)
            self.lp = self._pointer(self.ln_arr, 4)
            self.fp = self._pointer(self.fd_arr, 4)
            self.ap = self._pointer(self.acc_arr, 3)
        self.imu_i = self.imu_n = 0
        self.rows = None
        for i in range(3):
            self.bias[i] = suite._gyro_bias[i]
            self.bias[3 + i] = suite._accel_bias[i]
        for i in range(2):
            self.white[i] = suite._imu_white[i]
            self.walk[i] = suite._imu_walk[i]
        self.t_prev = suite._t_prev
        for i in range(3):
            self.omega_prev[i] = suite._omega_prev[i]
            self.vel_prev[i] = suite._vel_prev[i]
            self.impact[i] = suite._impact[i]
            self.omega_dot[i] = suite._omega_dot[i]
        self.grounded = suite._grounded
        # r_CoG history; an id per value stands for the Python objects' identity (a new arm state is a new object)
        for i in range(3):
            self.rc[i] = suite._rc[i]
            self.rc1[i] = suite._rc1[i]
            self.rc2[i] = suite._rc2[i]
        self.rc_id = 1 if suite._rc is suite._rc1 else 0
        self.rc1_id = 1
        self.rc2_id = 1 if suite._rc2 is suite._rc1 else 2
        self.next_id = 3
        self.has_rc_new = suite._rc_new is not None
        if self.has_rc_new:
            for i in range(3):
                self.rc_new[i] = suite._rc_new[i]
            self.rc_new_id = self.next_id
            self.next_id += 1
        self.has_rate = suite._cog_rate is not None
        if self.has_rate:
            for i in range(6):
                self.rate[i] = suite._cog_rate[i]
        for i in range(3):
            self.d_imu[i] = suite._d_imu[i]
        self.d_zero = suite._d_zero
        for i in range(8):
            self.key[i] = suite._arm_key[i]
        cog = suite._cog
        self.cog_fast = cog.fast
        if self.cog_fast:
            self.m_tip, self.m_root, self.m_total = cog.m_tip, cog.m_root, cog.m_total
            for i in range(3):
                self.body[i] = cog.body[i]
        self.enc_noisy = suite._enc_noisy
        self.enc_l, self.enc_f = suite._enc_out
        self.next_event = suite._next_event

    cdef const double *_pointer(self, object arr, Py_ssize_t n) except NULL:
        cdef cnp.ndarray a = arr
        if a.dtype != np.float64 or a.ndim != 1 or a.shape[0] < n or not a.flags["C_CONTIGUOUS"]:
            raise ValueError("the engine's views are not float64 vectors")
        return <const double *>cnp.PyArray_DATA(a)

    cdef void _set_offset(self):
        cdef double *d = self.d_imu
        d[0] = self.r_imu[0] - self.rc[0]
        d[1] = self.r_imu[1] - self.rc[1]
        d[2] = self.r_imu[2] - self.rc[2]
        self.d_zero = fabs(d[0]) < 1e-12 and fabs(d[1]) < 1e-12 and fabs(d[2]) < 1e-12

    cdef void _shift_cog(self, double inv_step):
        cdef double v[3]
        cdef double c1[3]
        cdef double c2[3]
        cdef long long vid, c1id, c2id
        cdef int i
        if self.has_rc_new:
            vid = self.rc_new_id
            for i in range(3):
                v[i] = self.rc_new[i]
        else:
            vid = self.rc_id
            for i in range(3):
                v[i] = self.rc[i]
        self.has_rc_new = False
        c1id, c2id = self.rc_id, self.rc1_id
        for i in range(3):
            c1[i] = self.rc[i]
            c2[i] = self.rc1[i]
            self.rc2[i] = c2[i]
            self.rc1[i] = c1[i]
            self.rc[i] = v[i]
        self.rc2_id, self.rc1_id, self.rc_id = c2id, c1id, vid
        if vid == c1id and c1id == c2id:
            self.has_rate = False
        else:
            self.has_rate = True
            self.rate[0] = (v[0] - c1[0]) * inv_step
            self.rate[1] = (v[1] - c1[1]) * inv_step
            self.rate[2] = (v[2] - c1[2]) * inv_step
            self.rate[3] = (v[0] - 2.0 * c1[0] + c2[0]) * inv_step * inv_step
            self.rate[4] = (v[1] - 2.0 * c1[1] + c2[1]) * inv_step * inv_step
            self.rate[5] = (v[2] - 2.0 * c1[2] + c2[2]) * inv_step * inv_step
        self._set_offset()

    cdef object _round4(self, const double *v, double inv, double lsb, bint quantised):
        # _rounder4: floor(v / lsb + 0.5) * lsb per value; non-finite values go to Python (which raises there)
        cdef double c[4]
        cdef int i
        if not quantised:
            return (v[0], v[1], v[2], v[3])
        for i in range(4):
            c[i] = v[i] * inv + 0.5
            if not isfinite(c[i]):
                return None
        return (floor(c[0]) * lsb, floor(c[1]) * lsb, floor(c[2]) * lsb, floor(c[3]) * lsb)

    cdef int _arms_moved(self, const double *ln, const double *fd, object l_list, object f_list) except -1:
        cdef double old[8]
        cdef double x0, y0, x1, y1, x2, y2, x3, y3, w0, w1, w2, w3, m
        cdef double ca[4]
        cdef double sa[4]
        cdef int i
        cdef bint lengths_changed = False, folds_changed = False
        for i in range(4):
            old[i] = self.key[i]
            old[4 + i] = self.key[4 + i]
            lengths_changed = lengths_changed or ln[i] != old[i]
            folds_changed = folds_changed or fd[i] != old[4 + i]
            self.key[i] = ln[i]
            self.key[4 + i] = fd[i]
        if self.cog_fast:            # _CogModel._closed_form
            # cos and sin in separate loops: the object code calls libm's cos and sin as Python does
            # (a fused sincos would be another function, not promised to round the same)
            for i in range(4):
                ca[i] = cos(0.7853981633974483 - fd[i])
            for i in range(4):
                sa[i] = sin(0.7853981633974483 - fd[i])
            x0, y0, x1, y1, x2, y2, x3, y3 = -ca[0], sa[0], -sa[1], -ca[1], ca[2], -sa[2], sa[3], ca[3]
            m = self.m_total
            w0 = self.m_tip * ln[0] + self.m_root
            w1 = self.m_tip * ln[1] + self.m_root
            w2 = self.m_tip * ln[2] + self.m_root
            w3 = self.m_tip * ln[3] + self.m_root
            self.rc_new[0] = (self.body[0] + w0 * x0 + w1 * x1 + w2 * x2 + w3 * x3) / m
            self.rc_new[1] = (self.body[1] + w0 * y0 + w1 * y1 + w2 * y2 + w3 * y3) / m
            self.rc_new[2] = self.body[2] / m
        else:
            rc = self.suite._cog(self._list(ln, 4, l_list), self._list(fd, 4, f_list))
            for i in range(3):
                self.rc_new[i] = rc[i]
        self.has_rc_new = True
        self.rc_new_id = self.next_id
        self.next_id += 1
        if not self.enc_noisy:
            if lengths_changed:
                out = self._round4(ln, self.l_inv, self.l_lsb, self.l_q)
                self.enc_l = out if out is not None else self.suite._q_lengths(self._list(ln, 4, l_list))
            if folds_changed:
                out = self._round4(fd, self.f_inv, self.f_lsb, self.f_q)
                self.enc_f = out if out is not None else self.suite._q_folds(self._list(fd, 4, f_list))
        return 0

    cdef inline object _list(self, const double *v, int n, object given):
        if given is not None:
            return given
        return [v[i] for i in range(n)]

    def sample(self, plant):
        """``SensorSuite.sample``: the readings at ``plant.time_usec`` (once per tick, before ``plant.step``)."""
        cdef double s[13]
        cdef double f[3]
        cdef double ln[4]
        cdef double fd[4]
        cdef double row[6]
        cdef double raw[6]
        cdef double out[6]
        cdef const double *r
        cdef double wx, wy, wz, inv, ax, ay, az, dx, dy, dz, px, py, pz, ex, ey, ez, gx, gy, gz
        cdef double ix, iy, iz, dt, mag_a, k, bx, by, bz, qw, qx, qy, qz
        cdef long long t, step
        cdef Py_ssize_t i
        cdef bint grounded, moved, finite
        cdef object s_list = None, l_list = None, f_list = None
        t_obj = plant.time_usec
        t = t_obj
        on_eng = plant is self.plant and self.eng is not None
        if on_eng and self.has_views:     # the engine's state in place
            for i in range(13):
                s[i] = self.xp[i]
            for i in range(3):
                f[i] = self.ap[i]
            for i in range(4):
                ln[i] = self.lp[i]
                fd[i] = self.fp[i]
        else:
            if on_eng:
                src = self.eng
                s_list, f_list_, l_list, f_list = (src.x.tolist(), src.accel_body.tolist(),
                                                   src.arm_lengths.tolist(), src.fold_angles.tolist())
            else:
                s_list, f_list_, l_list, f_list = (plant.state.tolist(), plant.accel_body.tolist(),
                                                   plant.arm_lengths.tolist(), plant.fold_angles.tolist())
            for i in range(13):
                s[i] = s_list[i]
            for i in range(3):
                f[i] = f_list_[i]
            for i in range(4):
                ln[i] = l_list[i]
                fd[i] = f_list[i]
        moved = False
        for i in range(4):
            if ln[i] != self.key[i] or fd[i] != self.key[4 + i]:
                moved = True
        if moved:
            self._arms_moved(ln, fd, l_list, f_list)

        # --- IMU (SensorSuite.sample_python, line by line)
        if self.imu_i >= self.imu_n:
            self._imu_block()
        r = self.rowp + 6 * self.imu_i
        for i in range(6):
            row[i] = r[i]
        self.imu_i += 1
        wx, wy, wz = s[10], s[11], s[12]
        step = t - self.t_prev
        if step > 0:
            inv = 1e6 / <double>step
            self.omega_dot[0] = (wx - self.omega_prev[0]) * inv
            self.omega_dot[1] = (wy - self.omega_prev[1]) * inv
            self.omega_dot[2] = (wz - self.omega_prev[2]) * inv
            self.omega_prev[0], self.omega_prev[1], self.omega_prev[2] = wx, wy, wz
            self.t_prev = t
            grounded = self._on_ground(plant, on_eng)
            if grounded and not self.grounded:
                # touchdown: the stop the plant makes in one step, given to the accelerometer below
                for i in range(3):
                    self.impact[i] = self.impact[i] - self.vel_prev[i]
            self.grounded = grounded
            self.vel_prev[0], self.vel_prev[1], self.vel_prev[2] = s[3], s[4], s[5]
            if self.has_rc_new or self.has_rate:
                self._shift_cog(inv)
        if self.d_zero and not self.has_rate:
            gx, gy, gz = f[0], f[1], f[2]
        else:
            ax, ay, az = self.omega_dot[0], self.omega_dot[1], self.omega_dot[2]
            dx, dy, dz = self.d_imu[0], self.d_imu[1], self.d_imu[2]
            px, py, pz = wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx
            ex = wy * pz - wz * py + ay * dz - az * dy
            ey = wz * px - wx * pz + az * dx - ax * dz
            ez = wx * py - wy * px + ax * dy - ay * dx
            if self.has_rate:
                ex -= 2.0 * (wy * self.rate[2] - wz * self.rate[1]) + self.rate[3]
                ey -= 2.0 * (wz * self.rate[0] - wx * self.rate[2]) + self.rate[4]
                ez -= 2.0 * (wx * self.rate[1] - wy * self.rate[0]) + self.rate[5]
            if wx == 0.0 and wy == 0.0 and wz == 0.0 and self._on_ground(plant, on_eng):
                gx, gy, gz = f[0], f[1], f[2]
            else:
                gx, gy, gz = f[0] + ex, f[1] + ey, f[2] + ez
        if not (self.impact[0] == 0.0 and self.impact[1] == 0.0 and self.impact[2] == 0.0) and step > 0:
            # SensorSuite._impact_force
            ix, iy, iz = self.impact[0], self.impact[1], self.impact[2]
            dt = <double>step * 1e-6
            ax, ay, az = ix / dt, iy / dt, iz / dt
            mag_a = sqrt(ax * ax + ay * ay + az * az)
            if mag_a > self.impact_max:
                k = self.impact_max / mag_a
                ax, ay, az = ax * k, ay * k, az * k
                self.impact[0], self.impact[1], self.impact[2] = ix - ax * dt, iy - ay * dt, iz - az * dt
            else:
                self.impact[0] = self.impact[1] = self.impact[2] = 0.0
            qw, qx, qy, qz = s[6], s[7], s[8], s[9]
            bx = ((1.0 - 2.0 * (qy * qy + qz * qz)) * ax + 2.0 * (qx * qy + qw * qz) * ay
                  + 2.0 * (qx * qz - qw * qy) * az)
            by = (2.0 * (qx * qy - qw * qz) * ax + (1.0 - 2.0 * (qx * qx + qz * qz)) * ay
                  + 2.0 * (qy * qz + qw * qx) * az)
            bz = (2.0 * (qx * qz + qw * qy) * ax + 2.0 * (qy * qz - qw * qx) * ay
                  + (1.0 - 2.0 * (qx * qx + qy * qy)) * az)
            gx, gy, gz = gx + bx, gy + by, gz + bz
        raw[0], raw[1], raw[2] = wx + row[0], wy + row[1], wz + row[2]
        raw[3], raw[4], raw[5] = gx + row[3], gy + row[4], gz + row[5]
        finite = True
        if self.g_q:
            for i in range(3):
                finite = finite and isfinite(raw[i] * self.g_inv + 0.5)
        if self.a_q:
            for i in range(3, 6):
                finite = finite and isfinite(raw[i] * self.a_inv + 0.5)
        if finite:
            for i in range(3):
                out[i] = (_quant(raw[i], self.g_inv, self.g_lo, self.g_hi, self.g_lsb) if self.g_q
                          else _sat(raw[i], self.g_range))
                out[3 + i] = (_quant(raw[3 + i], self.a_inv, self.a_lo, self.a_hi, self.a_lsb) if self.a_q
                              else _sat(raw[3 + i], self.a_range))
            gyro = (out[0], out[1], out[2])
            accel = (out[3], out[4], out[5])
        else:                         # math.floor raises on these: let the Python quantiser do it
            gyro, accel = self.suite._imu_out(raw[0], raw[1], raw[2], raw[3], raw[4], raw[5])

        mag = pressure = temperature = gps = None
        if t >= self.next_event:      # SensorSuite._slow
            if t >= self.mag_due:
                self.mag_due += self.mag_period * ((t - self.mag_due) // self.mag_period + 1)
                mag = self._mag(s)
            if t >= self.baro_due:
                self.baro_due += self.baro_period * ((t - self.baro_due) // self.baro_period + 1)
                pressure, temperature = self._baro(s)
            if t >= self.store_due or t >= self.gnss_due:
                if s_list is None:
                    s_list = self.x_arr.tolist()
                gps = self.suite._gnss_sample(t_obj, s_list)
                self.gnss_due, self.store_due = self.suite._gnss_due, self.suite._store_due
            self.next_event = min(self.mag_due, self.baro_due, self.gnss_due, self.store_due)
        if self.enc_noisy:
            enc_l, enc_f = self.suite._encoders(self._list(ln, 4, l_list), self._list(fd, 4, f_list))
        else:
            enc_l, enc_f = self.enc_l, self.enc_f
        if self.slots is None:
            return self.readings(t_obj, gyro, accel, mag, pressure, temperature, gps, enc_l, enc_f)
        # the dataclass __init__ only stores its arguments: store them through the slots' descriptors
        out_obj = (<PyTypeObject *>self.readings).tp_new(self.readings, <PyObject *>_NO_ARGS, NULL)
        _put(self.slots, 0, out_obj, t_obj)
        _put(self.slots, 1, out_obj, gyro)
        _put(self.slots, 2, out_obj, accel)
        _put(self.slots, 3, out_obj, mag)
        _put(self.slots, 4, out_obj, pressure)
        _put(self.slots, 5, out_obj, temperature)
        _put(self.slots, 6, out_obj, gps)
        _put(self.slots, 7, out_obj, enc_l)
        _put(self.slots, 8, out_obj, enc_f)
        return out_obj

    cdef int _imu_block(self) except -1:
        """``SensorSuite._imu_block_array`` on the suite's normals: its products and running sums, one by one."""
        cdef const double *z
        cdef double *o
        cdef Py_ssize_t n, i, c, j
        cdef double start, path, inc, white, walk
        normals = self.suite._imu_normals()
        z = _rows(normals, 12)
        n = normals.shape[0]
        rows = np.empty((n, 6))
        o = <double *>cnp.PyArray_DATA(<cnp.ndarray>rows)
        for c in range(2):               # gyro (columns 0-2), accel (3-5)
            white, walk = self.white[c], self.walk[c]
            for j in range(3 * c, 3 * c + 3):
                start = self.bias[j]
                path = 0.0
                for i in range(n):
                    # bias at row i: start + the cumulative sum of the increments before i (np.cumsum's order)
                    o[6 * i + j] = (start if i == 0 else start + path) + z[12 * i + j] * white
                    inc = z[12 * i + 6 + j] * walk
                    path = inc if i == 0 else path + inc
                self.bias[j] = start + path
        self.rows, self.rowp, self.imu_n, self.imu_i = rows, o, n, 0
        return 0

    cdef object _mag(self, const double *s):
        """The magnetometer sample of ``SensorSuite._slow``."""
        cdef double qw = s[6], qx = s[7], qy = s[8], qz = s[9]
        cdef double mn = self.mag_ned[0], me = self.mag_ned[1], md = self.mag_ned[2]
        cdef const double *n
        cdef double v0, v1, v2
        if self.mag_i >= self.mag_n:
            self.mag_rows = self.suite._mag_block_array()
            self.mag_p = _rows(self.mag_rows, 3)
            self.mag_n = self.mag_rows.shape[0]
            self.mag_i = 0
        n = self.mag_p + 3 * self.mag_i
        self.mag_i += 1
        v0 = ((1.0 - 2.0 * (qy * qy + qz * qz)) * mn + 2.0 * (qx * qy + qw * qz) * me
              + 2.0 * (qx * qz - qw * qy) * md + self.hard_iron[0] + n[0])
        v1 = (2.0 * (qx * qy - qw * qz) * mn + (1.0 - 2.0 * (qx * qx + qz * qz)) * me
              + 2.0 * (qy * qz + qw * qx) * md + self.hard_iron[1] + n[1])
        v2 = (2.0 * (qx * qz + qw * qy) * mn + 2.0 * (qy * qz - qw * qx) * me
              + (1.0 - 2.0 * (qx * qx + qy * qy)) * md + self.hard_iron[2] + n[2])
        return (self._q_mag(v0), self._q_mag(v1), self._q_mag(v2))

    cdef object _q_mag(self, double x):
        if not self.m_q:
            return _sat(x, self.m_range)
        if not isfinite(x * self.m_inv + 0.5):
            return self.suite._q_mag(x)          # raises, as math.floor does
        return _quant(x, self.m_inv, self.m_lo, self.m_hi, self.m_lsb)

    cdef tuple _baro(self, const double *s):
        """The barometer sample of ``SensorSuite._slow``: ``(pressure, temperature)``."""
        cdef const double *n
        cdef double alt, x
        if self.baro_i >= self.baro_n:
            self.baro_rows = self.suite._baro_block_array()
            self.baro_p = _rows(self.baro_rows, 2)
            self.baro_n = self.baro_rows.shape[0]
            self.baro_i = 0
        n = self.baro_p + 2 * self.baro_i
        self.baro_i += 1
        alt = self.home_alt - s[2]
        p = self.pressure_fn(alt)
        if type(p) is float:
            pressure = self._round(<double>p + n[0], self.p_inv, self.p_lsb, self.p_q, self.suite._q_pressure)
        else:                         # not a float (a complex above the troposphere): Python's arithmetic
            pressure = self.suite._q_pressure(p + n[0])
        x = self.isa_t0 - self.isa_lapse * alt + self.t_offset + n[1]
        return pressure, self._round(x, self.tc_inv, self.tc_lsb, self.tc_q, self.suite._q_temp)

    cdef object _round(self, double x, double inv, double lsb, bint quantised, object python):
        # _rounder: floor(x / lsb + 0.5) * lsb, or x itself when lsb is 0
        if not quantised:
            return x
        if not isfinite(x * inv + 0.5):
            return python(x)                     # raises, as math.floor does
        return floor(x * inv + 0.5) * lsb

    cdef inline bint _on_ground(self, plant, bint on_eng) except -1:
        # getattr(plant, "on_ground", False); Plant's property is bool(engine.on_ground), one call fewer
        if on_eng and self.ground_from_engine:
            return bool(self.eng.on_ground)
        return bool(getattr(plant, "on_ground", False))



cdef const double *_rows(object arr, Py_ssize_t width) except NULL:
    """The data of a noise block, checked to be a C-contiguous (n, width) float64 array."""
    cdef cnp.ndarray a = arr
    if a.dtype != np.float64 or a.ndim != 2 or a.shape[1] != width or not a.flags["C_CONTIGUOUS"]:
        raise ValueError(f"a noise block must be a C-contiguous (n, {width}) float64 array")
    return <const double *>cnp.PyArray_DATA(a)


cdef tuple _slot_setters(object cls):
    """The slots' member descriptors of ``cls`` in field order, or None if its ``__init__`` may do more than store.

    A ``@dataclass(slots=True)`` without ``__post_init__`` or a ``__new__`` of its own only stores its
    arguments, so storing them through the descriptors builds an equal object without the Python frame.
    """
    if not dataclasses.is_dataclass(cls) or hasattr(cls, "__post_init__") or cls.__new__ is not object.__new__:
        return None
    names = tuple(f.name for f in dataclasses.fields(cls))
    if len(names) != 9 or getattr(cls, "__slots__", None) != names:
        return None
    setters = tuple(cls.__dict__.get(name) for name in names)
    if not all(type(d) is types.MemberDescriptorType for d in setters):
        return None
    return setters


cdef inline int _put(tuple slots, Py_ssize_t i, object obj, object value) except -1:
    cdef object d = slots[i]
    return (<PyTypeObject *>Py_TYPE(d)).tp_descr_set(d, obj, value)
