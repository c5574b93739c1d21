"""The MAVLink 2 frame scanner of :mod:`prunefc.mavwire` in C: same frames, same counters, same leftovers;
its one-frame framer (:func:`frame_v2`), and the firmware's actuator frames (:class:`ActuatorFrames`).

:class:`prunefc.mavwire.PyScanner` is the definition; this is the per-tick
path of both ends of the HIL link, where the Python scanner's byte slicing and
per-frame CRC calls cost more than the control law.  Every decision is the
Python one, in the same order (find the next magic byte, try a whole valid
frame there, else wait, skip as "ignored" or count as "bad" and rescan from the
next byte), so both give the same output on any byte stream;
``tests/prunefc/test_mavwire_scanner.py`` feeds both random streams of frames,
junk and damaged frames cut at random points and compares everything.
"""
from cpython.bytearray cimport PyByteArray_AS_STRING, PyByteArray_GET_SIZE
from cpython.bytes cimport PyBytes_AS_STRING, PyBytes_FromStringAndSize
from libc.stdint cimport uint8_t, uint16_t, uint32_t, uint64_t
from libc.string cimport memchr, memcpy
from prunefc._mavcrc cimport crc_x25, frame_into


cdef inline Py_ssize_t _find(const uint8_t *p, Py_ssize_t start, Py_ssize_t n) noexcept nogil:
    """Index of the next 0xFD at or after ``start`` (below ``n``), or -1."""
    if start >= n:
        return -1
    cdef const void *hit = memchr(p + start, 0xFD, n - start)
    return -1 if hit == NULL else <Py_ssize_t>(<const uint8_t *>hit - p)


cdef class CScanner:
    """:class:`prunefc.mavwire.PyScanner` in C (the same constructor, ``feed`` and counters)."""

    cdef public bytearray _buf
    cdef public list raw
    cdef public Py_ssize_t bad, ignored, frames
    cdef dict _known

    def __init__(self, classes, wanted=None):
        self._known = {c.id: (c.unpacker if wanted is None or c.id in wanted else None, c.crc_extra)
                       for c in classes}
        self._buf = bytearray()
        self.raw = []
        self.bad = 0
        self.ignored = 0
        self.frames = 0

    cdef object _valid_at(self, const uint8_t *p, Py_ssize_t i, Py_ssize_t n):
        """(msgid, sysid, compid, fields, end) of a whole valid known frame at ``i``, else None."""
        cdef Py_ssize_t plen, end, size
        cdef uint32_t msgid
        cdef uint16_t crc
        if n - i < 12 or p[i] != 0xFD or p[i + 2]:
            return None
        plen = p[i + 1]
        end = i + 12 + plen
        if end > n:
            return None
        msgid = p[i + 7] | (<uint32_t>p[i + 8] << 8) | (<uint32_t>p[i + 9] << 16)
        known = self._known.get(msgid)
        if known is None:
            return None
        unpacker, crc_extra = known
        cdef uint8_t extra = <uint8_t>crc_extra
        crc = crc_x25(&extra, 1, crc_x25(p + i + 1, 9 + plen, 0xFFFF))
        if crc != (p[end - 2] | (<uint16_t>p[end - 1] << 8)):
            return None
        if unpacker is None:
            return msgid, p[i + 5], p[i + 6], None, end
        size = unpacker.size
        if plen >= size:
            fields = unpacker.unpack_from(self._buf, i + 10)
        else:                                   # MAVLink 2 dropped the payload's trailing zeros
            fields = unpacker.unpack_from((<bytes>(<char *>p)[i + 10:i + 10 + plen]) + bytes(size - plen))
        return msgid, p[i + 5], p[i + 6], fields, end

    cdef bint _valid_after(self, const uint8_t *p, Py_ssize_t start, Py_ssize_t n):
        cdef Py_ssize_t j = _find(p, start, n)
        while 0 <= j < n:
            if self._valid_at(p, j, n) is not None:
                return True
            j = _find(p, j + 1, n)
        return False

    def feed(self, data):
        """Append ``data``; return every whole valid known frame now in the buffer."""
        cdef bytearray buf = self._buf
        buf += data
        cdef const uint8_t *p = <const uint8_t *>PyByteArray_AS_STRING(buf)
        cdef Py_ssize_t n = PyByteArray_GET_SIZE(buf)
        cdef Py_ssize_t i = 0, j, end
        cdef uint32_t msgid
        out = []
        raw = self.raw = []
        while True:
            j = _find(p, i, n)
            if j < 0:
                if i < n:
                    self.bad += 1
                i = n
                break
            if j > i:
                self.bad += 1              # bytes between frames
            i = j
            if n - i < 12:
                break
            got = self._valid_at(p, i, n)
            if got is not None:
                end = got[4]
                out.append(got[:4])
                raw.append((<char *>p)[i:end])
                self.frames += 1
                i = end
                continue
            end = i + 12 + p[i + 1] + (13 if p[i + 2] & 1 else 0)
            if end > n and not self._valid_after(p, i + 1, n):
                break                      # possibly a real frame still arriving
            msgid = p[i + 7] | (<uint32_t>p[i + 8] << 8) | (<uint32_t>p[i + 9] << 16)
            if (msgid not in self._known or p[i + 2]) and (end == n or (end < n and (p[end] == 0xFD
                                                                                    or p[end] == 0xFE))):
                self.ignored += 1          # looks like a frame of another id, or signed: not ours to check
            else:
                self.bad += 1
            i += 1
        del buf[:i]
        if len(buf) > 1 << 16:             # a stream that never frames: do not grow without bound
            self.bad += 1
            buf.clear()
        return out


def frame_v2(int seq, int sysid, int compid, uint32_t msgid, bytes crc_extra, bytes payload):
    """:func:`prunefc.mavwire.frame_v2_python` in C: header, payload without trailing zeros (one kept), CRC."""
    cdef Py_ssize_t plen = len(payload)
    if len(crc_extra) != 1:
        raise ValueError("crc_extra is one byte")
    if plen > 255:
        raise ValueError(f"payload of {plen} bytes: MAVLink 2 carries at most 255")
    cdef uint8_t buf[12 + 255]
    cdef Py_ssize_t n = frame_into(buf, seq, sysid, compid, msgid,
                                    (<const uint8_t *>PyBytes_AS_STRING(crc_extra))[0],
                                    <const uint8_t *>PyBytes_AS_STRING(payload), plen)
    return PyBytes_FromStringAndSize(<char *>buf, n)


cdef class ActuatorFrames:
    """The firmware's two actuator frames of a tick in one call: ``PRUNEFC_HIL_ARM_CONTROLS`` then
    ``HIL_ACTUATOR_CONTROLS``, the same bytes as the two ``prunefc.mavwire.Framer`` encoders (tested).

    ``ActuatorFrames(arm_cls, actuator_cls, sysid, compid)`` takes the dialect's two message classes and
    refuses (ValueError) a layout other than the one packed here (``<Q4f4f``; ``<QQ16fB``) or a
    big-endian host. :meth:`pack` takes the float32 arrays as they are, so no float is boxed.
    """
    cdef uint32_t arm_id, act_id
    cdef uint8_t arm_extra, act_extra
    cdef int sysid, compid
    cdef const float[::1] b_len, b_fold, b_ctrl
    cdef readonly object bound, framer

    def __init__(self, arm_cls, actuator_cls, int sysid, int compid):
        import sys
        if (arm_cls.unpacker.format, actuator_cls.unpacker.format) != ("<Q4f4f", "<QQ16fB") \
                or sys.byteorder != "little":
            raise ValueError("a layout (or byte order) this packer does not know")
        self.arm_id, self.arm_extra = arm_cls.id, arm_cls.crc_extra
        self.act_id, self.act_extra = actuator_cls.id, actuator_cls.crc_extra
        self.sysid, self.compid = sysid, compid

    def bind(self, lengths, folds, controls, framer=None):
        """Keep these three float32 arrays for :meth:`pack_bound` (the firmware's are the same every tick),
        and the ``prunefc.mavwire.Framer`` whose sequence :meth:`pack_next` uses and advances."""
        self._check(lengths, folds, controls)
        self.b_len, self.b_fold, self.b_ctrl = lengths, folds, controls
        self.bound = (lengths, folds, controls)
        self.framer = framer

    def pack_next(self, uint64_t time_usec, uint64_t flags, uint8_t mode):
        """:meth:`pack_bound` at the bound framer's sequence number, which then moves on by two."""
        if self.bound is None or self.framer is None:
            raise ValueError("nothing bound")
        fr = self.framer
        cdef int seq = fr.seq
        out = self._pack(seq, time_usec, self.b_len, self.b_fold, self.b_ctrl, flags, mode)
        fr.seq = (seq + 2) & 0xFF
        return out

    def pack_bound(self, int seq, uint64_t time_usec, uint64_t flags, uint8_t mode):
        """:meth:`pack` on the arrays given to :meth:`bind`."""
        if self.bound is None:
            raise ValueError("nothing bound")
        return self._pack(seq, time_usec, self.b_len, self.b_fold, self.b_ctrl, flags, mode)

    def pack(self, int seq, uint64_t time_usec, const float[::1] lengths, const float[::1] folds,
             const float[::1] controls, uint64_t flags, uint8_t mode):
        """Both frames (sequence numbers ``seq`` and ``seq + 1``) as one bytes object."""
        self._check(lengths, folds, controls)
        return self._pack(seq, time_usec, lengths, folds, controls, flags, mode)

    @staticmethod
    def _check(const float[::1] lengths, const float[::1] folds, const float[::1] controls):
        if lengths.shape[0] != 4 or folds.shape[0] != 4 or controls.shape[0] != 16:
            raise ValueError("4 lengths, 4 folds and 16 controls")

    cdef bytes _pack(self, int seq, uint64_t time_usec, const float[::1] lengths, const float[::1] folds,
                     const float[::1] controls, uint64_t flags, uint8_t mode):
        cdef uint8_t pl[81]
        cdef uint8_t out[2 * 12 + 40 + 81]
        memcpy(pl, &time_usec, 8)
        memcpy(pl + 8, &lengths[0], 16)
        memcpy(pl + 24, &folds[0], 16)
        cdef Py_ssize_t n = frame_into(out, seq, self.sysid, self.compid, self.arm_id, self.arm_extra, pl, 40)
        memcpy(pl + 8, &flags, 8)
        memcpy(pl + 16, &controls[0], 64)
        pl[80] = mode
        n += frame_into(out + n, seq + 1, self.sysid, self.compid, self.act_id, self.act_extra, pl, 81)
        return PyBytes_FromStringAndSize(<char *>out, n)
