/*
 * base_common.c -- what the PID and LQR baselines share: the allocation through the
 * ADRC tick's own kernels (alloc.c), the disarmed outputs, a NaN-transparent clamp.
 *
 * The allocation steps are pfc_tick's, in its order: the measured map and its guarded
 * inverse first (so the guard is reported on disarmed ticks too), then the prioritised
 * saturation, the rotor speeds and the wrench they achieve.  Only alloc.c's functions
 * are called: a baseline that allocated by other rules would not be the comparison
 * it claims to be.
 */
#include "pfc_base.h"

uint32_t pfc_pid_state_size(void) { return (uint32_t)sizeof(pfc_pid_state_t); }
uint32_t pfc_lqr_state_size(void) { return (uint32_t)sizeof(pfc_lqr_state_t); }

void pfc_base_nominal_inverse(const pfc_base_model_t *m, float Cn_inv[16])
{
    float len[4], fold[4], C[16];
    for (int i = 0; i < 4; ++i) { len[i] = m->lever_ref; fold[i] = 0.0f; }
    pfc_wrench_map(len, fold, m->kf, m->km, C);
    (void)pfc_alloc_invert(C, m->kf, m->km, m->lever_ref, 0.0f, Cn_inv);
}

uint32_t pfc_base_map(const pfc_base_model_t *m, const pfc_input_t *in, float C[16],
                      float Cn_inv[16], pfc_output_t *out)
{
    pfc_wrench_map(in->arm_len, in->fold, m->kf, m->km, C);
    out->guard = pfc_alloc_invert(C, m->kf, m->km, m->lever_ref, m->guard_min, Cn_inv);
    return (out->guard < m->guard_min) ? PFC_FLAG_ALLOC_REFUSE : 0u;
}

uint32_t pfc_base_allocate(const pfc_base_model_t *m, const float C[16], const float Cn_inv[16],
                           const float U[4], pfc_output_t *out)
{
    float n2[4];
    uint32_t flags = (uint32_t)pfc_alloc_saturate(Cn_inv, U, m->kf, m->km, m->lever_ref,
                                                  m->speed_min * m->speed_min,
                                                  m->speed_max * m->speed_max, n2);
    for (int i = 0; i < 4; ++i) {
        out->U[i] = U[i];
        out->rotor_cmd[i] = pfc_sqrtf(n2[i]);
    }
    pfc_wrench_apply(C, n2, out->U_ach);
    return flags;
}

/* The zeros are written one by one: as a loop, gcc -O2 turns the eight contiguous zero
 * stores (U, U_ach) into a call of libc's memset, and the tick must not leave the kernels
 * (lab/mcu/baselines.py checks what the tick calls on the MCU). */
void pfc_base_disarmed(const pfc_base_model_t *m, const float euler[3], pfc_output_t *out)
{
    for (int i = 0; i < 4; ++i) out->rotor_cmd[i] = m->speed_min;
    out->U[0] = 0.0f; out->U[1] = 0.0f; out->U[2] = 0.0f; out->U[3] = 0.0f;
    out->U_ach[0] = 0.0f; out->U_ach[1] = 0.0f; out->U_ach[2] = 0.0f; out->U_ach[3] = 0.0f;
    for (int i = 0; i < 3; ++i) out->att_ref[i] = euler[i];
}

/* Written so that a NaN fails both comparisons and comes out unchanged: a clamp that
 * turned NaN into a bound would hide a broken measurement behind a plausible value. */
float pfc_clampf(float v, float lo, float hi)
{
    if (v < lo) return lo;
    if (v > hi) return hi;
    return v;
}
