/*
 * base_lqr.c -- the hover LQR with integral action on position (LQI) as a float32
 * kernel, the C twin of firmware_py/lqr.py HoverLQR.update (its float64 oracle).
 *
 * Only the law runs here: u = -K e - K_i xi about level hover, with the horizontal
 * position and velocity errors rotated into the yaw frame (the model is linearised at
 * yaw 0) and the thrust's operating point m g / (cos phi cos theta).  K and K_i solve
 * the discrete Riccati equation of the 12 (15) state model; that is a host job at
 * parameter change (scipy in firmware_py/lqr.py), as an MCU port would precompute it,
 * and so are the integral clamps and the far-target radius derived from K.
 *
 * Anti-windup: the x, y integrals are frozen while last tick's flags report a thrust or
 * roll/pitch saturation or while this tick's position error is clipped, the z integral
 * while the thrust saturated; all three are clamped to pos_int_max.  In attitude mode
 * they are held and not applied.
 */
#include "pfc_base.h"

static void clear_memory(pfc_lqr_state_t *s)
{
    for (int i = 0; i < 3; ++i) s->pos_int[i] = 0.0f;
    s->prev_flags = 0u;
}

void pfc_lqr_reset(pfc_lqr_state_t *s, const pfc_lqr_params_t *p)
{
    clear_memory(s);
    pfc_base_nominal_inverse(&p->model, s->Cn_inv);
}

static void clamp_integrals(pfc_lqr_state_t *s, const pfc_lqr_params_t *p)
{
    for (int i = 0; i < 3; ++i) s->pos_int[i] = pfc_clampf(s->pos_int[i], -p->pos_int_max[i], p->pos_int_max[i]);
}

void pfc_lqr_params_changed(pfc_lqr_state_t *s, const pfc_lqr_params_t *p)
{
    clamp_integrals(s, p);
}

/* a (NED) rotated into the yaw-aligned frame: [c a0 + s a1, -s a0 + c a1, a2] */
static void to_yaw_frame(const float a[3], float s_psi, float c_psi, float e[3])
{
    e[0] = c_psi * a[0] + s_psi * a[1];
    e[1] = -s_psi * a[0] + c_psi * a[1];
    e[2] = a[2];
}

/* The 12-state error of position mode; returns 1 when the horizontal error was clipped
 * to pos_err_max (a far target is flown towards at a bounded tilt, not with a linear
 * law far outside its model). */
static int position_error(const pfc_lqr_params_t *p, const pfc_input_t *in, const float euler[3],
                          const float sc[6], float e[PFC_LQR_NX])
{
    float dp[3] = {in->pos[0] - in->sp[0], in->pos[1] - in->sp[1], in->pos[2] - in->sp[2]};
    to_yaw_frame(dp, sc[4], sc[5], &e[0]);
    float r_xy = pfc_sqrtf(e[0] * e[0] + e[1] * e[1]);
    int clipped = r_xy > p->pos_err_max;
    if (clipped) {
        float k = p->pos_err_max / r_xy;
        e[0] *= k; e[1] *= k;
    }
    to_yaw_frame(in->vel, sc[4], sc[5], &e[3]);
    e[6] = euler[0];
    e[7] = euler[1];
    e[8] = pfc_wrap_pi(euler[2] - in->sp[3]);
    for (int i = 0; i < 3; ++i) e[9 + i] = in->omega[i];
    return clipped;
}

/* Attitude mode: no translational error, the attitude about the commanded one. */
static void attitude_error(const pfc_input_t *in, const float euler[3], float e[PFC_LQR_NX])
{
    for (int i = 0; i < 6; ++i) e[i] = 0.0f;
    e[6] = euler[0] - in->sp[0];
    e[7] = euler[1] - in->sp[1];
    e[8] = pfc_wrap_pi(euler[2] - in->sp[2]);
    for (int i = 0; i < 3; ++i) e[9 + i] = in->omega[i];
}

/* u = -K e */
static void feedback(const pfc_lqr_params_t *p, const float e[PFC_LQR_NX], float u[PFC_LQR_NU])
{
    for (int r = 0; r < PFC_LQR_NU; ++r) {
        const float *k = &p->K[r * PFC_LQR_NX];
        float acc = 0.0f;
        for (int j = 0; j < PFC_LQR_NX; ++j) acc += k[j] * e[j];
        u[r] = -acc;
    }
}

/* The integrals' step (frozen axes held), their clamp, and u -= K_i xi. */
static void integral_action(pfc_lqr_state_t *s, const pfc_lqr_params_t *p, const float e[3],
                            int freeze_xy, int freeze_z, float u[PFC_LQR_NU])
{
    const float dt = p->model.dt;
    if (!freeze_xy) {
        s->pos_int[0] += e[0] * dt;
        s->pos_int[1] += e[1] * dt;
    }
    if (!freeze_z) s->pos_int[2] += e[2] * dt;
    clamp_integrals(s, p);
    for (int r = 0; r < PFC_LQR_NU; ++r) {
        const float *k = &p->K_i[r * 3];
        u[r] -= k[0] * s->pos_int[0] + k[1] * s->pos_int[1] + k[2] * s->pos_int[2];
    }
}

uint32_t pfc_lqr_tick(pfc_lqr_state_t *s, const pfc_lqr_params_t *p, const pfc_input_t *in,
                      pfc_output_t *out)
{
    const pfc_base_model_t *m = &p->model;
    float euler[3], sc[6], C[16];
    pfc_euler_from_quat(in->quat, euler);
    pfc_att_trig_from_quat(in->quat, sc);
    for (int i = 0; i < 3; ++i) out->euler[i] = euler[i];
    uint32_t flags = pfc_base_map(m, in, C, s->Cn_inv, out);

    if (!in->armed) {
        /* the integrals start from zero on the first armed tick (as the numpy baseline's reset on arm) */
        clear_memory(s);
        pfc_base_disarmed(m, euler, out);
        flags |= PFC_FLAG_DISARMED;
        out->flags = flags;
        return flags;
    }

    float e[PFC_LQR_NX], u[PFC_LQR_NU], thrust0;
    if (in->mode == PFC_MODE_POSITION) {
        int clipped = position_error(p, in, euler, sc, e);
        if (clipped) flags |= PFC_FLAG_TILT_LIMIT;
        feedback(p, e, u);
        const uint32_t prev = s->prev_flags;
        int sat_thr = (prev & PFC_FLAG_SAT_THRUST) != 0u;
        int sat_xy = sat_thr || clipped || (prev & PFC_FLAG_SAT_RP) != 0u;
        integral_action(s, p, e, sat_xy, sat_thr, u);
        thrust0 = p->thrust_hover;
        out->att_ref[0] = 0.0f; out->att_ref[1] = 0.0f; out->att_ref[2] = in->sp[3];
    } else {
        attitude_error(in, euler, e);
        feedback(p, e, u);
        u[0] = 0.0f;                         /* the commanded thrust replaces the regulator's */
        thrust0 = in->sp[3];
        for (int i = 0; i < 3; ++i) out->att_ref[i] = in->sp[i];
    }
    /* thrust: the operating point over the tilt (c_phi c_theta, no trig), plus the deviation */
    float tilt_cos = sc[1] * sc[3];
    if (tilt_cos < p->tilt_cos_min) tilt_cos = p->tilt_cos_min;
    float U[4] = {thrust0 / tilt_cos + u[0], u[1], u[2], u[3]};

    flags |= pfc_base_allocate(m, C, s->Cn_inv, U, out);
    s->prev_flags = flags;
    out->flags = flags;
    return flags;
}
