# The MAVLink frame CRC for the Cython packers and scanner (prunefc/_mavscan.pyx, sim_bridge/_hilwire.pyx):
# one definition, inlined where it is cimported.
from libc.stdint cimport uint8_t, uint16_t


cdef inline uint16_t crc_x25(const uint8_t *p, Py_ssize_t n, uint16_t crc) noexcept nogil:
    """MCRF4XX (the X.25 CRC MAVLink uses) over ``n`` bytes, continued from ``crc`` (0xFFFF to start)."""
    cdef Py_ssize_t i
    cdef uint8_t tmp
    for i in range(n):
        tmp = p[i] ^ <uint8_t>(crc & 0xFF)
        tmp = tmp ^ <uint8_t>(tmp << 4)
        crc = (crc >> 8) ^ (<uint16_t>tmp << 8) ^ (<uint16_t>tmp << 3) ^ (tmp >> 4)
    return crc
