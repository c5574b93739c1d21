# distutils: sources = cext/src/trig.c cext/src/fal_fhan.c cext/src/td.c cext/src/eso.c cext/src/nlsef.c cext/src/virtual.c cext/src/alloc.c cext/src/qmath_q.c cext/src/fal_fhan_q.c cext/src/td_q.c cext/src/eso_q.c cext/src/nlsef_q.c cext/src/alloc_q.c cext/src/qconv.c
# distutils: include_dirs = cext/include
"""Single-kernel entry points into the C, for the tests (float32 and fixed point).

Each function runs one kernel of cext/src over whole arrays in C (a loop per call,
not per element), so that the tests can hold every kernel to the float64 reference
and to closed forms on >= 100,000 inputs.  Nothing in the firmware calls these: the
controller tick and the baselines' allocation are in ``cext._kernels``.
"""
import numpy as np
cimport numpy as cnp
from libc.stdint cimport int32_t

from cext.pfc cimport (
    pfc_asinf, pfc_atan2f, pfc_atanf, pfc_att_trig_from_quat, pfc_cosf,
    pfc_eso_step, pfc_eso_t, pfc_euler_from_quat, pfc_fal_half, pfc_fal_quarter, pfc_fhan, pfc_fhan_branch,
    pfc_fhan_fsg, pfc_moments_from_virtual, pfc_nlsef_compensate, pfc_nlsef_fhan, pfc_nlsef_pd, pfc_params_t,
    pfc_sincosf, pfc_sinf, pfc_td_step, pfc_td_t, pfc_virtual_from_moments, pfc_virtual_to_thrust,
    pfc_wrap_pi, pfc_wrench_apply,
)
from cext.pfc_q cimport (
    PFC_QA, PFC_QF, PFC_QL, PFC_QM, PFC_QP, PFC_QT, pfc_alloc_invert_q, pfc_alloc_saturate_q, pfc_asin_q,
    pfc_atan2_q, pfc_chan_q_t, pfc_eso_q_t, pfc_eso_step_q, pfc_fal_half_q, pfc_fal_q_t, pfc_fal_quarter_q,
    pfc_fhan_q, pfc_fhan_q_t, pfc_isqrt64, pfc_nlsef_compensate_q, pfc_nlsef_fhan_q, pfc_nlsef_pd_q,
    pfc_params_q_t, pfc_params_to_q, pfc_sincos_q, pfc_td_q_t, pfc_td_step_q, pfc_wrench_apply_q,
    pfc_wrench_map_q,
)

from cext._kernels import paper_params

cnp.import_array()

#: fractional bits of the Q formats (pfc_q.h): position, angle, force, time, moment, length
QP, QA, QF, QT, QM, QL = PFC_QP, PFC_QA, PFC_QF, PFC_QT, PFC_QM, PFC_QL



# ---------------------------------------------------------------- fixed-point kernels
def to_q(x, int fb):
    """float array -> int32 Q fb (rounded, saturated)."""
    return np.clip(np.round(np.asarray(x, np.float64) * 2.0 ** fb), -2 ** 31, 2 ** 31 - 1).astype(np.int32)


def from_q(x, int fb):
    """int32 Q fb -> float64."""
    return np.asarray(x, np.float64) * 2.0 ** -fb


cdef class QParams:
    """The fixed-point parameter block built from float params (pfc_params_to_q)."""
    cdef readonly object fbuf, qbuf
    cdef pfc_params_q_t *q
    cdef readonly int clipped

    def __init__(self, params=None):
        self.fbuf = paper_params() if params is None else np.array(params, dtype=np.float32)
        self.qbuf = np.zeros((sizeof(pfc_params_q_t) + 3) // 4, dtype=np.int32)
        cdef float[::1] fv = self.fbuf
        cdef int[::1] qv = self.qbuf
        self.q = <pfc_params_q_t *> &qv[0]
        self.clipped = pfc_params_to_q(<pfc_params_t *> &fv[0], self.q)


def trig_q(name, x, y=None):
    """Fixed-point sin/cos (Q24 in -> Q30 out), atan2 (any Q -> Q24), asin (Q30 -> Q24), elementwise on ints."""
    cdef const int[::1] xv = np.ascontiguousarray(x, dtype=np.int32)
    cdef const int[::1] yv = np.ascontiguousarray(y if y is not None else x, dtype=np.int32)
    out = np.empty(xv.shape[0], dtype=np.int32)
    cdef int[::1] ov = out
    cdef Py_ssize_t i
    cdef int32_t s, c
    cdef int k = ("sin", "cos", "atan2", "asin").index(name)
    for i in range(xv.shape[0]):
        if k < 2:
            pfc_sincos_q(xv[i], &s, &c)
            ov[i] = s if k == 0 else c
        elif k == 2:
            ov[i] = pfc_atan2_q(xv[i], yv[i])
        else:
            ov[i] = pfc_asin_q(xv[i])
    return out


def isqrt64(v):
    """pfc_isqrt64 over an array of uint64."""
    cdef const unsigned long long[::1] vv = np.ascontiguousarray(v, dtype=np.uint64)
    out = np.empty(vv.shape[0], dtype=np.int64)
    cdef long long[::1] ov = out
    cdef Py_ssize_t i
    for i in range(vv.shape[0]):
        ov[i] = pfc_isqrt64(vv[i])
    return out


def fal_q(e, QParams qp, int channel, double alpha):
    """Fixed-point fal (alpha 0.5 or 0.25) of channel's delta, on Q ints of that channel."""
    cdef const int[::1] ev = np.ascontiguousarray(e, dtype=np.int32)
    out = np.empty(ev.shape[0], dtype=np.int32)
    cdef int[::1] ov = out
    cdef Py_ssize_t i
    cdef const pfc_fal_q_t *k = &qp.q.ch[channel].fal
    cdef bint half = alpha == 0.5
    for i in range(ev.shape[0]):
        ov[i] = pfc_fal_half_q(ev[i], k) if half else pfc_fal_quarter_q(ev[i], k)
    return out


def fhan_q(x1, x2, QParams qp, int channel, which="td"):
    """Fixed-point fhan with channel's TD (r, h0) or NLSEF (r, h1) constants, on Q ints."""
    cdef const int[::1] a = np.ascontiguousarray(x1, dtype=np.int32)
    cdef const int[::1] b = np.ascontiguousarray(x2, dtype=np.int32)
    out = np.empty(a.shape[0], dtype=np.int32)
    cdef int[::1] ov = out
    cdef const pfc_fhan_q_t *k
    cdef pfc_params_q_t *q = qp.q
    if which == "td":
        k = &q.ch[channel].td
    else:
        k = &q.ch[channel].nl
    cdef Py_ssize_t i
    for i in range(a.shape[0]):
        ov[i] = pfc_fhan_q(a[i], b[i], k)
    return out


def td_run_q(v, QParams qp, int channel, int v1=0, int v2=0):
    """Run the fixed-point TD of a channel over a Q reference sequence; returns (v1[n], v2[n]) ints."""
    cdef const int[::1] vv = np.ascontiguousarray(v, dtype=np.int32)
    cdef Py_ssize_t n = vv.shape[0], k
    o1 = np.empty(n, dtype=np.int32); o2 = np.empty(n, dtype=np.int32)
    cdef int[::1] a = o1
    cdef int[::1] b = o2
    cdef pfc_td_q_t td
    td.v1 = v1; td.v2 = v2
    for k in range(n):
        pfc_td_step_q(&td, vv[k], &qp.q.ch[channel])
        a[k] = td.v1; b[k] = td.v2
    return o1, o2


def eso_run_q(y, u, QParams qp, int channel):
    """Run the fixed-point ESO of a channel on Q ints y[k], u[k]; returns z (n, 3) ints."""
    cdef const int[::1] yv = np.ascontiguousarray(y, dtype=np.int32)
    cdef const int[::1] uv = np.ascontiguousarray(u, dtype=np.int32)
    cdef Py_ssize_t n = yv.shape[0], k
    out = np.empty((n, 3), dtype=np.int32)
    cdef int[:, ::1] ov = out
    cdef pfc_eso_q_t s
    s.z1 = 0; s.z2 = 0; s.z3 = 0
    for k in range(n):
        pfc_eso_step_q(&s, s.z1 - yv[k], uv[k], &qp.q.ch[channel])
        ov[k, 0] = s.z1; ov[k, 1] = s.z2; ov[k, 2] = s.z3
    return out


def nlsef_q(e1, e2, z3, QParams qp, int channel):
    """Fixed-point u = (u0 - z3)/b of a channel (PD for z, fhan otherwise), on Q ints."""
    cdef const int[::1] a = np.ascontiguousarray(e1, dtype=np.int32)
    cdef const int[::1] b = np.ascontiguousarray(e2, dtype=np.int32)
    cdef const int[::1] zz = np.ascontiguousarray(z3, dtype=np.int32)
    out = np.empty(a.shape[0], dtype=np.int32)
    cdef int[::1] ov = out
    cdef const pfc_chan_q_t *k = &qp.q.ch[channel]
    cdef Py_ssize_t i
    cdef int32_t u0
    for i in range(a.shape[0]):
        u0 = pfc_nlsef_pd_q(a[i], b[i], k) if channel == 2 else pfc_nlsef_fhan_q(a[i], b[i], k)
        ov[i] = pfc_nlsef_compensate_q(u0, zz[i], k)
    return out


def alloc_q(lengths, folds, U, QParams qp):
    """Fixed-point wrench map, guarded inverse and saturation for (n,4) arm states (SI floats)
    and (n,4) wrench requests: returns (guard (n,), w (n,4) rotor thrust N, flags (n,), W_ach (n,4))."""
    L = to_q(np.asarray(lengths, float).reshape(-1, 4), QL)
    D = to_q(np.asarray(folds, float).reshape(-1, 4), QA)
    Uq = to_q(np.asarray(U, float).reshape(-1, 4), QF)
    cdef const int[:, ::1] lv = L
    cdef const int[:, ::1] dv = D
    cdef const int[:, ::1] uv = Uq
    n = lv.shape[0]
    g = np.empty(n, dtype=np.int32); w = np.empty((n, 4), dtype=np.int32)
    fl = np.empty(n, dtype=np.int32); W = np.empty((n, 4), dtype=np.int32)
    cdef int[::1] gv = g
    cdef int[:, ::1] wv = w
    cdef int[::1] flv = fl
    cdef int[:, ::1] Wv = W
    cdef int Cn[16]
    cdef int xy[8]
    cdef int inv[16]
    cdef Py_ssize_t i
    for i in range(n):
        pfc_wrench_map_q(&lv[i, 0], &dv[i, 0], qp.q, Cn, xy)
        gv[i] = pfc_alloc_invert_q(Cn, 0, inv)
        if gv[i] < qp.q.guard_min:
            flv[i] = -1
            continue
        flv[i] = pfc_alloc_saturate_q(inv, &uv[i, 0], qp.q, &wv[i, 0])
        pfc_wrench_apply_q(xy, &wv[i, 0], qp.q, &Wv[i, 0])
    return from_q(g, QM), from_q(w, QF), fl, from_q(W, QF)


# ---------------------------------------------------------------- float32 kernels
# (the allocation kernels wrench_map, alloc_invert, alloc_saturate are cext._kernels's)
def _f32(a):
    return np.ascontiguousarray(a, dtype=np.float32)


def fal_half(e, float delta):
    """pfc_fal_half over an array."""
    cdef const float[::1] ev = _f32(e)
    out = np.empty(ev.shape[0], dtype=np.float32)
    cdef float[::1] ov = out
    cdef Py_ssize_t i
    for i in range(ev.shape[0]):
        ov[i] = pfc_fal_half(ev[i], delta)
    return out


def fal_quarter(e, float delta):
    """pfc_fal_quarter over an array."""
    cdef const float[::1] ev = _f32(e)
    out = np.empty(ev.shape[0], dtype=np.float32)
    cdef float[::1] ov = out
    cdef Py_ssize_t i
    for i in range(ev.shape[0]):
        ov[i] = pfc_fal_quarter(ev[i], delta)
    return out


def fhan(x1, x2, r, h, form="han"):
    """pfc_fhan (form "han") or pfc_fhan_fsg (form "fsg") elementwise; r, h arrays or scalars."""
    n = np.broadcast(np.asarray(x1), np.asarray(x2), np.asarray(r), np.asarray(h)).shape
    cdef const float[::1] a = _f32(np.broadcast_to(x1, n).ravel())
    cdef const float[::1] b = _f32(np.broadcast_to(x2, n).ravel())
    cdef const float[::1] rv = _f32(np.broadcast_to(r, n).ravel())
    cdef const float[::1] hv = _f32(np.broadcast_to(h, n).ravel())
    out = np.empty(a.shape[0], dtype=np.float32)
    cdef float[::1] ov = out
    cdef Py_ssize_t i
    cdef bint fsg = form == "fsg"
    for i in range(a.shape[0]):
        ov[i] = pfc_fhan_fsg(a[i], b[i], rv[i], hv[i]) if fsg else pfc_fhan(a[i], b[i], rv[i], hv[i])
    return out.reshape(n)


def fhan_branch(x1, x2, r, h):
    """Branch bits taken by pfc_fhan (bit0 |y| > d0, bit1 |a| > d), elementwise."""
    n = np.broadcast(np.asarray(x1), np.asarray(x2), np.asarray(r), np.asarray(h)).shape
    cdef const float[::1] a = _f32(np.broadcast_to(x1, n).ravel())
    cdef const float[::1] b = _f32(np.broadcast_to(x2, n).ravel())
    cdef const float[::1] rv = _f32(np.broadcast_to(r, n).ravel())
    cdef const float[::1] hv = _f32(np.broadcast_to(h, n).ravel())
    out = np.empty(a.shape[0], dtype=np.int32)
    cdef int[::1] ov = out
    cdef Py_ssize_t i
    for i in range(a.shape[0]):
        ov[i] = pfc_fhan_branch(a[i], b[i], rv[i], hv[i])
    return out.reshape(n)


def trig(name, x, y=None):
    """Elementwise pfc_sinf/cosf/atanf/asinf/wrap_pi (x) or pfc_atan2f (y=x, x=y arg)."""
    cdef const float[::1] xv = _f32(x)
    cdef const float[::1] yv = _f32(y if y is not None else x)
    out = np.empty(xv.shape[0], dtype=np.float32)
    cdef float[::1] ov = out
    cdef Py_ssize_t i
    cdef int k = ("sin", "cos", "atan", "asin", "wrap_pi", "atan2").index(name)
    for i in range(xv.shape[0]):
        if k == 0: ov[i] = pfc_sinf(xv[i])
        elif k == 1: ov[i] = pfc_cosf(xv[i])
        elif k == 2: ov[i] = pfc_atanf(xv[i])
        elif k == 3: ov[i] = pfc_asinf(xv[i])
        elif k == 4: ov[i] = pfc_wrap_pi(xv[i])
        else: ov[i] = pfc_atan2f(xv[i], yv[i])   # atan2(first, second)
    return out


def td_run(v, float r, float h0, float dt, float v1=0.0, float v2=0.0):
    """Run the TD over a reference sequence; returns (v1[n], v2[n])."""
    cdef const float[::1] vv = _f32(v)
    cdef Py_ssize_t n = vv.shape[0], k
    o1 = np.empty(n, dtype=np.float32); o2 = np.empty(n, dtype=np.float32)
    cdef float[::1] a = o1
    cdef float[::1] b = o2
    cdef pfc_td_t td
    td.v1 = v1; td.v2 = v2
    for k in range(n):
        pfc_td_step(&td, vv[k], r, h0, dt)
        a[k] = td.v1; b[k] = td.v2
    return o1, o2


def td_step_many(v1, v2, v, r, h0, float dt):
    """One TD step for many independent (v1, v2, v, r, h0): returns (v1', v2')."""
    n = np.broadcast(np.asarray(v1), np.asarray(v2), np.asarray(v), np.asarray(r), np.asarray(h0)).shape
    cdef const float[::1] a = _f32(np.broadcast_to(v1, n).ravel())
    cdef const float[::1] b = _f32(np.broadcast_to(v2, n).ravel())
    cdef const float[::1] vv = _f32(np.broadcast_to(v, n).ravel())
    cdef const float[::1] rv = _f32(np.broadcast_to(r, n).ravel())
    cdef const float[::1] hv = _f32(np.broadcast_to(h0, n).ravel())
    o1 = np.empty(a.shape[0], dtype=np.float32); o2 = np.empty(a.shape[0], dtype=np.float32)
    cdef float[::1] p1 = o1
    cdef float[::1] p2 = o2
    cdef pfc_td_t td
    cdef Py_ssize_t i
    for i in range(a.shape[0]):
        td.v1 = a[i]; td.v2 = b[i]
        pfc_td_step(&td, vv[i], rv[i], hv[i], dt)
        p1[i] = td.v1; p2[i] = td.v2
    return o1.reshape(n), o2.reshape(n)


def eso_step_many(z, err, u, float b01, float b02, float b03, float b, float delta, float dt):
    """One ESO step for many independent states: z (n, 3) -> new (n, 3)."""
    cdef float[:, ::1] zv = _f32(z).reshape(-1, 3).copy()
    cdef const float[::1] ev = _f32(err)
    cdef const float[::1] uv = _f32(u)
    cdef pfc_eso_t s
    cdef Py_ssize_t i
    for i in range(zv.shape[0]):
        s.z1 = zv[i, 0]; s.z2 = zv[i, 1]; s.z3 = zv[i, 2]
        pfc_eso_step(&s, ev[i], uv[i], b01, b02, b03, b, delta, dt)
        zv[i, 0] = s.z1; zv[i, 1] = s.z2; zv[i, 2] = s.z3
    return np.asarray(zv)


def eso_run(y, u, float b01, float b02, float b03, float b, float delta, float dt, z0=(0.0, 0.0, 0.0)):
    """Observe a measured output y[k] with input u[k]; returns z (n, 3) after each step."""
    cdef const float[::1] yv = _f32(y)
    cdef const float[::1] uv = _f32(u)
    cdef Py_ssize_t n = yv.shape[0], k
    out = np.empty((n, 3), dtype=np.float32)
    cdef float[:, ::1] ov = out
    cdef pfc_eso_t s
    s.z1 = z0[0]; s.z2 = z0[1]; s.z3 = z0[2]
    for k in range(n):
        pfc_eso_step(&s, s.z1 - yv[k], uv[k], b01, b02, b03, b, delta, dt)
        ov[k, 0] = s.z1; ov[k, 1] = s.z2; ov[k, 2] = s.z3
    return out


def nlsef_many(e1, e2, float c, float r, float h1, float k1, float k2, z3, float b, bint pd):
    """u = (u0 - z3)/b with u0 from eq. 33 (fhan) or eq. 35 (pd=True), elementwise."""
    cdef const float[::1] a = _f32(e1)
    cdef const float[::1] d = _f32(e2)
    cdef const float[::1] zz = _f32(z3)
    out = np.empty(a.shape[0], dtype=np.float32)
    cdef float[::1] ov = out
    cdef Py_ssize_t i
    cdef float u0
    for i in range(a.shape[0]):
        u0 = pfc_nlsef_pd(a[i], d[i], k1, k2) if pd else pfc_nlsef_fhan(a[i], d[i], c, r, h1)
        ov[i] = pfc_nlsef_compensate(u0, zz[i], b)
    return out


def att_trig_from_quat(q):
    """(n, 4) quaternions -> (n, 6) [s_phi, c_phi, s_theta, c_theta, s_psi, c_psi] (no trig)."""
    cdef const float[:, ::1] qv = _f32(q).reshape(-1, 4)
    out = np.empty((qv.shape[0], 6), dtype=np.float32)
    cdef float[:, ::1] ov = out
    cdef Py_ssize_t i
    for i in range(qv.shape[0]):
        pfc_att_trig_from_quat(&qv[i, 0], &ov[i, 0])
    return out


def euler_from_quat(q):
    """(n, 4) quaternions -> (n, 3) Euler ZYX."""
    cdef const float[:, ::1] qv = _f32(q).reshape(-1, 4)
    out = np.empty((qv.shape[0], 3), dtype=np.float32)
    cdef float[:, ::1] ov = out
    cdef Py_ssize_t i
    for i in range(qv.shape[0]):
        pfc_euler_from_quat(&qv[i, 0], &ov[i, 0])
    return out


def virtual_to_thrust(u, psi, float mass, float g, float tan_tilt_max, float min_up_acc):
    """eq. 30 for (n, 3) virtual controls: returns (out (n,3) [U1, phi_d, theta_d], used (n,3), limited (n,))."""
    cdef const float[:, ::1] uv = _f32(u).reshape(-1, 3)
    cdef const float[::1] pv = _f32(psi)
    n = uv.shape[0]
    out = np.empty((n, 3), dtype=np.float32); used = np.empty((n, 3), dtype=np.float32)
    lim = np.empty(n, dtype=np.int32)
    cdef float[:, ::1] ov = out
    cdef float[:, ::1] sv = used
    cdef int[::1] lv = lim
    cdef Py_ssize_t i
    cdef float s, c
    for i in range(n):
        pfc_sincosf(pv[i], &s, &c)
        lv[i] = pfc_virtual_to_thrust(&uv[i, 0], s, c, mass, g, tan_tilt_max, min_up_acc, &ov[i, 0], &sv[i, 0])
    return out, used, lim


def moments_from_virtual(u, euler, inertia, bint inverse=False):
    """I_B W^-1 u (or, inverse=True, W I_B^-1 M) for (n, 3) rows at Euler angles (n, 3)
    (their sines/cosines taken with pfc_sincosf here; the tick takes them from the quaternion)."""
    cdef const float[:, ::1] uv = _f32(u).reshape(-1, 3)
    cdef const float[:, ::1] ev = _f32(euler).reshape(-1, 3)
    cdef const float[::1] iv = _f32(inertia)
    out = np.empty((uv.shape[0], 3), dtype=np.float32)
    cdef float[:, ::1] ov = out
    cdef Py_ssize_t i
    cdef float sc[4]
    for i in range(uv.shape[0]):
        pfc_sincosf(ev[i, 0], &sc[0], &sc[1])
        pfc_sincosf(ev[i, 1], &sc[2], &sc[3])
        if inverse:
            pfc_virtual_from_moments(&uv[i, 0], sc, &iv[0], &ov[i, 0])
        else:
            pfc_moments_from_virtual(&uv[i, 0], sc, &iv[0], &ov[i, 0])
    return out


def wrench_apply(C, n2):
    """C n2 for (n,4,4) and (n,4)."""
    cdef const float[:, :, ::1] cv = _f32(C).reshape(-1, 4, 4)
    cdef const float[:, ::1] nv = _f32(n2).reshape(-1, 4)
    out = np.empty((nv.shape[0], 4), dtype=np.float32)
    cdef float[:, ::1] ov = out
    cdef Py_ssize_t i
    for i in range(nv.shape[0]):
        pfc_wrench_apply(&cv[i if cv.shape[0] > 1 else 0, 0, 0], &nv[i, 0], &ov[i, 0])
    return out
