# Cython declarations of cext/include/pfc.h, the float32 kernels: one copy of the C API
# for every Cython module of cext (_kernels.pyx, _probes.pyx).  Macros are declared as
# values so that the numbers come from the header the C is compiled with.
from libc.stdint cimport int32_t, uint32_t

cdef extern from "pfc.h":
    ctypedef struct pfc_td_t:
        float v1, v2
    ctypedef struct pfc_eso_t:
        float z1, z2, z3
    ctypedef struct pfc_chan_params_t:
        pass
    ctypedef struct pfc_params_t:
        float dt
    ctypedef struct pfc_input_t:
        float pos[3]
        float vel[3]
        float quat[4]
        float omega[3]
        float arm_len[4]
        float fold[4]
        float sp[4]
        int32_t mode
        int32_t armed
    ctypedef struct pfc_output_t:
        float rotor_cmd[4]
        float U[4]
        float U_ach[4]
        float att_ref[3]
        float euler[3]
        float guard
        uint32_t flags
    ctypedef struct pfc_state_t:
        pass

    int PFC_NCH, PFC_CHAN_NFIELDS, PFC_PARAMS_NFIELDS
    int PFC_MODE_POSITION, PFC_MODE_ATTITUDE
    uint32_t PFC_FLAG_SAT_YAW, PFC_FLAG_SAT_RP, PFC_FLAG_SAT_THRUST
    uint32_t PFC_FLAG_ALLOC_REFUSE, PFC_FLAG_TILT_LIMIT, PFC_FLAG_DISARMED, PFC_FLAG_SATURATED

    # trig.c
    float pfc_sinf(float x)
    float pfc_cosf(float x)
    void pfc_sincosf(float x, float *s, float *c)
    float pfc_atanf(float x)
    float pfc_atan2f(float y, float x)
    float pfc_asinf(float x)
    float pfc_wrap_pi(float x)
    # fal_fhan.c
    float pfc_fal_half(float e, float delta)
    float pfc_fal_quarter(float e, float delta)
    float pfc_fhan(float x1, float x2, float r, float h)
    float pfc_fhan_fsg(float x1, float x2, float r, float h)
    int pfc_fhan_branch(float x1, float x2, float r, float h)
    # td.c, eso.c, nlsef.c
    void pfc_td_step(pfc_td_t *td, float v, float r, float h0, float dt)
    void pfc_eso_step(pfc_eso_t *eso, float err, float u, float b01, float b02,
                      float b03, float b, float delta, float dt)
    float pfc_nlsef_fhan(float e1, float e2, float c, float r, float h1)
    float pfc_nlsef_pd(float e1, float e2, float k1, float k2)
    float pfc_nlsef_compensate(float u0, float z3, float b)
    # virtual.c
    void pfc_euler_from_quat(const float q[4], float euler[3])
    void pfc_att_trig_from_quat(const float q[4], float sc[6])
    int pfc_virtual_to_thrust(const float u[3], float s_psi, float c_psi, float mass, float g,
                              float tan_tilt_max, float min_up_acc, float out[3], float u_used[3])
    void pfc_moments_from_virtual(const float u[3], const float sc[4],
                                  const float inertia[3], float moments[3])
    void pfc_virtual_from_moments(const float moments[3], const float sc[4],
                                  const float inertia[3], float u[3])
    # alloc.c
    void pfc_wrench_map(const float len[4], const float fold[4], float kf, float km, float C[16])
    float pfc_alloc_invert(const float C[16], float kf, float km, float lever_ref,
                           float guard_min, float Cn_inv[16])
    int pfc_alloc_saturate(const float Cn_inv[16], const float U[4], float kf, float km,
                           float lever_ref, float n2_min, float n2_max, float n2[4])
    void pfc_wrench_apply(const float C[16], const float n2[4], float W[4])
    # tick.c
    void pfc_params_paper(pfc_params_t *p)
    void pfc_ctrl_reset(pfc_state_t *s, const pfc_params_t *p)
    uint32_t pfc_tick(pfc_state_t *s, const pfc_params_t *p, const pfc_input_t *inp,
                      pfc_output_t *out)
    uint32_t pfc_state_size()
    uint32_t pfc_params_size()
