# distutils: sources = cext/src/trig.c cext/src/fal_fhan.c cext/src/td.c cext/src/eso.c cext/src/nlsef.c cext/src/virtual.c cext/src/alloc.c cext/src/tick.c cext/src/qmath_q.c cext/src/fal_fhan_q.c cext/src/td_q.c cext/src/eso_q.c cext/src/nlsef_q.c cext/src/virtual_q.c cext/src/alloc_q.c cext/src/tick_q.c cext/src/qconv.c
# distutils: include_dirs = cext/include
"""Cython layer over the C control kernels: what the firmware runs (float32 and fixed point).

``AdrcController`` holds the caller-owned C structs in preallocated numpy
buffers; one :meth:`AdrcController.tick` is one C call and creates no Python
objects (outputs are views onto the C output struct).  ``paper_params`` and the
``PARAM_*`` names describe its parameter vector; the ``FLAG_*`` and ``MODE_*``
numbers are the header's own.  ``wrench_map``, ``alloc_invert`` and
``alloc_saturate`` are the tick's allocation kernels for the PID and LQR
baselines (firmware_py.alloc), so that they allocate exactly as the tick does.
The single-kernel entry points the tests probe the C with are in ``cext._probes``.
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport uint32_t

from cext.pfc cimport (
    PFC_CHAN_NFIELDS, PFC_FLAG_ALLOC_REFUSE, PFC_FLAG_DISARMED, PFC_FLAG_SAT_RP, PFC_FLAG_SAT_THRUST,
    PFC_FLAG_SAT_YAW, PFC_FLAG_SATURATED, PFC_FLAG_TILT_LIMIT, PFC_MODE_ATTITUDE, PFC_MODE_POSITION,
    PFC_PARAMS_NFIELDS, pfc_alloc_invert, pfc_alloc_saturate, pfc_ctrl_reset, pfc_input_t, pfc_output_t,
    pfc_params_paper, pfc_params_size, pfc_params_t, pfc_state_size, pfc_state_t, pfc_tick, pfc_wrench_map,
)
from cext.pfc_q cimport (
    PFC_QA, PFC_QP, pfc_ctrl_reset_q, pfc_input_q_t, pfc_input_to_q, pfc_output_from_q, pfc_output_q_t,
    pfc_params_q_t, pfc_params_to_q, pfc_state_q_size, pfc_state_q_t, pfc_tick_q,
)

cnp.import_array()

KERNELS = ("float32", "fixed")

#: Channel order of the per-channel arrays (ESO state, gains).
CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
#: Per-channel gain fields, in pfc_chan_params_t order (Table 3 rows).
CHANNEL_FIELDS = ("td_r", "td_h", "delta", "beta01", "beta02", "beta03", "b",
                  "nl_h", "nl_c", "nl_r", "k1", "k2")
#: Model fields, in pfc_params_t order after the channels.
MODEL_FIELDS = ("dt", "mass", "g", "ixx", "iyy", "izz", "kf", "km", "speed_min",
                "speed_max", "tilt_max", "min_up_acc", "lever_ref", "guard_min")
#: Every parameter, flat: "x.td_r", ..., "yaw.k2", "dt", ..., "guard_min".
PARAM_NAMES = tuple(f"{c}.{f}" for c in CHANNELS for f in CHANNEL_FIELDS) + MODEL_FIELDS
PARAM_INDEX = {n: i for i, n in enumerate(PARAM_NAMES)}

assert len(CHANNEL_FIELDS) == PFC_CHAN_NFIELDS
assert len(PARAM_NAMES) == PFC_PARAMS_NFIELDS
assert pfc_params_size() == 4 * PFC_PARAMS_NFIELDS

# the header's numbers, not typed again (prunefc.conventions is their build-free copy, tested)
FLAG_SAT_YAW = PFC_FLAG_SAT_YAW
FLAG_SAT_RP = PFC_FLAG_SAT_RP
FLAG_SAT_THRUST = PFC_FLAG_SAT_THRUST
FLAG_ALLOC_REFUSE = PFC_FLAG_ALLOC_REFUSE
FLAG_TILT_LIMIT = PFC_FLAG_TILT_LIMIT
FLAG_DISARMED = PFC_FLAG_DISARMED
FLAG_SATURATED = PFC_FLAG_SATURATED
MODE_POSITION = PFC_MODE_POSITION
MODE_ATTITUDE = PFC_MODE_ATTITUDE

STATE_SIZE = pfc_state_size()
INPUT_NFLOATS = sizeof(pfc_input_t) // 4
OUTPUT_NFLOATS = sizeof(pfc_output_t) // 4


def paper_params():
    """The ``paper`` preset (Table 3 + the paper airframe) as a float32 array in PARAM_NAMES order."""
    p = np.zeros(PFC_PARAMS_NFIELDS, dtype=np.float32)
    cdef float[::1] pv = p
    pfc_params_paper(<pfc_params_t *> &pv[0])
    return p


cdef class AdrcController:
    """The float32 ADRC control tick over caller-owned, preallocated C structs.

    ``tick(pos, vel, quat, omega, arm_len, fold)`` takes contiguous float32
    arrays and returns the flag bits; the results are in the preallocated
    arrays ``rotor_cmd``, ``wrench``, ``wrench_achieved``, ``att_ref``,
    ``euler`` (views onto the C output struct, overwritten every tick).
    """
    cdef pfc_params_t *_p
    cdef pfc_state_t *_s
    cdef pfc_input_t *_in
    cdef pfc_output_t *_out
    cdef pfc_params_q_t *_pq
    cdef pfc_state_q_t *_sq
    cdef pfc_input_q_t *_inq
    cdef pfc_output_q_t *_outq
    cdef int _fixed
    cdef int _dirty
    cdef readonly object params, state_buffer, input_buffer, output_buffer
    cdef readonly object q_params_buffer, q_state_buffer, q_input_buffer, q_output_buffer
    cdef readonly object rotor_cmd, wrench, wrench_achieved, att_ref, euler
    cdef readonly object td_v1, td_v2, eso_z1, eso_z2, eso_z3, u_applied

    def __init__(self, params=None, kernels="float32"):
        """``params``: an array in PARAM_NAMES order, or None for the paper preset;
        ``kernels``: "float32" or "fixed" (Q-format build), switchable later."""
        self.params = paper_params() if params is None else np.array(params, dtype=np.float32).copy()
        if self.params.shape != (PFC_PARAMS_NFIELDS,):
            raise ValueError(f"params must have {PFC_PARAMS_NFIELDS} entries")
        # float32 words so that the struct is 4-byte aligned (numpy aligns to 16)
        self.state_buffer = np.zeros((STATE_SIZE + 3) // 4, dtype=np.float32)
        self.input_buffer = np.zeros(INPUT_NFLOATS, dtype=np.float32)
        self.output_buffer = np.zeros(OUTPUT_NFLOATS, dtype=np.float32)
        cdef float[::1] pv = self.params
        cdef float[::1] sv = self.state_buffer
        cdef float[::1] iv = self.input_buffer
        cdef float[::1] ov = self.output_buffer
        self._p = <pfc_params_t *> &pv[0]
        self._s = <pfc_state_t *> &sv[0]
        self._in = <pfc_input_t *> &iv[0]
        self._out = <pfc_output_t *> &ov[0]
        self.q_params_buffer = np.zeros((sizeof(pfc_params_q_t) + 3) // 4, dtype=np.int32)
        self.q_state_buffer = np.zeros((pfc_state_q_size() + 3) // 4, dtype=np.int32)
        self.q_input_buffer = np.zeros((sizeof(pfc_input_q_t) + 3) // 4, dtype=np.int32)
        self.q_output_buffer = np.zeros((sizeof(pfc_output_q_t) + 3) // 4, dtype=np.int32)
        cdef int[::1] qpv = self.q_params_buffer
        cdef int[::1] qsv = self.q_state_buffer
        cdef int[::1] qiv = self.q_input_buffer
        cdef int[::1] qov = self.q_output_buffer
        self._pq = <pfc_params_q_t *> &qpv[0]
        self._sq = <pfc_state_q_t *> &qsv[0]
        self._inq = <pfc_input_q_t *> &qiv[0]
        self._outq = <pfc_output_q_t *> &qov[0]
        if kernels not in KERNELS:
            raise ValueError(f"kernels must be one of {KERNELS}")
        self._fixed = kernels == "fixed"
        self._dirty = 1
        ob = self.output_buffer
        self.rotor_cmd = ob[0:4]
        self.wrench = ob[4:8]
        self.wrench_achieved = ob[8:12]
        self.att_ref = ob[12:15]
        self.euler = ob[15:18]
        sb = self.state_buffer
        self.td_v1 = sb[0:12:2]
        self.td_v2 = sb[1:12:2]
        self.eso_z1 = sb[12:30:3]
        self.eso_z2 = sb[13:30:3]
        self.eso_z3 = sb[14:30:3]
        self.u_applied = sb[30:36]
        self._in.quat[0] = 1.0
        self.reset()

    def reset(self):
        """pfc_ctrl_reset (both builds): channels re-seed from the next measurement."""
        self._sync_q()
        pfc_ctrl_reset(self._s, self._p)
        pfc_ctrl_reset_q(self._sq, self._pq)

    cdef int _sync_q(self):
        cdef int bad = 0
        if self._dirty:
            bad = pfc_params_to_q(self._p, self._pq)
            self._dirty = 0
        return bad

    def params_changed(self) -> int:
        """Call after writing ``params`` directly; returns the number of gains the
        fixed-point build had to clip (0 when every gain is representable)."""
        self._dirty = 1
        return self._sync_q()

    property kernels:
        """"float32" or "fixed"; switching re-seeds the newly selected build."""
        def __get__(self):
            return "fixed" if self._fixed else "float32"
        def __set__(self, value):
            if value not in KERNELS:
                raise ValueError(f"kernels must be one of {KERNELS}")
            fixed = value == "fixed"
            if fixed != self._fixed:
                self._fixed = fixed
                self._sync_q()
                if fixed:
                    pfc_ctrl_reset_q(self._sq, self._pq)
                else:
                    pfc_ctrl_reset(self._s, self._p)

    # -- parameters (not on the hot path)
    def set_param(self, str name, double value):
        """Set one parameter by its PARAM_NAMES name; takes effect next tick."""
        self.params[PARAM_INDEX[name]] = value
        self._dirty = 1

    def get_param(self, str name):
        """Current value of one parameter."""
        return float(self.params[PARAM_INDEX[name]])

    def set_params(self, values):
        """Replace every parameter (an array in PARAM_NAMES order)."""
        self.params[:] = np.asarray(values, dtype=np.float32)
        self._dirty = 1

    # -- setpoints and arming
    def set_position_target(self, double x, double y, double z, double yaw):
        """Position mode: NED position and yaw (rad)."""
        self._in.mode = PFC_MODE_POSITION
        self._in.sp[0] = x; self._in.sp[1] = y; self._in.sp[2] = z; self._in.sp[3] = yaw

    def set_attitude_target(self, double roll, double pitch, double yaw, double thrust_n):
        """Attitude mode: Euler references (rad) and total thrust (N)."""
        self._in.mode = PFC_MODE_ATTITUDE
        self._in.sp[0] = roll; self._in.sp[1] = pitch; self._in.sp[2] = yaw; self._in.sp[3] = thrust_n

    def set_armed(self, bint armed):
        """Disarmed ticks command speed_min and keep re-seeding the channels."""
        self._in.armed = 1 if armed else 0

    property armed:
        def __get__(self):
            return bool(self._in.armed)

    property flags:
        def __get__(self):
            return self._out.flags

    property guard:
        def __get__(self):
            return self._out.guard

    # -- the hot path
    def tick(self, const float[::1] pos, const float[::1] vel, const float[::1] quat,
             const float[::1] omega, const float[::1] arm_len, const float[::1] fold):
        """One control tick from float32 measurements; returns the flag bits."""
        cdef int i
        cdef pfc_input_t *inp = self._in
        for i in range(3):
            inp.pos[i] = pos[i]; inp.vel[i] = vel[i]; inp.omega[i] = omega[i]
        for i in range(4):
            inp.quat[i] = quat[i]; inp.arm_len[i] = arm_len[i]; inp.fold[i] = fold[i]
        return self._run()

    cdef uint32_t _run(self):
        if not self._fixed:
            return pfc_tick(self._s, self._p, self._in, self._out)
        if self._dirty:
            self._sync_q()
        pfc_input_to_q(self._in, self._inq)
        pfc_tick_q(self._sq, self._pq, self._inq, self._outq)
        pfc_output_from_q(self._outq, self._out)
        return self._out.flags

    def tick_packed(self, const float[::1] meas):
        """One tick from a packed float32 vector [pos3, vel3, quat4, omega3, len4, fold4] (21)."""
        cdef int i
        cdef float *dst = <float *> self._in
        for i in range(21):
            dst[i] = meas[i]
        return self._run()

    def eso_state(self):
        """Copies of (z1[6], z2[6], z3[6], u[6]): ESO estimates and applied virtual controls,
        in SI units, from whichever build is selected."""
        if not self._fixed:
            return (self.eso_z1.copy(), self.eso_z2.copy(), self.eso_z3.copy(), self.u_applied.copy())
        z = np.empty((4, 6))
        cdef int i
        for i in range(6):
            sc = 2.0 ** -(PFC_QP if i < 3 else PFC_QA)
            z[0, i] = self._sq.eso[i].z1 * sc
            z[1, i] = self._sq.eso[i].z2 * sc
            z[2, i] = self._sq.eso[i].z3 * sc
            z[3, i] = self._sq.u[i] * sc
        return z[0], z[1], z[2], z[3]

    def td_state(self):
        """(v1[6], v2[6]) of the TDs, SI units, from whichever build is selected."""
        if not self._fixed:
            return self.td_v1.copy(), self.td_v2.copy()
        v = np.empty((2, 6))
        cdef int i
        for i in range(6):
            sc = 2.0 ** -(PFC_QP if i < 3 else PFC_QA)
            v[0, i] = self._sq.td[i].v1 * sc
            v[1, i] = self._sq.td[i].v2 * sc
        return v[0], v[1]

    def run_trace(self, const float[:, ::1] meas, const float[:, ::1] sp, const int[::1] mode,
                  const int[::1] armed, float[:, ::1] rotor_out, unsigned int[::1] flags_out):
        """Replay a whole recorded trace in C, one tick per row (meas rows of 21 as
        :meth:`tick_packed`, sp rows of 4, mode and armed per row); rotor commands and flags out."""
        cdef Py_ssize_t k
        cdef int i
        cdef float *dst = <float *> self._in
        for k in range(meas.shape[0]):
            for i in range(21):
                dst[i] = meas[k, i]
            for i in range(4):
                self._in.sp[i] = sp[k, i]
            self._in.mode = mode[k]
            self._in.armed = armed[k]
            flags_out[k] = self._run()
            for i in range(4):
                rotor_out[k, i] = self._out.rotor_cmd[i]


#: Alias used by the controller: one tick object.
Tick = AdrcController


# ---------------------------------------------------------------- allocation (the baselines' allocator)
def _f32(a):
    return np.ascontiguousarray(a, dtype=np.float32)


def wrench_map(lengths, folds, float kf, float km):
    """C (4x4) from one arm state, or (n,4,4) from (n,4) arrays."""
    cdef const float[:, ::1] lv = _f32(lengths).reshape(-1, 4)
    cdef const float[:, ::1] fv = _f32(folds).reshape(-1, 4)
    out = np.empty((lv.shape[0], 4, 4), dtype=np.float32)
    cdef float[:, :, ::1] ov = out
    cdef Py_ssize_t i
    for i in range(lv.shape[0]):
        pfc_wrench_map(&lv[i, 0], &fv[i, 0], kf, km, &ov[i, 0, 0])
    return out[0] if np.ndim(lengths) == 1 else out


def alloc_invert(C, float kf, float km, float lever_ref, float guard_min):
    """Guarded inverse of (n,4,4) maps: returns (guard (n,), Cn_inv (n,4,4) or NaN where refused)."""
    cdef const float[:, :, ::1] cv = _f32(C).reshape(-1, 4, 4)
    n = cv.shape[0]
    inv = np.full((n, 4, 4), np.nan, dtype=np.float32)
    g = np.empty(n, dtype=np.float32)
    cdef float[:, :, ::1] iv = inv
    cdef float[::1] gv = g
    cdef Py_ssize_t i
    for i in range(n):
        gv[i] = pfc_alloc_invert(&cv[i, 0, 0], kf, km, lever_ref, guard_min, &iv[i, 0, 0])
    return g, inv


def alloc_saturate(Cn_inv, U, float kf, float km, float lever_ref, float n2_min, float n2_max):
    """Prioritised allocation for (n,4,4) inverses and (n,4) wrenches: returns (n2 (n,4), flags (n,))."""
    cdef const float[:, :, ::1] cv = _f32(Cn_inv).reshape(-1, 4, 4)
    cdef const float[:, ::1] uv = _f32(U).reshape(-1, 4)
    n = uv.shape[0]
    n2 = np.empty((n, 4), dtype=np.float32)
    fl = np.empty(n, dtype=np.int32)
    cdef float[:, ::1] nv = n2
    cdef int[::1] flv = fl
    cdef Py_ssize_t i
    for i in range(n):
        flv[i] = pfc_alloc_saturate(&cv[i if cv.shape[0] > 1 else 0, 0, 0], &uv[i, 0], kf, km,
                                    lever_ref, n2_min, n2_max, &nv[i, 0])
    return n2, fl

