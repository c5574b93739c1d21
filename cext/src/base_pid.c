/*
 * base_pid.c -- the cascaded PID baseline as a float32 kernel, the C twin of
 * firmware_py/pid.py CascadedPID (its float64 oracle):
 *
 *   position P -> velocity PI (setpoint norm <= vel_max) -> NED acceleration
 *   -> eq. 30 (pfc_virtual_to_thrust, the ADRC's own conversion and tilt limit)
 *   -> attitude P (yaw error wrapped) -> body-rate PI(D) (setpoint clamped per axis)
 *   -> angular acceleration -> M = I alpha + omega x I omega -> the tick's allocation.
 *
 * Anti-windup: each integral is clamped, and frozen while the previous tick's flags
 * say the axis it drives was cut: velocity x, y by the tilt limit or the roll/pitch
 * saturation, velocity z by the thrust saturation, roll/pitch rates by the roll/pitch
 * saturation, the yaw rate by the yaw saturation.  Those flags are this kernel's own
 * output of the last tick (tilt bit included), kept in the state.
 */
#include "pfc_base.h"

static void zero3(float v[3]) { v[0] = 0.0f; v[1] = 0.0f; v[2] = 0.0f; }

static void clear_memory(pfc_pid_state_t *s)
{
    zero3(s->vel_int);
    zero3(s->rate_int);
    zero3(s->prev_rate_err);
    s->prev_flags = 0u;
}

void pfc_pid_reset(pfc_pid_state_t *s, const pfc_pid_params_t *p)
{
    clear_memory(s);
    pfc_base_nominal_inverse(&p->model, s->Cn_inv);
}

/* One integrator step of k_i e, clamped to +-imax; held unchanged when frozen. */
static float integrate(float acc, float k_i, float e, float dt, float imax, int frozen)
{
    if (frozen) return acc;
    return pfc_clampf(acc + k_i * e * dt, -imax, imax);
}

/* Position P -> velocity PI: the NED acceleration the outer loops ask for. */
static void velocity_loop(pfc_pid_state_t *s, const pfc_pid_params_t *p, const pfc_input_t *in,
                          int freeze_xy, int freeze_z, float acc[3])
{
    float v_sp[3];
    v_sp[0] = p->xy_p * (in->sp[0] - in->pos[0]);
    v_sp[1] = p->xy_p * (in->sp[1] - in->pos[1]);
    v_sp[2] = p->z_p * (in->sp[2] - in->pos[2]);
    /* the setpoint's norm, not each axis, is limited: a diagonal move keeps its direction */
    float n = pfc_sqrtf(v_sp[0] * v_sp[0] + v_sp[1] * v_sp[1] + v_sp[2] * v_sp[2]);
    if (n > p->vel_max) {
        float k = p->vel_max / n;
        for (int i = 0; i < 3; ++i) v_sp[i] *= k;
    }
    const float dt = p->model.dt;
    for (int i = 0; i < 3; ++i) {
        int horizontal = i < 2;
        float kp = horizontal ? p->vxy_p : p->vz_p;
        float ki = horizontal ? p->vxy_i : p->vz_i;
        float ev = v_sp[i] - in->vel[i];
        s->vel_int[i] = integrate(s->vel_int[i], ki, ev, dt, p->acc_imax, horizontal ? freeze_xy : freeze_z);
        acc[i] = kp * ev + s->vel_int[i];
    }
}

/* Attitude P -> rate PI(D) -> moments (N m, body). */
static void attitude_to_moments(pfc_pid_state_t *s, const pfc_pid_params_t *p, const float euler[3],
                                const float omega[3], const float att_sp[3], int sat_rp, int sat_yaw,
                                float moments[3])
{
    const float dt = p->model.dt;
    const float *inertia = p->model.inertia;
    float e_att[3] = {att_sp[0] - euler[0], att_sp[1] - euler[1], pfc_wrap_pi(att_sp[2] - euler[2])};
    float alpha[3];
    for (int i = 0; i < 3; ++i) {
        int yaw = i == 2;
        float rate_sp = pfc_clampf((yaw ? p->yaw_p : p->att_p) * e_att[i], -p->rate_max, p->rate_max);
        float e_rate = rate_sp - omega[i];
        float kp = yaw ? p->yrate_p : p->rate_p;
        float ki = yaw ? p->yrate_i : p->rate_i;
        float kd = yaw ? 0.0f : p->rate_d;     /* PID_RATE_D is a roll/pitch gain: the yaw rate loop is PI */
        s->rate_int[i] = integrate(s->rate_int[i], ki, e_rate, dt, p->aacc_imax, yaw ? sat_yaw : sat_rp);
        float d = (e_rate - s->prev_rate_err[i]) / dt;
        s->prev_rate_err[i] = e_rate;
        alpha[i] = kp * e_rate + s->rate_int[i] + kd * d;
    }
    /* M = I alpha + omega x (I omega): the rigid body's own gyroscopic moment is supplied */
    float iw[3] = {inertia[0] * omega[0], inertia[1] * omega[1], inertia[2] * omega[2]};
    moments[0] = inertia[0] * alpha[0] + (omega[1] * iw[2] - omega[2] * iw[1]);
    moments[1] = inertia[1] * alpha[1] + (omega[2] * iw[0] - omega[0] * iw[2]);
    moments[2] = inertia[2] * alpha[2] + (omega[0] * iw[1] - omega[1] * iw[0]);
}

uint32_t pfc_pid_tick(pfc_pid_state_t *s, const pfc_pid_params_t *p, const pfc_input_t *in,
                      pfc_output_t *out)
{
    const pfc_base_model_t *m = &p->model;
    float euler[3], sc[6], C[16];
    pfc_euler_from_quat(in->quat, euler);
    pfc_att_trig_from_quat(in->quat, sc);
    for (int i = 0; i < 3; ++i) out->euler[i] = euler[i];
    uint32_t flags = pfc_base_map(m, in, C, s->Cn_inv, out);

    if (!in->armed) {
        /* the integrators start from zero on the first armed tick (as the numpy baseline's reset on arm) */
        clear_memory(s);
        pfc_base_disarmed(m, euler, out);
        flags |= PFC_FLAG_DISARMED;
        out->flags = flags;
        return flags;
    }

    const uint32_t prev = s->prev_flags;
    const int sat_yaw = (prev & PFC_FLAG_SAT_YAW) != 0u;
    const int sat_rp = (prev & PFC_FLAG_SAT_RP) != 0u;
    const int sat_thr = (prev & PFC_FLAG_SAT_THRUST) != 0u;
    const int sat_tilt = (prev & PFC_FLAG_TILT_LIMIT) != 0u;

    float U[4], att_ref[3];
    if (in->mode == PFC_MODE_POSITION) {
        float acc[3], conv[3], used[3];
        velocity_loop(s, p, in, sat_tilt || sat_rp, sat_thr, acc);
        if (pfc_virtual_to_thrust(acc, sc[4], sc[5], m->mass, m->g, p->tan_tilt_max, p->min_up_acc,
                                  conv, used))
            flags |= PFC_FLAG_TILT_LIMIT;
        U[0] = conv[0]; att_ref[0] = conv[1]; att_ref[1] = conv[2]; att_ref[2] = in->sp[3];
    } else {
        /* attitude mode: the velocity integrals are held, not applied */
        att_ref[0] = in->sp[0]; att_ref[1] = in->sp[1]; att_ref[2] = in->sp[2];
        U[0] = in->sp[3];
    }
    attitude_to_moments(s, p, euler, in->omega, att_ref, sat_rp, sat_yaw, &U[1]);
    for (int i = 0; i < 3; ++i) out->att_ref[i] = att_ref[i];

    flags |= pfc_base_allocate(m, C, s->Cn_inv, U, out);
    s->prev_flags = flags;
    out->flags = flags;
    return flags;
}
