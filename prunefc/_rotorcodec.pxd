# The per-tick rotor codec of prunefc.hilcodec in C, for its Cython users (prunefc/_hilcodec.pyx and the
# control task's body, cext/_kernels.pyx FlightTick): one definition, inlined where it is cimported.
# encode_rotor_controls / decode_rotor_controls (numpy) are what these must equal, operation by operation.
from libc.math cimport isfinite


cdef inline double clip01(double x) noexcept nogil:
    # numpy's clip(x, 0, 1) as hilcodec uses it: max then min, so NaN passes and -0.0 stays -0.0
    if 0.0 > x:
        x = 0.0
    if 1.0 < x:
        x = 1.0
    return x


cdef inline float encode_rotor(double speed_cmd, double speed_max) noexcept nogil:
    """One rotor's ``HIL_ACTUATOR_CONTROLS.controls`` value (float32, [0, 1]) for its speed command (rad/s)."""
    return <float>clip01(speed_cmd / speed_max)


cdef inline double decode_control(double control, double speed_max) noexcept nogil:
    """The speed command (rad/s) the plant applies for one float32-exact control: non-finite -> 0, clipped."""
    return clip01(control) * speed_max if isfinite(control) else 0.0
