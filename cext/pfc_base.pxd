# Cython declarations of cext/include/pfc_base.h, the PID and LQR baselines as float32
# kernels: one copy of their C API for the Cython modules of cext.  Macros are declared
# as values so that the numbers come from the header the C is compiled with.
from libc.stdint cimport uint32_t

from cext.pfc cimport pfc_input_t, pfc_output_t

cdef extern from "pfc_base.h":
    ctypedef struct pfc_base_model_t:
        float dt
    ctypedef struct pfc_pid_params_t:
        pfc_base_model_t model
    ctypedef struct pfc_pid_state_t:
        float vel_int[3]
        float rate_int[3]
        float prev_rate_err[3]
        float Cn_inv[16]
        uint32_t prev_flags
    ctypedef struct pfc_lqr_params_t:
        pfc_base_model_t model
        float K[48]
        float K_i[12]
        float pos_int_max[3]
        float pos_err_max
        float thrust_hover
        float tilt_cos_min
    ctypedef struct pfc_lqr_state_t:
        float pos_int[3]
        float Cn_inv[16]
        uint32_t prev_flags

    int PFC_BASE_MODEL_NFIELDS, PFC_PID_NFIELDS, PFC_LQR_NFIELDS, PFC_LQR_NX, PFC_LQR_NU

    void pfc_pid_reset(pfc_pid_state_t *s, const pfc_pid_params_t *p)
    uint32_t pfc_pid_tick(pfc_pid_state_t *s, const pfc_pid_params_t *p, const pfc_input_t *inp,
                          pfc_output_t *out)
    void pfc_lqr_reset(pfc_lqr_state_t *s, const pfc_lqr_params_t *p)
    void pfc_lqr_params_changed(pfc_lqr_state_t *s, const pfc_lqr_params_t *p)
    uint32_t pfc_lqr_tick(pfc_lqr_state_t *s, const pfc_lqr_params_t *p, const pfc_input_t *inp,
                          pfc_output_t *out)
    uint32_t pfc_pid_state_size()
    uint32_t pfc_lqr_state_size()
