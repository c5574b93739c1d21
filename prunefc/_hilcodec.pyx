"""The per-tick rotor codec of :mod:`prunefc.hilcodec` in C: the same values, bit for bit.

``encode_rotor_controls`` / ``decode_rotor_controls`` there (numpy) are the definitions;
these do the same operations in the same order in double precision (division, then
numpy's clip as ``max`` then ``min``: NaN passes, -0.0 stays -0.0; the float32 rounding
a C ``(float)`` cast, as numpy's) and return plain floats. ``tests/prunefc/test_hilcodec.py``
compares both with the numpy reference functions on edge cases.
"""
from prunefc._rotorcodec cimport decode_control, encode_rotor

cdef list _IDLE12 = [0.0] * 12


def rotor_controls(rotor_speed_cmd, double speed_max):
    """The 16 ``HIL_ACTUATOR_CONTROLS.controls`` (float32-exact floats) for four rotor speed commands (rad/s)."""
    cdef double a, b, c, d
    a, b, c, d = rotor_speed_cmd
    return [<double>encode_rotor(a, speed_max), <double>encode_rotor(b, speed_max),
            <double>encode_rotor(c, speed_max), <double>encode_rotor(d, speed_max)] + _IDLE12


def rotor_commands(controls, double speed_max):
    """Rotor speed commands (rad/s) from the first four float32-exact controls: non-finite -> 0, clipped."""
    cdef double c
    cdef int i
    out = [0.0, 0.0, 0.0, 0.0]
    for i in range(4):
        c = controls[i]
        out[i] = decode_control(c, speed_max)
    return out
