# The MAVLink 2 frame CRC and frame writer for the Cython packers and scanner (prunefc/_mavscan.pyx,
# sim_bridge/_hilwire.pyx): one definition, inlined where it is cimported.
from libc.stdint cimport uint8_t, uint16_t, uint32_t
from libc.string cimport memcpy


cdef inline uint16_t crc_x25(const uint8_t *p, Py_ssize_t n, uint16_t crc) noexcept nogil:
    """MCRF4XX (the X.25 CRC MAVLink uses) over ``n`` bytes, continued from ``crc`` (0xFFFF to start)."""
    cdef Py_ssize_t i
    cdef uint8_t tmp
    for i in range(n):
        tmp = p[i] ^ <uint8_t>(crc & 0xFF)
        tmp = tmp ^ <uint8_t>(tmp << 4)
        crc = (crc >> 8) ^ (<uint16_t>tmp << 8) ^ (<uint16_t>tmp << 3) ^ (tmp >> 4)
    return crc


cdef inline Py_ssize_t frame_into(uint8_t *o, int seq, int sysid, int compid, uint32_t msgid, uint8_t extra,
                                  const uint8_t *pl, Py_ssize_t plen) noexcept nogil:
    """One MAVLink 2 frame at ``o`` (room for 12 + plen bytes): header, the payload without its trailing
    zeros (one kept), CRC with the message's extra byte; returns the frame's length."""
    while plen > 1 and pl[plen - 1] == 0:
        plen -= 1
    o[0] = 0xFD
    o[1] = <uint8_t>plen
    o[2] = 0
    o[3] = 0
    o[4] = <uint8_t>(seq & 0xFF)
    o[5] = <uint8_t>sysid
    o[6] = <uint8_t>compid
    o[7] = msgid & 0xFF
    o[8] = (msgid >> 8) & 0xFF
    o[9] = (msgid >> 16) & 0xFF
    if plen:
        memcpy(o + 10, pl, plen)
    cdef uint16_t crc = crc_x25(&extra, 1, crc_x25(o + 1, 9 + plen, 0xFFFF))
    o[10 + plen] = crc & 0xFF
    o[11 + plen] = crc >> 8
    return 12 + plen
