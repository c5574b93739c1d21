# Cython declarations of cext/include/pfc_q.h, the fixed-point (Q-format) kernels, for the
# Cython modules of cext; the float32 types they convert from are in pfc.pxd.
from libc.stdint cimport int32_t, uint32_t, uint64_t

from cext.pfc cimport pfc_input_t, pfc_output_t, pfc_params_t

cdef extern from "pfc_q.h":
    ctypedef struct pfc_qgain_t:
        int32_t m
        int32_t s
    ctypedef struct pfc_fhan_q_t:
        pass
    ctypedef struct pfc_fal_q_t:
        int32_t delta
        pfc_qgain_t inv_d_half
        pfc_qgain_t inv_d_34
        int32_t fb
    ctypedef struct pfc_td_q_t:
        int32_t v1, v2
    ctypedef struct pfc_eso_q_t:
        int32_t z1, z2, z3
    ctypedef struct pfc_chan_q_t:
        pfc_fhan_q_t td
        pfc_fal_q_t fal
        pfc_fhan_q_t nl
    ctypedef struct pfc_params_q_t:
        pfc_chan_q_t ch[6]
        int32_t guard_min
    ctypedef struct pfc_input_q_t:
        pass
    ctypedef struct pfc_output_q_t:
        pass
    ctypedef struct pfc_state_q_t:
        pfc_td_q_t td[6]
        pfc_eso_q_t eso[6]
        int32_t u[6]

    int PFC_QP, PFC_QA, PFC_QF, PFC_QT, PFC_QM, PFC_QL

    # qmath_q.c
    uint32_t pfc_isqrt64(uint64_t v)
    void pfc_sincos_q(int32_t x, int32_t *s, int32_t *c)
    int32_t pfc_atan2_q(int32_t y, int32_t x)
    int32_t pfc_asin_q(int32_t x)
    # fal_fhan_q.c, td_q.c, eso_q.c, nlsef_q.c
    int32_t pfc_fal_half_q(int32_t e, const pfc_fal_q_t *k)
    int32_t pfc_fal_quarter_q(int32_t e, const pfc_fal_q_t *k)
    int32_t pfc_fhan_q(int32_t x1, int32_t x2, const pfc_fhan_q_t *k)
    void pfc_td_step_q(pfc_td_q_t *td, int32_t v, const pfc_chan_q_t *k)
    void pfc_eso_step_q(pfc_eso_q_t *eso, int32_t err, int32_t u, const pfc_chan_q_t *k)
    int32_t pfc_nlsef_fhan_q(int32_t e1, int32_t e2, const pfc_chan_q_t *k)
    int32_t pfc_nlsef_pd_q(int32_t e1, int32_t e2, const pfc_chan_q_t *k)
    int32_t pfc_nlsef_compensate_q(int32_t u0, int32_t z3, const pfc_chan_q_t *k)
    # alloc_q.c
    void pfc_wrench_map_q(const int *len, const int *fold, const pfc_params_q_t *k,
                          int *Cn, int *xy)
    int32_t pfc_alloc_invert_q(const int *Cn, int32_t guard_min, int *inv)
    int pfc_alloc_saturate_q(const int *inv, const int *U, const pfc_params_q_t *k, int *w)
    void pfc_wrench_apply_q(const int *xy, const int *w, const pfc_params_q_t *k, int *W)
    # qconv.c
    int pfc_params_to_q(const pfc_params_t *p, pfc_params_q_t *q)
    void pfc_input_to_q(const pfc_input_t *inp, pfc_input_q_t *q)
    void pfc_output_from_q(const pfc_output_q_t *q, pfc_output_t *out)
    # tick_q.c
    void pfc_ctrl_reset_q(pfc_state_q_t *s, const pfc_params_q_t *p)
    uint32_t pfc_tick_q(pfc_state_q_t *s, const pfc_params_q_t *p, const pfc_input_q_t *inp,
                        pfc_output_q_t *out)
    uint32_t pfc_state_q_size()
