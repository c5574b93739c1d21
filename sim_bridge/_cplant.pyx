# distutils: sources = sim_bridge/csrc/plant.c
# distutils: include_dirs = sim_bridge/csrc
"""The C backend of :class:`sim_bridge.plant.Plant`: a thin layer over ``csrc/plant.c``.

Same interface as :class:`sim_bridge.plant.ReferenceEngine`; the C does the
whole step (servos, mass properties, the arms' relative angular momentum, RK4,
ground, Dryden, outputs).
"""
from cpython.float cimport PyFloat_AS_DOUBLE, PyFloat_CheckExact
from cpython.list cimport PyList_CheckExact
from cpython.tuple cimport PyTuple_CheckExact

import numpy as np
cimport numpy as cnp

cnp.import_array()

cdef extern from "plant.h":
    int PF_NX
    ctypedef struct pf_params:
        double dt, g, rho, kf, km, jp, rotor_radius
        double speed_min, speed_max, motor_tau
        double len_min, len_max, len_rate
        double fold_min, fold_max, fold_rate
        double drag_cd, drag_area
        double body_mass
        double body_cog[3]
        double body_inertia[9]
        double arm_mass, arm_width, arm_height
        double motor_mass, motor_radius, motor_height
        double rotor_mass, rotor_height
        double elo_mass
        double elo_size[3]
        double elo_offset
    ctypedef struct pf_config:
        double mass
        double cog[3]
        double inertia[9]
        double inertia_inv[9]
        double pos[4][3]
        double dir[4][2]
    ctypedef struct pf_state:
        double x[17]
        double len[4]
        double fold[4]
        int on_ground
        double eta[3]
        double wind_steady[3]
        double w20
        double wind_ned[3]
        double accel_body[3]
        double dist_force[3]
        double dist_moment[3]
        double h_arm[3]
        pf_config cfg
    void pf_configuration(const pf_params *p, const double *len, const double *fold, pf_config *out)
    void pf_reset(const pf_params *p, pf_state *s, const double *x, const double *len, const double *fold,
                  int on_ground, const double *eta, const double *fc, const double *mc)
    void pf_set_wind(const pf_params *p, pf_state *s, const double *steady, double w20,
                     const double *fc, const double *mc)
    int pf_step(const pf_params *p, pf_state *s, const double *rotor_cmd, const double *len_cmd,
                const double *fold_cmd, const double *fc0, const double *mc0,
                const double *fc1, const double *mc1, const double *xi) nogil


cdef inline void _load(object src, double *dst, int n) except *:
    """Copy n numbers from a float64 or float32 array or a list/tuple of floats (fast paths) or any sequence
    into dst. The fast paths read the memory or the float objects directly: eight commands a step went
    through a memoryview each, more than the step's own arithmetic in hover."""
    cdef cnp.ndarray a
    cdef int i, t
    cdef const double *pd
    cdef const float *pf
    cdef object item
    if cnp.PyArray_CheckExact(src):
        a = <cnp.ndarray>src
        if a.ndim == 1 and cnp.PyArray_ISCARRAY_RO(a):
            if a.shape[0] != n:
                raise ValueError(f"expected {n} numbers, got {a.shape[0]}")
            t = cnp.PyArray_TYPE(a)
            if t == cnp.NPY_DOUBLE:
                pd = <const double *>cnp.PyArray_DATA(a)
                for i in range(n):
                    dst[i] = pd[i]
                return
            if t == cnp.NPY_FLOAT:            # float32 commands: widening is exact, as float() of each is
                pf = <const float *>cnp.PyArray_DATA(a)
                for i in range(n):
                    dst[i] = pf[i]
                return
    elif PyList_CheckExact(src) or PyTuple_CheckExact(src):
        if len(src) != n:
            raise ValueError(f"expected {n} numbers, got {len(src)}")
        for i in range(n):
            item = src[i]
            dst[i] = PyFloat_AS_DOUBLE(item) if PyFloat_CheckExact(item) else float(item)
        return
    if len(src) != n:
        raise ValueError(f"expected {n} numbers, got {len(src)}")
    for i in range(n):
        dst[i] = float(src[i])


cdef object _array(const double *src, int n):
    cdef cnp.ndarray[cnp.float64_t, ndim=1] out = np.empty(n)
    cdef int i
    for i in range(n):
        out[i] = src[i]
    return out


cdef class CEngine:
    """Plant state and step in C; built from an airframe, dt and the back-solved fuselage inertia."""
    cdef pf_params p
    cdef pf_state s
    cdef object _views

    def __init__(self, af, double dt, body_inertia):
        cdef int j
        p = &self.p
        p.dt = dt
        p.g = af.g
        p.rho = af.rho
        p.kf = af.kf
        p.km = af.km
        p.jp = af.jp
        p.rotor_radius = af.rotor_radius
        p.speed_min = af.speed_min
        p.speed_max = af.speed_max
        p.motor_tau = af.motor_time_constant
        p.len_min = af.arm_length_min
        p.len_max = af.arm_length_max
        p.len_rate = af.arm_length_rate
        p.fold_min = af.fold_min
        p.fold_max = af.fold_max
        p.fold_rate = af.arm_fold_rate
        p.drag_cd = af.drag_cd
        p.drag_area = af.drag_area
        p.body_mass = af.body_mass
        inertia = np.asarray(body_inertia, dtype=float).reshape(9)
        for j in range(3):
            p.body_cog[j] = af.body_cog[j]
            p.elo_size[j] = af.elo_size[j]
        for j in range(9):
            p.body_inertia[j] = inertia[j]
        p.arm_mass = af.arm_mass
        p.arm_width = af.arm_width
        p.arm_height = af.arm_height
        p.motor_mass = af.motor_mass
        p.motor_radius = af.motor_radius
        p.motor_height = af.motor_height
        p.rotor_mass = af.rotor_mass
        p.rotor_height = af.rotor_height
        p.elo_mass = af.elo_mass
        p.elo_offset = af.elo_offset
        zeros = np.zeros(17)
        zeros[6] = 1.0
        self.reset(zeros, [af.arm_length_nominal] * 4, [0.0] * 4, True, [0.0] * 3, [0.0] * 3, [0.0] * 3)

    def reset(self, x, lengths, folds, bint on_ground, eta, contact_force, contact_moment):
        """Set the full state and recompute the outputs."""
        cdef double xx[17]
        cdef double l[4]
        cdef double f[4]
        cdef double e[3]
        cdef double fc[3]
        cdef double mc[3]
        _load(np.asarray(x, dtype=float), xx, 17)
        _load(lengths, l, 4)
        _load(folds, f, 4)
        _load(eta, e, 3)
        _load(contact_force, fc, 3)
        _load(contact_moment, mc, 3)
        pf_reset(&self.p, &self.s, xx, l, f, on_ground, e, fc, mc)

    def set_wind(self, steady_ned, double w20, contact_force, contact_moment):
        """Change the steady wind and W20; outputs follow at once."""
        cdef double st[3]
        cdef double fc[3]
        cdef double mc[3]
        _load(steady_ned, st, 3)
        _load(contact_force, fc, 3)
        _load(contact_moment, mc, 3)
        pf_set_wind(&self.p, &self.s, st, w20, fc, mc)

    def step(self, rotor_cmd, length_cmd, fold_cmd, fc0, mc0, fc1, mc1, xi):
        """Advance one dt (see pf_step)."""
        cdef double n[4]
        cdef double l[4]
        cdef double f[4]
        cdef double a0[3]
        cdef double b0[3]
        cdef double a1[3]
        cdef double b1[3]
        cdef double z[3]
        _load(rotor_cmd, n, 4)
        _load(length_cmd, l, 4)
        _load(fold_cmd, f, 4)
        _load(fc0, a0, 3)
        _load(mc0, b0, 3)
        _load(fc1, a1, 3)
        _load(mc1, b1, 3)
        _load(xi, z, 3)
        if pf_step(&self.p, &self.s, n, l, f, a0, b0, a1, b1, z) != 0:
            raise ValueError(f"non-finite command: rotor {list(rotor_cmd)}, length {list(length_cmd)}, "
                             f"fold {list(fold_cmd)}")

    def configuration(self, lengths, folds):
        """``(mass, cog[3], inertia[3x3], positions[4x3])`` computed by the C code (for tests)."""
        cdef double l[4]
        cdef double f[4]
        cdef pf_config c
        _load(np.asarray(lengths, dtype=float), l, 4)
        _load(np.asarray(folds, dtype=float), f, 4)
        pf_configuration(&self.p, l, f, &c)
        pos = np.array([[c.pos[i][j] for j in range(3)] for i in range(4)])
        return c.mass, _array(c.cog, 3), _array(c.inertia, 9).reshape(3, 3), pos

    def views(self):
        """``(x, arm_lengths, fold_angles, accel_body, dist_force, dist_moment)`` as read-only arrays over the
        engine's own state, no copy: they show every later step.

        For the per-tick packers, which read them at once; a caller that keeps values keeps copies.
        The arrays hold a reference to the engine, so its memory outlives them.
        """
        if self._views is None:
            self._views = (self._view(self.s.x, 17), self._view(self.s.len, 4), self._view(self.s.fold, 4),
                           self._view(self.s.accel_body, 3), self._view(self.s.dist_force, 3),
                           self._view(self.s.dist_moment, 3))
        return self._views

    cdef cnp.ndarray _view(self, double *ptr, int n):
        cdef cnp.npy_intp dims[1]
        dims[0] = n
        cdef cnp.ndarray a = cnp.PyArray_SimpleNewFromData(1, dims, cnp.NPY_FLOAT64, <void *>ptr)
        cnp.set_array_base(a, self)
        a.setflags(write=False)
        return a

    @property
    def x(self):
        return _array(self.s.x, 17)

    @property
    def arm_lengths(self):
        return _array(self.s.len, 4)

    @property
    def fold_angles(self):
        return _array(self.s.fold, 4)

    @property
    def on_ground(self):
        return bool(self.s.on_ground)

    @property
    def eta(self):
        return _array(self.s.eta, 3)

    @property
    def wind_ned(self):
        return _array(self.s.wind_ned, 3)

    @property
    def accel_body(self):
        return _array(self.s.accel_body, 3)

    @property
    def dist_force(self):
        return _array(self.s.dist_force, 3)

    @property
    def dist_moment(self):
        return _array(self.s.dist_moment, 3)

    @property
    def arm_momentum(self):
        """The arms' angular momentum relative to the body at the end of the last step (body, about the CoG)."""
        return _array(self.s.h_arm, 3)
