"""The sim's per-tick state packer in C: the three truth frames of :class:`sim_bridge.encoders.StateEncoder`.

Does exactly what ``StateEncoder.frames_python`` does, in the same order of
floating-point operations (the module is compiled with ``-ffp-contract=off``,
so no fused multiply-add changes a rounding), and writes the same bytes: the
float32 fields are C ``(float)`` casts, which round as ``struct``'s ``f`` and
numpy's float32 cast do; integer fields are rounded half away from zero and
clipped as ``sim_bridge.encoders._clip_int`` does.  It handles only the ordinary
case (every input finite, every float field within float32 range) and returns ``None`` otherwise, so the
Python path keeps its own behaviour at the edges.  Little-endian hosts only
(MAVLink is little-endian; :func:`configure` refuses others).

``tests/sim_bridge/test_hil.py`` compares it byte for byte with the Python paths on
random states.
"""
from libc.math cimport sqrt, trunc, isfinite, isinf
from libc.string cimport memcpy
from libc.stdint cimport uint8_t, uint16_t, uint32_t, uint64_t, int64_t, int32_t, int16_t
from prunefc._mavcrc cimport frame_into

# constants of the encoding, set once by configure() from the Python module's own values
cdef double HOME_LAT, HOME_LON, HOME_ALT, EARTH_R, COS_LAT, RAD_TO_DEG, K_MG
cdef uint32_t MSGID[5]
cdef uint8_t CRC_EXTRA[5]
cdef bint CONFIGURED = False
cdef bint SENSORS_CONFIGURED = False

cdef enum:
    HSQ = 0
    STATE = 1
    TRUTH = 2
    SENSOR = 3
    ENCODERS = 4


def configure(home_lat, home_lon, home_alt, earth_r, cos_lat, rad_to_deg, k_mg, msgids, crc_extras,
              little_endian):
    """Set the encoding's constants (the Python module's own values, so both paths compute alike)."""
    global HOME_LAT, HOME_LON, HOME_ALT, EARTH_R, COS_LAT, RAD_TO_DEG, K_MG
    global CONFIGURED
    if not little_endian:
        raise ValueError("the C packer writes little-endian fields; use the Python path on this host")
    HOME_LAT, HOME_LON, HOME_ALT, EARTH_R = home_lat, home_lon, home_alt, earth_r
    COS_LAT, RAD_TO_DEG, K_MG = cos_lat, rad_to_deg, k_mg
    for i in range(3):
        MSGID[i] = msgids[i]
        CRC_EXTRA[i] = crc_extras[i]
    CONFIGURED = True


def configure_sensors(msgids, crc_extras, little_endian):
    """The ids and CRC extras of ``HIL_SENSOR`` and ``PRUNEFC_HIL_ENCODERS`` (the dialect's own values)."""
    global SENSORS_CONFIGURED
    if not little_endian:
        raise ValueError("the C packer writes little-endian fields; use the Python path on this host")
    MSGID[SENSOR], MSGID[ENCODERS] = msgids
    CRC_EXTRA[SENSOR], CRC_EXTRA[ENCODERS] = crc_extras
    SENSORS_CONFIGURED = True


cdef inline bint _f(uint8_t *p, int off, double v) noexcept nogil:
    """float32 field; False when the cast overflows (struct would refuse the value)."""
    cdef float f = <float>v
    memcpy(p + off, &f, 4)
    return not isinf(f)


cdef inline void _i32(uint8_t *p, int off, int64_t v) noexcept nogil:
    cdef int32_t x = <int32_t>v
    memcpy(p + off, &x, 4)


cdef inline void _i16(uint8_t *p, int off, int64_t v) noexcept nogil:
    cdef int16_t x = <int16_t>v
    memcpy(p + off, &x, 2)


cdef inline void _u16(uint8_t *p, int off, int64_t v) noexcept nogil:
    cdef uint16_t x = <uint16_t>v
    memcpy(p + off, &x, 2)


cdef inline void _u32(uint8_t *p, int off, uint32_t v) noexcept nogil:
    memcpy(p + off, &v, 4)


cdef inline void _u64(uint8_t *p, int off, uint64_t v) noexcept nogil:
    memcpy(p + off, &v, 8)


cdef inline int64_t _clip(double value, double lo, double hi) noexcept nogil:
    """``_clip_int`` for a finite value: round half away from zero, clip to [lo, hi]."""
    cdef double v
    if value >= 0:
        v = trunc(value + 0.5)
    else:
        v = -trunc(-value + 0.5)
    if v < lo:
        v = lo
    elif v > hi:
        v = hi
    return <int64_t>v


cdef inline int _frame(uint8_t *out, const uint8_t *payload, int size, int which, int seq,
                       uint8_t sysid, uint8_t compid) noexcept nogil:
    """Frame ``which`` (a configured message) at ``out``; returns the frame length."""
    return <int>frame_into(out, seq, sysid, compid, MSGID[which], CRC_EXTRA[which], payload, size)


def pack_state(uint64_t t, int seq, uint8_t sysid, uint8_t compid, const double[::1] x, const double[::1] lengths, const double[::1] folds,
               const double[::1] acc, const double[::1] force, const double[::1] moment):
    """The three truth frames (sequence numbers ``seq`` .. ``seq + 2``, from ``sysid``/``compid``) as bytes, or None
    outside the ordinary case.

    ``x`` is the plant state ``[p(3), v(3), q(4), omega(3), n(4)]``; the others are the plant's
    arm lengths, fold angles, body specific force and true disturbance (force NED, moment body).
    """
    cdef uint8_t pl[3][72]
    cdef uint8_t out[3 * 84]
    cdef int i, n
    cdef bint ok = True
    cdef double px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, ax, ay, az
    cdef double lat, lon, alt, speed
    if not CONFIGURED:
        raise RuntimeError("configure() first")
    if x.shape[0] < 13 or lengths.shape[0] != 4 or folds.shape[0] != 4 or acc.shape[0] != 3 \
            or force.shape[0] != 3 or moment.shape[0] != 3:
        raise ValueError("state arrays of the wrong size")
    for i in range(13):
        if not isfinite(x[i]):
            return None
    for i in range(3):
        if not (isfinite(acc[i]) and isfinite(force[i]) and isfinite(moment[i])):
            return None
    for i in range(4):
        if not (isfinite(lengths[i]) and isfinite(folds[i])):
            return None
    # the float32 position and velocity the firmware receives (they also feed integer and derived fields)
    px = <double><float>x[0]
    py = <double><float>x[1]
    pz = <double><float>x[2]
    vx = <double><float>x[3]
    vy = <double><float>x[4]
    vz = <double><float>x[5]
    if isinf(px) or isinf(py) or isinf(pz) or isinf(vx) or isinf(vy) or isinf(vz):
        return None
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    ax, ay, az = acc[0], acc[1], acc[2]
    lat = HOME_LAT + (px / EARTH_R) * RAD_TO_DEG
    lon = HOME_LON + (py / (EARTH_R * COS_LAT)) * RAD_TO_DEG
    alt = HOME_ALT - pz
    speed = trunc(sqrt(vx * vx + vy * vy + vz * vz) * 100.0 + 0.5)
    if speed > 65535.0:
        speed = 65535.0

    # HIL_STATE_QUATERNION (wire order): time, q[4], rates[3], lat, lon, alt, vx, vy, vz, ind, true, acc[3]
    _u64(pl[HSQ], 0, t)
    ok &= _f(pl[HSQ], 8, qw) & _f(pl[HSQ], 12, qx) & _f(pl[HSQ], 16, qy) & _f(pl[HSQ], 20, qz)
    ok &= _f(pl[HSQ], 24, wx) & _f(pl[HSQ], 28, wy) & _f(pl[HSQ], 32, wz)
    _i32(pl[HSQ], 36, _clip(lat * 1e7, -900000000.0, 900000000.0))
    _i32(pl[HSQ], 40, _clip(lon * 1e7, -1800000000.0, 1800000000.0))
    _i32(pl[HSQ], 44, _clip(alt * 1000.0, -2147483648.0, 2147483647.0))
    _i16(pl[HSQ], 48, _clip(vx * 100, -32768.0, 32767.0))
    _i16(pl[HSQ], 50, _clip(vy * 100, -32768.0, 32767.0))
    _i16(pl[HSQ], 52, _clip(vz * 100, -32768.0, 32767.0))
    _u16(pl[HSQ], 54, <int64_t>speed)
    _u16(pl[HSQ], 56, <int64_t>speed)
    _i16(pl[HSQ], 58, _clip(ax * K_MG, -32768.0, 32767.0))
    _i16(pl[HSQ], 60, _clip(ay * K_MG, -32768.0, 32767.0))
    _i16(pl[HSQ], 62, _clip(az * K_MG, -32768.0, 32767.0))
    # PRUNEFC_HIL_STATE: time, position[3], velocity[3], arm_length[4], fold[4]
    _u64(pl[STATE], 0, t)
    ok &= _f(pl[STATE], 8, px) & _f(pl[STATE], 12, py) & _f(pl[STATE], 16, pz)
    ok &= _f(pl[STATE], 20, vx) & _f(pl[STATE], 24, vy) & _f(pl[STATE], 28, vz)
    for i in range(4):
        ok &= _f(pl[STATE], 32 + 4 * i, lengths[i]) & _f(pl[STATE], 48 + 4 * i, folds[i])
    # PRUNEFC_HIL_TRUTH: time, force[3], moment[3]
    _u64(pl[TRUTH], 0, t)
    for i in range(3):
        ok &= _f(pl[TRUTH], 8 + 4 * i, force[i]) & _f(pl[TRUTH], 20 + 4 * i, moment[i])
    if not ok:
        return None
    n = _frame(out, pl[HSQ], 64, HSQ, seq, sysid, compid)
    n += _frame(out + n, pl[STATE], 64, STATE, seq + 1, sysid, compid)
    n += _frame(out + n, pl[TRUTH], 32, TRUTH, seq + 2, sysid, compid)
    return (<char *>out)[:n]


def pack_sensors(uint64_t t, int seq, uint8_t sysid, uint8_t compid, tuple accel, tuple gyro, tuple mag,
                 double p_hpa, double p_alt, double temp, uint32_t bits, tuple enc_l, tuple enc_f):
    """``HIL_SENSOR`` + ``PRUNEFC_HIL_ENCODERS`` (sequence numbers ``seq``, ``seq + 1``) as bytes, or None
    outside the ordinary case (a value that is not finite or beyond float32 range).

    The fields are :meth:`sim_bridge.encoders.SensorEncoder.values`' (HIL_SENSOR's ``diff_pressure``
    and ``id`` zero), in the wire order: time, acc[3], gyro[3], mag[3], abs, diff, alt, temp,
    fields_updated, id; then time, length[4], fold[4].
    """
    cdef uint8_t ps[65]
    cdef uint8_t pe[40]
    cdef uint8_t out[2 * 77]
    cdef int i, n
    cdef bint ok = True
    cdef double v
    if not SENSORS_CONFIGURED:
        raise RuntimeError("configure_sensors() first")
    if len(accel) != 3 or len(gyro) != 3 or len(mag) != 3 or len(enc_l) != 4 or len(enc_f) != 4:
        raise ValueError("sensor tuples of the wrong size")
    _u64(ps, 0, t)
    for i in range(3):
        v = accel[i]
        ok &= isfinite(v) and _f(ps, 8 + 4 * i, v)
        v = gyro[i]
        ok &= isfinite(v) and _f(ps, 20 + 4 * i, v)
        v = mag[i]
        ok &= isfinite(v) and _f(ps, 32 + 4 * i, v)
    ok &= isfinite(p_hpa) and isfinite(p_alt) and isfinite(temp)
    ok &= _f(ps, 44, p_hpa) & _f(ps, 48, 0.0) & _f(ps, 52, p_alt) & _f(ps, 56, temp)
    _u32(ps, 60, bits)
    ps[64] = 0
    _u64(pe, 0, t)
    for i in range(4):
        v = enc_l[i]
        ok &= isfinite(v) and _f(pe, 8 + 4 * i, v)
        v = enc_f[i]
        ok &= isfinite(v) and _f(pe, 24 + 4 * i, v)
    if not ok:
        return None
    n = _frame(out, ps, 65, SENSOR, seq, sysid, compid)
    n += _frame(out + n, pe, 40, ENCODERS, seq + 1, sysid, compid)
    return (<char *>out)[:n]
