# distutils: sources = cext/src/trig.c cext/src/fal_fhan.c cext/src/td.c cext/src/eso.c cext/src/nlsef.c cext/src/virtual.c cext/src/alloc.c cext/src/tick.c cext/src/qmath_q.c cext/src/fal_fhan_q.c cext/src/td_q.c cext/src/eso_q.c cext/src/nlsef_q.c cext/src/virtual_q.c cext/src/alloc_q.c cext/src/tick_q.c cext/src/qconv.c cext/src/est_common.c cext/src/est_ekf.c cext/src/est_cf.c cext/src/base_common.c cext/src/base_pid.c cext/src/base_lqr.c
# distutils: include_dirs = cext/include
"""Cython layer over the C control kernels: what the firmware runs (float32 and fixed point).

``AdrcController`` holds the caller-owned C structs in preallocated numpy
buffers; one :meth:`AdrcController.tick` is one C call and creates no Python
objects (outputs are views onto the C output struct).  ``paper_params`` and the
``PARAM_*`` names describe its parameter vector; the ``FLAG_*`` and ``MODE_*``
numbers are the header's own.  ``wrench_map``, ``alloc_invert`` and
``alloc_saturate`` are the tick's allocation kernels for the PID and LQR
baselines (firmware_py.alloc), so that they allocate exactly as the tick does.
``PidKernel`` and ``LqrKernel`` are the PID and LQR baselines as float32 C kernels
(cext/include/pfc_base.h), with the ADRC tick's inputs, outputs and allocation.
``Estimator`` is the onboard state estimator (cext/include/pfc_est.h: EKF or
complementary filter), in the same style: caller-owned structs in numpy
buffers, one C call per tick (docs/estimator.md).
The single-kernel entry points the tests probe the C with are in ``cext._probes``.
"""
import math

import numpy as np
cimport numpy as cnp
from prunefc._rotorcodec cimport decode_control, encode_rotor
from libc.stdint cimport uint32_t, uint64_t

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

from cext.pfc_base cimport (
    PFC_BASE_MODEL_NFIELDS, PFC_LQR_NFIELDS, PFC_LQR_NU, PFC_LQR_NX, PFC_PID_NFIELDS, pfc_lqr_params_changed,
    pfc_lqr_params_t, pfc_lqr_reset, pfc_lqr_state_size, pfc_lqr_state_t, pfc_lqr_tick, pfc_pid_params_t,
    pfc_pid_reset, pfc_pid_state_size, pfc_pid_state_t, pfc_pid_tick,
)
from cext.pfc_est cimport (
    PFC_EST_ACCEL_ERROR, PFC_EST_ALIGNED, PFC_EST_ATTITUDE, PFC_EST_BAD_INPUT, PFC_EST_CF_ACTIVE,
    PFC_EST_DIVERGED, PFC_EST_GPS_GLITCH, PFC_EST_GPS_TIMEOUT, PFC_EST_HGT_REJECT, PFC_EST_HIST_DIV,
    PFC_EST_HIST_LEN, PFC_EST_JOB_BARO, PFC_EST_JOB_GPS, PFC_EST_JOB_GPS_POS, PFC_EST_JOB_MAG, PFC_EST_JOB_NONE, PFC_EST_JOB_PRED,
    PFC_EST_MAG_REJECT, PFC_EST_MAX_DELAY, PFC_EST_NUMERIC, PFC_EST_NX, PFC_EST_PARAMS_NFIELDS,
    PFC_EST_POS_HORIZ_ABS, PFC_EST_POS_HORIZ_REL, PFC_EST_POS_VERT_ABS, PFC_EST_VELOCITY_HORIZ,
    PFC_EST_VELOCITY_VERT, PFC_SENS_BARO, PFC_SENS_GPS, PFC_SENS_IMU, PFC_SENS_MAG, PFC_SENS_NFLOATS,
    PFC_EST_GPS_YAW, PFC_EST_GPS_YAW_REJECT, PFC_EST_JOB_GPS_YAW, PFC_SENS_GPS_YAW,
    pfc_est_output_size, pfc_est_output_t, pfc_est_params_default, pfc_est_params_size, pfc_est_params_t,
    pfc_est_reset, pfc_est_sens_size, pfc_est_state_size, pfc_est_state_t, pfc_est_step, pfc_sens_t,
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


cdef class _TickIO:
    """The tick's input and output structs in numpy buffers, as the ADRC and the baselines share them:
    arming, the measurements in (:meth:`tick`, :meth:`tick_packed`, :meth:`run_trace`), the flags and
    guard out, and the output views ``rotor_cmd``, ``wrench``, ``wrench_achieved``, ``att_ref``,
    ``euler`` (overwritten every tick).  A subclass runs its kernel in ``_run``."""
    cdef pfc_input_t *_in
    cdef pfc_output_t *_out
    cdef readonly object input_buffer, output_buffer
    cdef readonly object rotor_cmd, wrench, wrench_achieved, att_ref, euler

    cdef _init_io(self):
        self.input_buffer = np.zeros(INPUT_NFLOATS, dtype=np.float32)
        self.output_buffer = np.zeros(OUTPUT_NFLOATS, dtype=np.float32)
        cdef float[::1] iv = self.input_buffer
        cdef float[::1] ov = self.output_buffer
        self._in = <pfc_input_t *> &iv[0]
        self._out = <pfc_output_t *> &ov[0]
        ob = self.output_buffer
        self.rotor_cmd = ob[0:4]
        self.wrench = ob[4:8]
        self.wrench_achieved = ob[8:12]
        self.att_ref = ob[12:15]
        self.euler = ob[15:18]
        self._in.quat[0] = 1.0

    def set_armed(self, bint armed):
        """Disarmed ticks command speed_min (the ADRC keeps re-seeding its channels, the baselines hold
        their integrators at zero)."""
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

    cdef uint32_t _run(self):
        return 0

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

    def tick_packed(self, const float[::1] meas):
        """One tick from a packed float32 vector [pos3, vel3, quat4, omega3, len4, fold4] (21)."""
        cdef int i
        cdef float *dst = <float *> self._in
        for i in range(21):
            dst[i] = meas[i]
        return self._run()

    def run_trace(self, const float[:, ::1] meas, const float[:, ::1] sp, const int[::1] mode,
                  const int[::1] armed, float[:, ::1] rotor_out, unsigned int[::1] flags_out,
                  float[:, ::1] wrench_out=None):
        """Replay a whole recorded trace in C, one tick per row (meas rows of 21 as :meth:`tick_packed`,
        sp rows of 4 taken as given, mode and armed per row); rotor commands and flags out, and
        optionally the requested wrench per row."""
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
                if wrench_out is not None:
                    wrench_out[k, i] = self._out.U[i]


cdef class AdrcController(_TickIO):
    """The float32 ADRC control tick over caller-owned, preallocated C structs.

    ``tick(pos, vel, quat, omega, arm_len, fold)`` takes contiguous float32
    arrays and returns the flag bits; the results are in the preallocated
    arrays ``rotor_cmd``, ``wrench``, ``wrench_achieved``, ``att_ref``,
    ``euler`` (views onto the C output struct, overwritten every tick).
    """
    cdef pfc_params_t *_p
    cdef pfc_state_t *_s
    cdef pfc_params_q_t *_pq
    cdef pfc_state_q_t *_sq
    cdef pfc_input_q_t *_inq
    cdef pfc_output_q_t *_outq
    cdef int _fixed
    cdef int _dirty
    cdef readonly object params, state_buffer
    cdef readonly object q_params_buffer, q_state_buffer, q_input_buffer, q_output_buffer
    cdef readonly object td_v1, td_v2, eso_z1, eso_z2, eso_z3, u_applied

    def __init__(self, params=None, kernels="float32"):
        """``params``: an array in PARAM_NAMES order, or None for the paper preset;
        ``kernels``: "float32" or "fixed" (Q-format build), switchable later."""
        self.params = paper_params() if params is None else np.array(params, dtype=np.float32).copy()
        if self.params.shape != (PFC_PARAMS_NFIELDS,):
            raise ValueError(f"params must have {PFC_PARAMS_NFIELDS} entries")
        # float32 words so that the struct is 4-byte aligned (numpy aligns to 16)
        self.state_buffer = np.zeros((STATE_SIZE + 3) // 4, dtype=np.float32)
        self._init_io()
        cdef float[::1] pv = self.params
        cdef float[::1] sv = self.state_buffer
        self._p = <pfc_params_t *> &pv[0]
        self._s = <pfc_state_t *> &sv[0]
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
        sb = self.state_buffer
        self.td_v1 = sb[0:12:2]
        self.td_v2 = sb[1:12:2]
        self.eso_z1 = sb[12:30:3]
        self.eso_z2 = sb[13:30:3]
        self.eso_z3 = sb[14:30:3]
        self.u_applied = sb[30:36]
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

    cdef uint32_t _run(self):
        if not self._fixed:
            return pfc_tick(self._s, self._p, self._in, self._out)
        if self._dirty:
            self._sync_q()
        pfc_input_to_q(self._in, self._inq)
        pfc_tick_q(self._sq, self._pq, self._inq, self._outq)
        pfc_output_from_q(self._outq, self._out)
        return self._out.flags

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



# ---------------------------------------------------------------- onboard state estimator
#: Estimator parameter fields, in pfc_est_params_t order (cext/include/pfc_est.h).
EST_PARAM_NAMES = ("type", "dt", "g", "mag_n", "mag_e", "mag_d", "gyr_noise", "acc_noise",
                   "gyr_b_noise", "acc_b_noise", "gps_delay", "gps_p_noise", "gps_v_noise",
                   "baro_noise", "mag_noise", "gps_p_gate", "gps_v_gate", "baro_gate", "mag_gate",
                   "gps_tout", "aid_tout", "baro_tau", "baro_fuse", "pred_div", "init_pos", "init_vel",
                   "init_tilt", "init_yaw", "init_gb", "init_ab", "gb_lim", "ab_lim",
                   "cf_att_p", "cf_att_i", "cf_hdg_p", "cf_pos_w", "cf_baro_w", "out_tau",
                   "gps_yaw_use", "gps_yaw_noise", "gps_yaw_gate")
EST_PARAM_INDEX = {n: i for i, n in enumerate(EST_PARAM_NAMES)}
assert len(EST_PARAM_NAMES) == PFC_EST_PARAMS_NFIELDS
assert pfc_est_params_size() == 4 * PFC_EST_PARAMS_NFIELDS

#: pfc_sens_t float words: name -> slice (the word after them is the `updated` bit mask)
SENS_LAYOUT = {"gyro": slice(0, 3), "accel": slice(3, 6), "mag": slice(6, 9), "baro_alt": 9,
               "gps_pos": slice(10, 13), "gps_vel": slice(13, 16), "gps_eph": 16, "gps_epv": 17,
               "gps_yaw": 18}
SENS_NFLOATS = PFC_SENS_NFLOATS
assert pfc_est_sens_size() == 4 * (SENS_NFLOATS + 1)
#: pfc_est_output_t float words (the word after them is the status)
EST_OUTPUT_LAYOUT = {"pos": slice(0, 3), "vel": slice(3, 6), "quat": slice(6, 10), "omega": slice(10, 13),
                     "gyro_bias": slice(13, 16), "accel_bias": slice(16, 19), "var_pos": slice(19, 22),
                     "var_vel": slice(22, 25), "var_att": slice(25, 28), "test_ratio_vel": 28,
                     "test_ratio_pos": 29, "test_ratio_hgt": 30, "test_ratio_mag": 31}
EST_OUTPUT_NFLOATS = 32
assert pfc_est_output_size() == 4 * (EST_OUTPUT_NFLOATS + 1)

SENS_IMU = PFC_SENS_IMU
SENS_MAG = PFC_SENS_MAG
SENS_BARO = PFC_SENS_BARO
SENS_GPS = PFC_SENS_GPS
SENS_GPS_YAW = PFC_SENS_GPS_YAW
EST_ATTITUDE = PFC_EST_ATTITUDE
EST_VELOCITY_HORIZ = PFC_EST_VELOCITY_HORIZ
EST_VELOCITY_VERT = PFC_EST_VELOCITY_VERT
EST_POS_HORIZ_REL = PFC_EST_POS_HORIZ_REL
EST_POS_HORIZ_ABS = PFC_EST_POS_HORIZ_ABS
EST_POS_VERT_ABS = PFC_EST_POS_VERT_ABS
EST_GPS_GLITCH = PFC_EST_GPS_GLITCH
EST_ACCEL_ERROR = PFC_EST_ACCEL_ERROR
EST_ALIGNED = PFC_EST_ALIGNED
EST_DIVERGED = PFC_EST_DIVERGED
EST_BAD_INPUT = PFC_EST_BAD_INPUT
EST_MAG_REJECT = PFC_EST_MAG_REJECT
EST_HGT_REJECT = PFC_EST_HGT_REJECT
EST_GPS_TIMEOUT = PFC_EST_GPS_TIMEOUT
EST_NUMERIC = PFC_EST_NUMERIC
EST_CF_ACTIVE = PFC_EST_CF_ACTIVE
EST_GPS_YAW = PFC_EST_GPS_YAW
EST_GPS_YAW_REJECT = PFC_EST_GPS_YAW_REJECT
#: heavy job of a tick (Estimator.job): none, covariance prediction, GPS, heading (mag or GNSS), baro fusion
EST_JOBS = {PFC_EST_JOB_NONE: "none", PFC_EST_JOB_PRED: "predict", PFC_EST_JOB_GPS: "gps_vel",
            PFC_EST_JOB_GPS_POS: "gps_pos", PFC_EST_JOB_MAG: "mag", PFC_EST_JOB_BARO: "baro",
            PFC_EST_JOB_GPS_YAW: "gps_yaw"}
EST_NX = PFC_EST_NX
EST_HIST_SPAN_TICKS = PFC_EST_HIST_LEN * PFC_EST_HIST_DIV
EST_MAX_DELAY = PFC_EST_MAX_DELAY


def est_default_params():
    """pfc_est_params_default as a float32 array in EST_PARAM_NAMES order."""
    p = np.zeros(PFC_EST_PARAMS_NFIELDS, dtype=np.float32)
    cdef float[::1] pv = p
    pfc_est_params_default(<pfc_est_params_t *> &pv[0])
    return p


cdef class Estimator:
    """The onboard state estimator (EKF or complementary filter) over caller-owned C structs.

    Inputs: the views ``gyro``, ``accel``, ``mag``, ``gps_pos``, ``gps_vel`` and the
    ``sens_buffer`` scalars (see SENS_LAYOUT) are the C input struct itself: fill them
    and call ``step(time_usec, updated)``.  ``step_packed`` / ``step_values`` copy in.
    Outputs: ``pos``, ``vel``, ``quat``, ``omega``, ``gyro_bias``, ``accel_bias``,
    ``var_pos``, ``var_vel``, ``var_att``, ``test_ratios`` [vel, pos, hgt, mag] are
    views onto the C output struct, ``status`` the flag bits.  ``P`` is a (15, 15)
    view of the error covariance, ``nominal`` of [q4, v3, p3, bg3, ba3].
    """
    cdef pfc_est_params_t *_p
    cdef pfc_est_state_t *_s
    cdef pfc_sens_t *_in
    cdef pfc_est_output_t *_out
    cdef readonly object params, state_buffer, sens_buffer, output_buffer
    cdef readonly object gyro, accel, mag, gps_pos, gps_vel
    cdef readonly object pos, vel, quat, omega, gyro_bias, accel_bias, var_pos, var_vel, var_att
    cdef readonly object test_ratios, P, nominal

    def __init__(self, params=None):
        """``params``: an array in EST_PARAM_NAMES order, or None for the C defaults."""
        self.params = est_default_params() if params is None else np.array(params, dtype=np.float32).copy()
        if self.params.shape != (PFC_EST_PARAMS_NFIELDS,):
            raise ValueError(f"params must have {PFC_EST_PARAMS_NFIELDS} entries")
        self.state_buffer = np.zeros((pfc_est_state_size() + 3) // 4, dtype=np.float32)
        self.sens_buffer = np.zeros(SENS_NFLOATS + 1, dtype=np.float32)
        self.output_buffer = np.zeros(EST_OUTPUT_NFLOATS + 1, dtype=np.float32)
        cdef float[::1] pv = self.params
        cdef float[::1] sv = self.state_buffer
        cdef float[::1] iv = self.sens_buffer
        cdef float[::1] ov = self.output_buffer
        self._p = <pfc_est_params_t *> &pv[0]
        self._s = <pfc_est_state_t *> &sv[0]
        self._in = <pfc_sens_t *> &iv[0]
        self._out = <pfc_est_output_t *> &ov[0]
        ib = self.sens_buffer
        self.gyro = ib[0:3]
        self.accel = ib[3:6]
        self.mag = ib[6:9]
        self.gps_pos = ib[10:13]
        self.gps_vel = ib[13:16]
        ob = self.output_buffer
        self.pos = ob[0:3]
        self.vel = ob[3:6]
        self.quat = ob[6:10]
        self.omega = ob[10:13]
        self.gyro_bias = ob[13:16]
        self.accel_bias = ob[16:19]
        self.var_pos = ob[19:22]
        self.var_vel = ob[22:25]
        self.var_att = ob[25:28]
        self.test_ratios = ob[28:32]
        cdef Py_ssize_t p_off = (<char *> &self._s.P[0] - <char *> self._s) // 4
        self.P = self.state_buffer[p_off:p_off + PFC_EST_NX * PFC_EST_NX].reshape(PFC_EST_NX, PFC_EST_NX)
        self.nominal = self.state_buffer[0:16]
        self.reset()

    def reset(self):
        """pfc_est_reset: the next tick with a valid IMU sample re-aligns."""
        pfc_est_reset(self._s, self._p)
        self.output_buffer[:] = 0.0
        self._out.quat[0] = 1.0

    # -- parameters (not on the hot path)
    def set_param(self, str name, double value):
        """Set one parameter by its EST_PARAM_NAMES name; takes effect next tick."""
        self.params[EST_PARAM_INDEX[name]] = value

    def get_param(self, str name):
        return float(self.params[EST_PARAM_INDEX[name]])

    def set_params(self, values):
        """Replace every parameter (an array in EST_PARAM_NAMES order)."""
        self.params[:] = np.asarray(values, dtype=np.float32)

    # -- the hot path
    def step(self, uint64_t time_usec, uint32_t updated):
        """One tick on the input views as filled by the caller; returns the status bits."""
        self._in.updated = updated
        return pfc_est_step(self._s, self._p, time_usec, self._in, self._out)

    def step_packed(self, uint64_t time_usec, const float[::1] sens, uint32_t updated):
        """One tick from a packed float32 vector in SENS_LAYOUT order (SENS_NFLOATS words)."""
        cdef int i
        cdef float *dst = <float *> self._in
        for i in range(PFC_SENS_NFLOATS):
            dst[i] = sens[i]
        self._in.updated = updated
        return pfc_est_step(self._s, self._p, time_usec, self._in, self._out)

    def step_values(self, uint64_t time_usec, const float[::1] gyro, const float[::1] accel,
                    const float[::1] mag, float baro_alt, const float[::1] gps_pos,
                    const float[::1] gps_vel, float gps_eph, float gps_epv, uint32_t updated,
                    float gps_yaw=0.0):
        """One tick from separate float32 arrays (3 each) and scalars (``gps_yaw`` read only
        with the SENS_GPS_YAW bit)."""
        cdef int i
        for i in range(3):
            self._in.gyro[i] = gyro[i]; self._in.accel[i] = accel[i]; self._in.mag[i] = mag[i]
            self._in.gps_pos[i] = gps_pos[i]; self._in.gps_vel[i] = gps_vel[i]
        self._in.baro_alt = baro_alt
        self._in.gps_eph = gps_eph
        self._in.gps_epv = gps_epv
        self._in.gps_yaw = gps_yaw
        self._in.updated = updated
        return pfc_est_step(self._s, self._p, time_usec, self._in, self._out)

    def run(self, const uint64_t[::1] time_usec, const float[:, ::1] sens, const uint32_t[::1] updated,
            float[:, ::1] out, uint32_t[::1] status, float[:, :, ::1] cov=None, int cov_every=0,
            int[::1] jobs=None):
        """Run a whole recorded sensor trace in C, one tick per row (sens rows of SENS_NFLOATS as
        :meth:`step_packed`): output words (n, 32) and status (n,) out; every ``cov_every``
        ticks the full covariance into ``cov`` (n // cov_every, 15, 15); the job per tick."""
        cdef Py_ssize_t k, n = time_usec.shape[0], r = 0
        cdef int i, j
        cdef float *dst = <float *> self._in
        cdef float *src = <float *> self._out
        for k in range(n):
            for i in range(PFC_SENS_NFLOATS):
                dst[i] = sens[k, i]
            self._in.updated = updated[k]
            status[k] = pfc_est_step(self._s, self._p, time_usec[k], self._in, self._out)
            for i in range(EST_OUTPUT_NFLOATS):
                out[k, i] = src[i]
            if jobs is not None:
                jobs[k] = self._s.job
            if cov is not None and cov_every > 0 and (k + 1) % cov_every == 0 and r < cov.shape[0]:
                for i in range(PFC_EST_NX):
                    for j in range(PFC_EST_NX):
                        cov[r, i, j] = self._s.P[i * PFC_EST_NX + j]
                r += 1

    property status:
        def __get__(self):
            return self._out.status

    property job:
        """The heavy job the last tick ran (EST_JOBS key)."""
        def __get__(self):
            return self._s.job

    property initialised:
        """True once a valid IMU sample has aligned the filter (there is an estimate)."""
        def __get__(self):
            return bool(self._s.initialised)

    property baro_offset:
        """m: the tracked baro offset (baro_alt minus the estimated height)."""
        def __get__(self):
            return self._s.baro_off


# ---------------------------------------------------------------- the baselines as float32 kernels
#: pfc_base_model_t fields: the model both baselines fly on and allocate with (cext/include/pfc_base.h)
BASE_MODEL_FIELDS = ("dt", "mass", "g", "ixx", "iyy", "izz", "kf", "km", "speed_min", "speed_max",
                     "lever_ref", "guard_min")
#: pfc_pid_params_t fields after the model
PID_FIELDS = ("xy_p", "z_p", "vxy_p", "vxy_i", "vz_p", "vz_i", "vel_max", "acc_imax", "att_p", "yaw_p",
              "rate_p", "rate_i", "rate_d", "yrate_p", "yrate_i", "rate_max", "aacc_imax", "tan_tilt_max",
              "min_up_acc")
PID_PARAM_NAMES = BASE_MODEL_FIELDS + PID_FIELDS
PID_PARAM_INDEX = {n: i for i, n in enumerate(PID_PARAM_NAMES)}
#: parameter-table row -> pfc_pid_params_t field (firmware_py/params.py PID_DEFAULTS)
PID_TABLE_FIELDS = {"PID_XY_P": "xy_p", "PID_Z_P": "z_p", "PID_VXY_P": "vxy_p", "PID_VXY_I": "vxy_i",
                    "PID_VZ_P": "vz_p", "PID_VZ_I": "vz_i", "PID_VEL_MAX": "vel_max",
                    "PID_ACC_IMAX": "acc_imax", "PID_ATT_P": "att_p", "PID_YAW_P": "yaw_p",
                    "PID_RATE_P": "rate_p", "PID_RATE_I": "rate_i", "PID_RATE_D": "rate_d",
                    "PID_YRATE_P": "yrate_p", "PID_YRATE_I": "yrate_i", "PID_RATE_MAX": "rate_max",
                    "PID_AACC_IMAX": "aacc_imax"}
#: eq. 30's floor of upward specific force in the PID (firmware_py.pid.thrust_and_attitude's default)
PID_MIN_UP_ACC = 0.5
#: FC_TILT_MAX when the values carry none (CascadedPID's default, 30 deg)
PID_TILT_MAX_DEFAULT = math.radians(30.0)
#: the LQR's floor of cos(roll) cos(pitch) in its hover thrust (firmware_py.lqr.HoverLQR.update)
LQR_TILT_COS_MIN = 0.5
LQR_NX = PFC_LQR_NX
LQR_NU = PFC_LQR_NU

assert len(BASE_MODEL_FIELDS) == PFC_BASE_MODEL_NFIELDS
assert len(PID_PARAM_NAMES) == PFC_PID_NFIELDS and sizeof(pfc_pid_params_t) == 4 * PFC_PID_NFIELDS
assert sizeof(pfc_lqr_params_t) == 4 * PFC_LQR_NFIELDS
PID_STATE_SIZE = pfc_pid_state_size()
LQR_STATE_SIZE = pfc_lqr_state_size()


def _wrap_pi(double a):
    """An angle outside [-pi, pi) wrapped into it (numpy baselines' formula); inside, unchanged.

    The kernels wrap the yaw error with pfc_wrap_pi, valid for |x| < 3 pi, so the host
    brings setpoints into range once, when they are set, instead of every tick."""
    if -math.pi <= a < math.pi:
        return a
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _model_words(model):
    """The pfc_base_model_t words from a mapping: BASE_MODEL_FIELDS, with ``inertia`` (3)
    accepted for ixx/iyy/izz and ``guard_min`` defaulting to the ADRC's 0.006."""
    m = dict(model)
    if "inertia" in m:
        m["ixx"], m["iyy"], m["izz"] = (float(v) for v in m.pop("inertia"))
    m.setdefault("guard_min", 0.006)
    m.setdefault("dt", 0.001)
    missing = [f for f in BASE_MODEL_FIELDS if f not in m]
    if missing:
        raise ValueError(f"model needs {missing}")
    return np.array([m[f] for f in BASE_MODEL_FIELDS], dtype=np.float32)


cdef class _BaselineKernel(_TickIO):
    """What both baseline kernels share beyond the tick's structs (:class:`_TickIO`): their parameter
    and state buffers, the model, and setpoints with the yaw wrapped once, when it is set."""
    cdef readonly object params, state_buffer

    def _init_buffers(self, int nparams, int state_size):
        self.params = np.zeros(nparams, dtype=np.float32)
        self.state_buffer = np.zeros((state_size + 3) // 4, dtype=np.float32)
        self._init_io()

    def set_model(self, model):
        """The model (mapping of BASE_MODEL_FIELDS, or ``inertia`` for ixx/iyy/izz): mass, inertia,
        gravity the law uses; kf, km, speed limits, lever_ref, guard_min of the allocation."""
        self.params[0:PFC_BASE_MODEL_NFIELDS] = _model_words(model)
        self._model_changed()

    def _model_changed(self):
        pass

    def set_position_target(self, double x, double y, double z, double yaw):
        """Position mode: NED position and yaw (rad; wrapped to [-pi, pi))."""
        self._in.mode = PFC_MODE_POSITION
        self._in.sp[0] = x; self._in.sp[1] = y; self._in.sp[2] = z; self._in.sp[3] = _wrap_pi(yaw)

    def set_attitude_target(self, double roll, double pitch, double yaw, double thrust_n):
        """Attitude mode: Euler references (rad; yaw wrapped to [-pi, pi)) and total thrust (N)."""
        self._in.mode = PFC_MODE_ATTITUDE
        self._in.sp[0] = roll; self._in.sp[1] = pitch; self._in.sp[2] = _wrap_pi(yaw); self._in.sp[3] = thrust_n


cdef class PidKernel(_BaselineKernel):
    """The cascaded PID baseline (firmware_py.pid.CascadedPID) as the float32 C tick ``pfc_pid_tick``.

    ``PidKernel(model, values=None)``: ``model`` as :meth:`set_model`; ``values`` the
    parameter table (its ``PID_*`` rows and ``FC_TILT_MAX``), as :meth:`set_params`.
    ``vel_int`` and ``rate_int`` are views onto the integrators.
    """
    cdef pfc_pid_params_t *_p
    cdef pfc_pid_state_t *_s
    cdef readonly object vel_int, rate_int

    def __init__(self, model, values=None):
        self._init_buffers(PFC_PID_NFIELDS, PID_STATE_SIZE)
        cdef float[::1] pv = self.params
        cdef float[::1] sv = self.state_buffer
        self._p = <pfc_pid_params_t *> &pv[0]
        self._s = <pfc_pid_state_t *> &sv[0]
        self.vel_int = self.state_buffer[0:3]
        self.rate_int = self.state_buffer[3:6]
        self.params[PID_PARAM_INDEX["min_up_acc"]] = PID_MIN_UP_ACC
        self.params[PID_PARAM_INDEX["tan_tilt_max"]] = math.tan(PID_TILT_MAX_DEFAULT)
        self.set_model(model)
        if values is not None:
            self.set_params(values)
        self.reset()

    def set_params(self, values):
        """Take the ``PID_*`` rows (and ``FC_TILT_MAX``) of a parameter mapping; rows it lacks keep
        their value.  tan(FC_TILT_MAX) is computed here, once, not in the tick.  The integrators
        are kept, as CascadedPID.set_gains keeps them."""
        for name, field in PID_TABLE_FIELDS.items():
            if name in values:
                self.params[PID_PARAM_INDEX[field]] = float(values[name])
        if "FC_TILT_MAX" in values:
            self.params[PID_PARAM_INDEX["tan_tilt_max"]] = math.tan(float(values["FC_TILT_MAX"]))

    def get_param(self, str name):
        """Current value of one field of pfc_pid_params_t (PID_PARAM_NAMES)."""
        return float(self.params[PID_PARAM_INDEX[name]])

    def reset(self):
        """pfc_pid_reset: integrators, D memory and last flags zeroed, allocation at the nominal map."""
        pfc_pid_reset(self._s, self._p)

    property prev_flags:
        """The flags the next tick's anti-windup reads (the last tick's output); settable, for tests
        and for a host that restores a saved state."""
        def __get__(self):
            return self._s.prev_flags
        def __set__(self, uint32_t value):
            self._s.prev_flags = value

    cdef uint32_t _run(self):
        return pfc_pid_tick(self._s, self._p, self._in, self._out)


cdef class LqrKernel(_BaselineKernel):
    """The hover LQR with integral action (firmware_py.lqr.HoverLQR) as the float32 C tick ``pfc_lqr_tick``.

    ``LqrKernel(model, design=None)``: ``model`` as :meth:`set_model`; ``design`` the gains
    solved on the host, as :meth:`set_params`.  ``pos_int`` is a view onto the integrals.
    """
    cdef pfc_lqr_params_t *_p
    cdef pfc_lqr_state_t *_s
    cdef readonly object pos_int, K, K_i

    def __init__(self, model, design=None):
        self._init_buffers(PFC_LQR_NFIELDS, LQR_STATE_SIZE)
        cdef float[::1] pv = self.params
        cdef float[::1] sv = self.state_buffer
        self._p = <pfc_lqr_params_t *> &pv[0]
        self._s = <pfc_lqr_state_t *> &sv[0]
        self.pos_int = self.state_buffer[0:3]
        base = PFC_BASE_MODEL_NFIELDS
        self.K = self.params[base:base + 48].reshape(PFC_LQR_NU, PFC_LQR_NX)
        self.K_i = self.params[base + 48:base + 60].reshape(PFC_LQR_NU, 3)
        self._p.pos_err_max = np.inf
        self._p.tilt_cos_min = LQR_TILT_COS_MIN
        self.set_model(model)
        if design is not None:
            self.set_params(design)
        self.reset()

    def _model_changed(self):
        m = self.params[0:PFC_BASE_MODEL_NFIELDS]
        # the operating point m g as the numpy regulator forms it (float64 product, then rounded)
        self._p.thrust_hover = float(m[1]) * float(m[2])

    def set_params(self, design):
        """The regulator solved on the host: a ``firmware_py.lqr.HoverLQR`` after ``set_gains`` (its
        ``k`` 4x12, ``k_i`` 4x3, ``pos_int_max`` 3, ``pos_err_max``) or a mapping with those keys.

        The Riccati solution is a host job at parameter change (scipy), as an MCU port would
        precompute it; the integrals are kept and re-clamped to the new limits (HoverLQR.set_gains)."""
        get = design.__getitem__ if hasattr(design, "keys") else lambda key: getattr(design, key)
        k = np.asarray(get("k"), dtype=np.float64)
        k_i = np.asarray(get("k_i"), dtype=np.float64)
        if k.shape != (PFC_LQR_NU, PFC_LQR_NX) or k_i.shape != (PFC_LQR_NU, 3):
            raise ValueError("design needs k (4 x 12) and k_i (4 x 3)")
        self.K[:] = k
        self.K_i[:] = k_i
        lim = np.asarray(get("pos_int_max"), dtype=np.float64).reshape(3)
        cdef int i
        for i in range(3):
            self._p.pos_int_max[i] = lim[i]
        self._p.pos_err_max = float(get("pos_err_max"))
        pfc_lqr_params_changed(self._s, self._p)

    property pos_int_max:
        def __get__(self):
            return np.array([self._p.pos_int_max[0], self._p.pos_int_max[1], self._p.pos_int_max[2]])

    property pos_err_max:
        def __get__(self):
            return self._p.pos_err_max

    property thrust_hover:
        def __get__(self):
            return self._p.thrust_hover

    def reset(self):
        """pfc_lqr_reset: integrals and last flags zeroed, allocation at the nominal map."""
        pfc_lqr_reset(self._s, self._p)

    property prev_flags:
        """The flags the next tick's anti-windup reads (the last tick's output); settable, for tests
        and for a host that restores a saved state."""
        def __get__(self):
            return self._s.prev_flags
        def __set__(self, uint32_t value):
            self._s.prev_flags = value

    cdef uint32_t _run(self):
        return pfc_lqr_tick(self._s, self._p, self._in, self._out)


# ---------------------------------------------------------------- the control task's body in one place
cdef class FlightTick:
    """One control tick on sensors as an MCU's control task runs it: the estimator's step, its estimate
    as the controller's measurement, the control tick and the actuator outputs, over the two kernels'
    own structs, in two calls with no Python objects in between.

    ``FlightTick(estimator, controller, speed_max, nav, enc_lengths, enc_folds)``: an :class:`Estimator`
    whose input struct the sensor drivers fill, an :class:`AdrcController`, :class:`PidKernel` or
    :class:`LqrKernel` (exactly those: a subclass may add to its tick), the rotors' top speed (rad/s),
    and three float32 buffers: ``nav`` (13 or 21 words: the estimate's pos, vel, quat, omega are written
    there, and with 21 the encoders' readings after them, as the firmware's measured vector lays them out)
    and the arm encoders' readings (4 each, as the drivers last wrote them).

    :meth:`estimate` is what the firmware does before its vehicle logic, :meth:`control` what it does
    after it; the two are the values of ``Estimator.step`` and ``_TickIO.tick`` on the same inputs.
    The outputs: ``controls`` (float32, 16), ``prunefc.hilcodec.encode_rotor_controls`` of the tick's
    rotor commands, and ``speeds`` (float64, 4) their ``decode_rotor_controls`` (what the plant applies
    when it is in the same process).
    """
    cdef Estimator est
    cdef _TickIO ctl
    cdef double speed_max
    cdef float *nav
    cdef bint nav_arms
    cdef const float *enc_len
    cdef const float *enc_fold
    cdef float *ctrl
    cdef double *spd
    cdef readonly object nav_buffer, enc_lengths, enc_folds, controls, speeds
    cdef readonly bint healthy

    def __init__(self, Estimator estimator, _TickIO controller, double speed_max, nav, enc_lengths, enc_folds):
        if type(controller) not in (AdrcController, PidKernel, LqrKernel) or type(estimator) is not Estimator:
            raise TypeError("FlightTick runs the plain kernels only (a subclass may add to their ticks)")
        if not speed_max > 0.0:
            raise ValueError("speed_max must be positive")
        cdef float[::1] nv = nav
        cdef float[::1] lv = enc_lengths
        cdef float[::1] fv = enc_folds
        if nv.shape[0] not in (13, 21) or lv.shape[0] != 4 or fv.shape[0] != 4:
            raise ValueError("nav needs 13 or 21 float32 words, the encoders 4 each")
        self.nav_arms = nv.shape[0] == 21
        self.est, self.ctl, self.speed_max = estimator, controller, speed_max
        self.nav_buffer, self.enc_lengths, self.enc_folds = nav, enc_lengths, enc_folds
        self.nav = &nv[0]
        self.enc_len = &lv[0]
        self.enc_fold = &fv[0]
        self.controls = np.zeros(16, dtype=np.float32)
        self.speeds = np.zeros(4, dtype=np.float64)
        cdef float[::1] cv = self.controls
        cdef double[::1] sv = self.speeds
        self.ctrl = &cv[0]
        self.spd = &sv[0]
        self.healthy = False

    property estimator:
        def __get__(self):
            return self.est

    property controller:
        def __get__(self):
            return self.ctl

    def estimate(self, uint64_t time_usec, uint32_t updated):
        """The estimator's step on its input struct (``updated``: the drivers' bits); the estimate and the
        encoders' readings into ``nav`` and the controller's input. Returns [pos3, vel3, quat4] as floats
        (the vehicle logic's view of the state); ``healthy`` says whether the estimate is a basis for
        control."""
        cdef Estimator e = self.est
        cdef pfc_input_t *inp = self.ctl._in
        cdef int i
        cdef float *src = <float *> e._out
        cdef float *dst = <float *> inp     # pfc_input_t starts with pos, vel, quat, omega too
        e._in.updated = updated
        cdef uint32_t status = pfc_est_step(e._s, e._p, time_usec, e._in, e._out)
        for i in range(13):
            self.nav[i] = src[i]
            dst[i] = src[i]
        for i in range(4):
            inp.arm_len[i] = self.enc_len[i]
            inp.fold[i] = self.enc_fold[i]
        if self.nav_arms:
            for i in range(4):
                self.nav[13 + i] = self.enc_len[i]
                self.nav[17 + i] = self.enc_fold[i]
        self.healthy = e._s.initialised != 0 and not (status & PFC_EST_DIVERGED)
        return [<double>src[0], <double>src[1], <double>src[2], <double>src[3], <double>src[4],
                <double>src[5], <double>src[6], <double>src[7], <double>src[8], <double>src[9]]

    def control(self):
        """The control tick on what :meth:`estimate` gave it (and the setpoint, mode and arming set since);
        the actuator outputs into ``controls`` and ``speeds``. Returns the tick's flag bits."""
        cdef uint32_t flags = self.ctl._run()
        self._encode()
        return flags

    def encode(self):
        """The actuator outputs of the controller's output struct as it is (what :meth:`control` does after
        its tick), into ``controls`` and ``speeds``."""
        self._encode()

    cdef void _encode(self) noexcept:
        cdef const float *cmd = self.ctl._out.rotor_cmd
        cdef int i
        for i in range(4):
            # prunefc.hilcodec: encode_rotor_controls, then decode_rotor_controls of the float32 value
            self.ctrl[i] = encode_rotor(cmd[i], self.speed_max)
            self.spd[i] = decode_control(self.ctrl[i], self.speed_max)
