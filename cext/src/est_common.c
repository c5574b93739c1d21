/*
 * est_common.c -- what both estimators share: defaults, reset and alignment,
 * quaternion helpers, input checks, the GPS delay buffer, the baro offset
 * tracker, the per-tick driver pfc_est_step, status bits and outputs.
 * docs/estimator.md gives the equations and the reasons.
 */
#include "pfc_est.h"

uint32_t pfc_est_state_size(void) { return (uint32_t)sizeof(pfc_est_state_t); }
uint32_t pfc_est_params_size(void) { return (uint32_t)sizeof(pfc_est_params_t); }
uint32_t pfc_est_sens_size(void) { return (uint32_t)sizeof(pfc_sens_t); }
uint32_t pfc_est_output_size(void) { return (uint32_t)sizeof(pfc_est_output_t); }

void pfc_est_params_default(pfc_est_params_t *p)
{
    p->type = 0.0f;
    p->dt = 0.001f;
    p->g = 9.80665f;
    p->mag_n = 0.216f; p->mag_e = 0.0f; p->mag_d = 0.424f;
    p->gyr_noise = 4.9e-5f;      /* 2.8 mdps/sqrt(Hz) (ICM-42688-P class) */
    p->acc_noise = 6.9e-4f;      /* 70 ug/sqrt(Hz) */
    p->gyr_b_noise = 4.0e-5f;      /* sim IMU: 2 x 4 deg/h per sqrt(h) */
    p->acc_b_noise = 6.0e-3f;      /* sim IMU accel bias random walk */
    p->gps_delay = 0.08f;
    p->gps_p_noise = 0.016f;     /* RTK 1.5 cm (+) 0.32 cm lat/lon quantisation */
    p->gps_v_noise = 0.02f;
    p->baro_noise = 0.1f;
    p->mag_noise = 0.005f;
    p->gps_p_gate = 5.0f; p->gps_v_gate = 5.0f; p->baro_gate = 5.0f; p->mag_gate = 3.0f;
    p->gps_tout = 2.0f;
    p->aid_tout = 1.0f;
    p->baro_tau = 5.0f;
    p->baro_fuse = 0.0f;
    p->pred_div = 4.0f;
    p->init_pos = 0.03f; p->init_vel = 0.05f;
    p->init_tilt = 0.003f;       /* one accel sample's noise over g (2.2 mrad); its bias is added */
    p->init_yaw = 0.05f;
    p->init_gb = 0.0087f;        /* 0.5 dps: the gyro's turn-on tolerance */
    p->init_ab = 0.05f;          /* 5 mg: a calibration's 2 mg plus a minute of bias walk */
    p->gb_lim = 0.3f; p->ab_lim = 2.0f;
    p->cf_att_p = 1.0f; p->cf_att_i = 0.2f; p->cf_hdg_p = 1.5f;   /* hover with a 0.5 dps bias (docs) */
    p->cf_pos_w = 1.5f; p->cf_baro_w = 0.1f;
    p->out_tau = 0.25f;          /* EKF3's EK3_TAU_OUTPUT default; EKF2 uses 0.25 s for velocity too */
    p->gps_yaw_use = 1.0f;
    p->gps_yaw_noise = 0.014f;   /* 0.8 deg: a moving-base RTK pair 0.5 m apart (docs/sensors.md) */
    p->gps_yaw_gate = 5.0f;
}

/* g as the alignment divides by it: a nonsense parameter (<= 1 m/s^2) is not a near-zero divisor */
static float align_g(const pfc_est_params_t *p) { return p->g > 1.0f ? p->g : 1.0f; }

/* The output predictor's offsets decay toward the filter's state, first order over out_tau. */
static void out_decay(pfc_est_state_t *s, const pfc_est_params_t *p, float dt)
{
    float k = p->out_tau > dt ? dt / p->out_tau : 1.0f;
    if (!(k > 0.0f)) k = 1.0f;                            /* NaN or negative: no smoothing */
    for (int i = 0; i < 9; ++i) s->out_off[i] -= k * s->out_off[i];
}

static void out_reset(pfc_est_state_t *s)
{
    for (int i = 0; i < 9; ++i) s->out_off[i] = 0.0f;
}

/* ------------------------------------------------------------ quaternions */
void pfc_est_quat_to_dcm(const float q[4], float R[9])
{
    float w = q[0], x = q[1], y = q[2], z = q[3];
    R[0] = 1.0f - 2.0f * (y * y + z * z); R[1] = 2.0f * (x * y - w * z); R[2] = 2.0f * (x * z + w * y);
    R[3] = 2.0f * (x * y + w * z); R[4] = 1.0f - 2.0f * (x * x + z * z); R[5] = 2.0f * (y * z - w * x);
    R[6] = 2.0f * (x * z - w * y); R[7] = 2.0f * (y * z + w * x); R[8] = 1.0f - 2.0f * (x * x + y * y);
}

void pfc_est_quat_from_euler(float roll, float pitch, float yaw, float q[4])
{
    float sr, cr, sp, cp, sy, cy;
    pfc_sincosf(0.5f * roll, &sr, &cr);
    pfc_sincosf(0.5f * pitch, &sp, &cp);
    pfc_sincosf(0.5f * yaw, &sy, &cy);
    q[0] = cr * cp * cy + sr * sp * sy;
    q[1] = sr * cp * cy - cr * sp * sy;
    q[2] = cr * sp * cy + sr * cp * sy;
    q[3] = cr * cp * sy - sr * sp * cy;
}

static void quat_normalise(float q[4])
{
    float n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    float k = (n2 > 1e-12f) ? 1.0f / pfc_sqrtf(n2) : 0.0f;
    if (k == 0.0f) { q[0] = 1.0f; q[1] = q[2] = q[3] = 0.0f; return; }
    for (int i = 0; i < 4; ++i) q[i] *= k;
}

/* small-angle quaternion of a rotation vector, to second order in |a|^2 */
static void dquat(const float a[3], float d[4])
{
    float n2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    float c = 1.0f - 0.125f * n2;                      /* cos(|a|/2) */
    float s = 0.5f - n2 * (1.0f / 48.0f);              /* sin(|a|/2)/|a| */
    d[0] = c; d[1] = s * a[0]; d[2] = s * a[1]; d[3] = s * a[2];
}

void pfc_est_quat_integrate(float q[4], const float dtheta[3])
{
    float d[4], r[4];
    dquat(dtheta, d);
    r[0] = q[0] * d[0] - q[1] * d[1] - q[2] * d[2] - q[3] * d[3];
    r[1] = q[0] * d[1] + q[1] * d[0] + q[2] * d[3] - q[3] * d[2];
    r[2] = q[0] * d[2] - q[1] * d[3] + q[2] * d[0] + q[3] * d[1];
    r[3] = q[0] * d[3] + q[1] * d[2] - q[2] * d[1] + q[3] * d[0];
    for (int i = 0; i < 4; ++i) q[i] = r[i];
    quat_normalise(q);
}

void pfc_est_quat_rotate_earth(float q[4], const float dtheta[3])
{
    float d[4], r[4];
    dquat(dtheta, d);
    r[0] = d[0] * q[0] - d[1] * q[1] - d[2] * q[2] - d[3] * q[3];
    r[1] = d[0] * q[1] + d[1] * q[0] + d[2] * q[3] - d[3] * q[2];
    r[2] = d[0] * q[2] - d[1] * q[3] + d[2] * q[0] + d[3] * q[1];
    r[3] = d[0] * q[3] + d[1] * q[2] - d[2] * q[1] + d[3] * q[0];
    for (int i = 0; i < 4; ++i) q[i] = r[i];
    quat_normalise(q);
}

float pfc_est_heading_error(const float R[9], const float m_b[3], const pfc_est_params_t *p, float *bh)
{
    /* the body field in NED with the estimated attitude; its heading against the earth field's */
    float mn = R[0] * m_b[0] + R[1] * m_b[1] + R[2] * m_b[2];
    float me = R[3] * m_b[0] + R[4] * m_b[1] + R[5] * m_b[2];
    *bh = pfc_sqrtf(mn * mn + me * me);
    float psi_m = pfc_atan2f(me, mn);
    float decl = pfc_atan2f(p->mag_e, p->mag_n);
    return pfc_wrap_pi(decl - psi_m);
}

int pfc_est_gps_yaw_error(const pfc_est_state_t *s, const pfc_est_params_t *p, const float R[9], float *y, float h[2])
{
    /* the body x axis in NED is R's first column; its heading psi = atan2(x_E, x_N).  An
     * earth-frame error rotation dtheta turns psi by dtheta_D - (x_D/h^2)(x_N dtheta_N + x_E dtheta_E). */
    const float xn = R[0], xe = R[3], xd = R[6];
    const float h2 = xn * xn + xe * xe;
    if (!(h2 > 0.25f)) return 0;              /* x axis within 30 deg of vertical: no usable heading */
    /* the sample describes the heading gps_delay ago: carry it forward at the earth-frame
     * yaw rate (the delay buffer holds position and velocity only; over 80 ms the rate's
     * change is second order) */
    const float rd = R[6] * s->w_prev[0] + R[7] * s->w_prev[1] + R[8] * s->w_prev[2];
    const float delay = pfc_est_clampf(p->gps_delay, 0.0f, PFC_EST_MAX_DELAY);
    *y = pfc_wrap_pi(pfc_wrap_pi(s->gyaw + rd * delay) - pfc_atan2f(xe, xn));
    const float k = -xd / h2;
    h[0] = k * xn;
    h[1] = k * xe;
    return 1;
}

int pfc_est_gps_yaw_active(const pfc_est_state_t *s, const pfc_est_params_t *p)
{
    return p->gps_yaw_use >= 0.5f && s->age_gyaw < p->aid_tout;
}

float pfc_est_heading_age(const pfc_est_state_t *s, const pfc_est_params_t *p)
{
    return pfc_est_gps_yaw_active(s, p) ? s->age_gyaw : s->age_mag;
}

void pfc_est_heading_reset(pfc_est_state_t *s, float y, float var)
{
    float sy, cy, q[4];                     /* exact rotation about NED down: y may be large */
    pfc_sincosf(0.5f * y, &sy, &cy);
    for (int i = 0; i < 4; ++i) q[i] = s->q[i];
    s->q[0] = cy * q[0] - sy * q[3];
    s->q[1] = cy * q[1] - sy * q[2];
    s->q[2] = cy * q[2] + sy * q[1];
    s->q[3] = cy * q[3] + sy * q[0];
    /* velocity and position are NED: a heading change leaves them; the heading forgets its
     * correlations */
    for (int j = 0; j < PFC_EST_NX; ++j) { s->P[2 * PFC_EST_NX + j] = 0.0f; s->P[j * PFC_EST_NX + 2] = 0.0f; }
    s->P[2 * PFC_EST_NX + 2] = var;
    s->yaw_aligned = 1;
}

/* ---------------------------------------------------------- reset / align */
static void init_cov(pfc_est_state_t *s, const pfc_est_params_t *p, int yaw_known)
{
    for (int i = 0; i < PFC_EST_NX * PFC_EST_NX; ++i) s->P[i] = 0.0f;
    float d[5];
    d[0] = p->init_tilt; d[1] = p->init_vel; d[2] = p->init_pos; d[3] = p->init_gb; d[4] = p->init_ab;
    for (int b = 0; b < 5; ++b)
        for (int k = 0; k < 3; ++k) {
            int i = 3 * b + k;
            s->P[i * PFC_EST_NX + i] = d[b] * d[b];
        }
    /* a tilt from the accelerometer carries its horizontal bias (seen as gravity) on top */
    float tb = p->init_ab / align_g(p);
    s->P[0] += tb * tb;
    s->P[PFC_EST_NX + 1] += tb * tb;
    float yaw = yaw_known ? p->init_yaw : PFC_PI;
    s->P[2 * PFC_EST_NX + 2] = yaw * yaw;
}

void pfc_est_reset(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float *w = (float *)(void *)s;
    /* every field of the struct is a 32-bit word */
    for (uint32_t i = 0; i < sizeof(pfc_est_state_t) / 4u; ++i) w[i] = 0.0f;
    s->q[0] = 1.0f;
    s->good_q[0] = 1.0f;
    s->gps_rej_age = -1.0f;
    s->age_gyaw = 1e6f;                      /* no GNSS heading yet: the magnetometer's is fused */
    s->type_run = (p->type >= 0.5f) ? 1 : 0;
    init_cov(s, p, 1);
}

void pfc_est_align(pfc_est_state_t *s, const pfc_est_params_t *p, const float accel[3], const float *mag)
{
    out_reset(s);                                    /* a reset is not smoothed */
    float roll = pfc_atan2f(-accel[1], -accel[2]);
    float pitch = pfc_atan2f(accel[0], pfc_sqrtf(accel[1] * accel[1] + accel[2] * accel[2]));
    float yaw = 0.0f;
    pfc_est_quat_from_euler(roll, pitch, 0.0f, s->q);
    s->yaw_aligned = 0;
    if (mag != 0) {
        float R[9], bh;
        pfc_est_quat_to_dcm(s->q, R);
        yaw = pfc_est_heading_error(R, mag, p, &bh);
        pfc_est_quat_from_euler(roll, pitch, yaw, s->q);
        s->yaw_aligned = 1;
    }
    for (int i = 0; i < 3; ++i) {
        s->v[i] = 0.0f; s->p[i] = 0.0f; s->bg[i] = 0.0f; s->ba[i] = 0.0f;
        s->w_prev[i] = 0.0f; s->dvn_acc[i] = 0.0f;
        s->cf_c[i] = 0.0f; s->cf_ep[i] = 0.0f; s->cf_ev[i] = 0.0f; s->cf_alin[i] = 0.0f;
        s->cf_wc_prev[i] = 0.0f;
    }
    s->fn_prev[0] = 0.0f; s->fn_prev[1] = 0.0f; s->fn_prev[2] = -p->g;
    s->cf_eb = 0.0f; s->cf_ehdg = 0.0f;
    s->dt_acc = 0.0f; s->n_acc = 0;
    s->hist_head = 0; s->hist_count = 0;
    for (int i = 0; i < 6; ++i) s->corr[i] = 0.0f;
    init_cov(s, p, s->yaw_aligned);
    /* The tilt read from the accelerometer is off by its horizontal bias seen as gravity:
     * g (dtheta x e_z)_h = -(R ba)_h, i.e. dtheta_N = (R ba)_E / g, dtheta_E = -(R ba)_N / g.
     * Said in P (cov(dtheta, ba) = M init_ab^2 / g), the GPS that later measures
     * g dtheta + ba in hover splits it between tilt and bias correctly. */
    {
        float R[9];
        pfc_est_quat_to_dcm(s->q, R);
        float c = p->init_ab * p->init_ab / align_g(p);
        for (int j = 0; j < 3; ++j) {
            float a = R[3 + j] * c, b = -R[j] * c;
            s->P[0 * PFC_EST_NX + PFC_EST_IBA + j] = s->P[(PFC_EST_IBA + j) * PFC_EST_NX + 0] = a;
            s->P[1 * PFC_EST_NX + PFC_EST_IBA + j] = s->P[(PFC_EST_IBA + j) * PFC_EST_NX + 1] = b;
        }
    }
    s->initialised = 1;
}

/* One-off yaw reset when the first magnetometer sample arrives after a yaw-less alignment. */
static void yaw_reset(pfc_est_state_t *s, const pfc_est_params_t *p, const float mag[3])
{
    out_reset(s);                                    /* a reset is not smoothed */
    float R[9], bh;
    pfc_est_quat_to_dcm(s->q, R);
    float y = pfc_est_heading_error(R, mag, p, &bh);
    pfc_est_heading_reset(s, y, p->init_yaw * p->init_yaw);
}

/* First GPS fix: position and velocity are reset to it, as PX4's EKF2 does, because the
 * vehicle may start anywhere in the local frame (hovering at a scenario's start point,
 * metres beyond any innovation gate). The fix is projected to now over its delay at its
 * own velocity, and the jump is booked as a correction so the delay buffer stays coherent. */
static void gps_reset(pfc_est_state_t *s, const pfc_est_params_t *p, float delay)
{
    out_reset(s);                                    /* a reset is not smoothed */
    float sp = s->gps_eph > p->gps_p_noise ? s->gps_eph : p->gps_p_noise;
    float sz = s->gps_epv > p->gps_p_noise ? s->gps_epv : p->gps_p_noise;
    for (int i = 0; i < 3; ++i) {
        float dp = s->gps_pos[i] + s->gps_vel[i] * delay - s->p[i];
        float dv = s->gps_vel[i] - s->v[i];
        s->p[i] += dp; s->corr[i] += dp;
        s->v[i] += dv; s->corr[3 + i] += dv;
        s->cf_ep[i] = 0.0f; s->cf_ev[i] = 0.0f;
    }
    for (int b = PFC_EST_IV; b < PFC_EST_IP + 3; ++b)
        for (int j = 0; j < PFC_EST_NX; ++j) { s->P[b * PFC_EST_NX + j] = 0.0f; s->P[j * PFC_EST_NX + b] = 0.0f; }
    for (int i = 0; i < 3; ++i) {
        float v = p->gps_v_noise;
        s->P[(PFC_EST_IV + i) * PFC_EST_NX + PFC_EST_IV + i] = v * v;
        float q = i < 2 ? sp : sz;
        s->P[(PFC_EST_IP + i) * PFC_EST_NX + PFC_EST_IP + i] = q * q;
    }
    s->gps_init = 1;
}

/* ---------------------------------------------------------- delay buffer */
void pfc_est_hist_push(pfc_est_state_t *s, uint32_t t_us)
{
    pfc_est_hist_t *h = &s->hist[s->hist_head];
    h->t_us = t_us;
    for (int i = 0; i < 3; ++i) {
        h->pv[i] = s->p[i] - s->corr[i];
        h->pv[3 + i] = s->v[i] - s->corr[3 + i];
    }
    s->hist_head = (s->hist_head + 1 == PFC_EST_HIST_LEN) ? 0 : s->hist_head + 1;
    if (s->hist_count < PFC_EST_HIST_LEN) s->hist_count++;
}

/* p, v at time t_us, as the current estimate sees it: the buffered value plus every
 * correction applied since (= the current state back-propagated along the nominal's own
 * past velocity).  Linear interpolation between the two entries around t_us; the current
 * state is the newest entry.  Returns 0 if t_us is older than the buffer (oldest used). */
int pfc_est_hist_lookup(const pfc_est_state_t *s, uint32_t t_us, uint32_t now_us, float pv[6])
{
    int32_t age = (int32_t)(now_us - t_us);
    float cur[6];
    for (int i = 0; i < 3; ++i) { cur[i] = s->p[i] - s->corr[i]; cur[3 + i] = s->v[i] - s->corr[3 + i]; }
    const float *nv = cur;          /* the newer neighbour and its age */
    int32_t na = 0;
    if (age > 0) {
        int k = s->hist_head;
        for (int n = 0; n < s->hist_count; ++n) {
            k = (k == 0) ? PFC_EST_HIST_LEN - 1 : k - 1;
            const pfc_est_hist_t *h = &s->hist[k];
            int32_t a = (int32_t)(now_us - h->t_us);
            if (a >= age) {
                float span = (float)(a - na);
                float w = (span > 0.0f) ? (float)(age - na) / span : 0.0f;
                for (int i = 0; i < 6; ++i) pv[i] = nv[i] + w * (h->pv[i] - nv[i]) + s->corr[i];
                return 1;
            }
            nv = h->pv; na = a;
        }
        for (int i = 0; i < 6; ++i) pv[i] = nv[i] + s->corr[i];   /* older than the buffer */
        return 0;
    }
    for (int i = 0; i < 6; ++i) pv[i] = cur[i] + s->corr[i];
    return 1;
}

/* ---------------------------------------------------------- baro offset */
float pfc_est_baro_height(pfc_est_state_t *s, const pfc_est_params_t *p, float baro, int track)
{
    float h_est = -s->p[2];
    if (!s->baro_off_init) {
        s->baro_off = baro - h_est;
        s->baro_off_init = 1;
    } else if (track && p->baro_tau > 0.0f) {
        float a = pfc_est_clampf(s->baro_age / p->baro_tau, 0.0f, 1.0f);
        s->baro_off += a * ((baro - h_est) - s->baro_off);
    }
    s->baro_age = 0.0f;
    return baro - s->baro_off;
}

/* ---------------------------------------------------------- GPS bookkeeping */
/* Test ratios, GPS_GLITCH, aiding ages and the rejection timer after a GPS sample:
 * trv velocity, trh horizontal position, trz vertical position (> 1 rejected). */
void pfc_est_gps_result(pfc_est_state_t *s, float trv, float trh, float trz)
{
    int vel_ok = trv <= 1.0f, hor_ok = trh <= 1.0f, ver_ok = trz <= 1.0f;
    s->tr_vel = trv;
    s->tr_pos = trh;
    s->tr_gpsz = trz;
    s->sticky &= ~PFC_EST_GPS_GLITCH;
    if (!(vel_ok && hor_ok && ver_ok)) s->sticky |= PFC_EST_GPS_GLITCH;
    if (vel_ok) s->age_gps_vel = 0.0f;
    if (ver_ok) { s->age_hgt = 0.0f; s->age_gpsz = 0.0f; }
    if (hor_ok) {
        s->age_gps_pos = 0.0f;
        s->gps_rej_age = -1.0f;
    } else if (s->gps_rej_age < 0.0f) {
        s->gps_rej_age = 0.0f;
    }
    s->gps_pending = 0;
}

/* ---------------------------------------------------------- the tick */
static int vec_finite(const float *x, int n, float lim)
{
    int ok = 1;
    for (int i = 0; i < n; ++i) ok &= pfc_est_finite(x[i]) && pfc_fabsf(x[i]) <= lim;
    return ok;
}

static int state_finite(const pfc_est_state_t *s)
{
    float sum = 0.0f;
    for (int i = 0; i < 4; ++i) sum += s->q[i];
    for (int i = 0; i < 3; ++i) sum += s->v[i] + s->p[i] + s->bg[i] + s->ba[i];
    return pfc_est_finite(sum);
}

/* numerical failure: keep flying on the last finite pose, re-initialise the rest */
static void recover(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    out_reset(s);                                    /* a reset is not smoothed */
    for (int i = 0; i < 4; ++i) s->q[i] = s->good_q[i];
    for (int i = 0; i < 3; ++i) {
        s->p[i] = s->good_p[i]; s->v[i] = 0.0f; s->bg[i] = 0.0f; s->ba[i] = 0.0f;
        s->w_prev[i] = 0.0f; s->dvn_acc[i] = 0.0f; s->cf_c[i] = 0.0f;
        s->cf_ep[i] = s->cf_ev[i] = s->cf_alin[i] = s->cf_wc_prev[i] = 0.0f;
    }
    s->fn_prev[0] = 0.0f; s->fn_prev[1] = 0.0f; s->fn_prev[2] = -p->g;
    s->dt_acc = 0.0f; s->n_acc = 0;
    init_cov(s, p, 1);
    s->latched |= PFC_EST_DIVERGED | PFC_EST_NUMERIC;
}

/* The filters share the nominal state (q, v, p, bg, ba): a switch keeps it.  To the CF
 * the held innovations start at zero; to the EKF a fresh covariance. */
static void type_switch(pfc_est_state_t *s, const pfc_est_params_t *p, int type)
{
    /* the new filter starts from what was flown: the output predictor's offset goes into the state */
    for (int i = 0; i < 3; ++i) {
        s->p[i] += s->out_off[i]; s->corr[i] += s->out_off[i];
        s->v[i] += s->out_off[3 + i]; s->corr[3 + i] += s->out_off[3 + i];
    }
    pfc_est_quat_rotate_earth(s->q, &s->out_off[6]);
    out_reset(s);
    if (type == 1) {
        float R[9];
        pfc_est_quat_to_dcm(s->q, R);
        for (int i = 0; i < 3; ++i) {
            s->cf_c[i] = -(R[3 * i] * s->ba[0] + R[3 * i + 1] * s->ba[1] + R[3 * i + 2] * s->ba[2]);
            s->cf_ep[i] = s->cf_ev[i] = 0.0f;
            s->cf_wc_prev[i] = s->w_prev[i];
        }
        s->cf_eb = 0.0f; s->cf_ehdg = 0.0f;
    } else {
        init_cov(s, p, s->yaw_aligned);
        s->dt_acc = 0.0f; s->n_acc = 0;
        for (int i = 0; i < 3; ++i) s->dvn_acc[i] = 0.0f;
        s->mag_pending = s->baro_pending = s->gps_pos_pending = 0;
    }
    s->type_run = type;
}

static void outputs(pfc_est_state_t *s, const pfc_est_params_t *p, pfc_est_output_t *out, uint32_t tick_flags)
{
    int cf = s->type_run == 1;
    for (int i = 0; i < 3; ++i) {
        out->pos[i] = s->p[i] + s->out_off[i];
        out->vel[i] = s->v[i] + s->out_off[3 + i];
        out->omega[i] = s->gyro_last[i] - s->bg[i];
        out->gyro_bias[i] = s->bg[i];
    }
    for (int i = 0; i < 4; ++i) out->quat[i] = s->q[i];
    if (!cf) pfc_est_quat_rotate_earth(out->quat, &s->out_off[6]);
    for (int i = 0; i < 3; ++i) out->accel_bias[i] = s->ba[i];
    if (cf) {
        /* no covariance: nominal 1-sigma figures that grow with the age of the aiding (docs) */
        float sp = p->gps_p_noise + 0.05f * s->age_gps_pos * s->age_gps_pos;
        float sz = 1.5f * p->gps_p_noise + 0.05f * s->age_hgt * s->age_hgt;
        float sv = p->gps_v_noise + 0.1f * s->age_gps_vel;
        float sy = 0.02f + 0.001f * pfc_est_heading_age(s, p);
        for (int i = 0; i < 3; ++i) {
            out->var_pos[i] = (i < 2) ? sp * sp : sz * sz;
            out->var_vel[i] = sv * sv;
            out->var_att[i] = (i < 2) ? 1e-4f : sy * sy;
        }
    } else {
        for (int i = 0; i < 3; ++i) {
            out->var_att[i] = s->P[(PFC_EST_ITH + i) * (PFC_EST_NX + 1)];
            out->var_vel[i] = s->P[(PFC_EST_IV + i) * (PFC_EST_NX + 1)];
            out->var_pos[i] = s->P[(PFC_EST_IP + i) * (PFC_EST_NX + 1)];
        }
    }
    out->test_ratio_vel = s->tr_vel;
    out->test_ratio_pos = s->tr_pos;
    out->test_ratio_hgt = s->tr_gpsz > s->tr_baro ? s->tr_gpsz : s->tr_baro;
    out->test_ratio_mag = s->tr_mag;

    uint32_t st = s->latched | s->sticky | tick_flags;
    if (cf) st |= PFC_EST_CF_ACTIVE;
    if (pfc_est_gps_yaw_active(s, p)) st |= PFC_EST_GPS_YAW;
    if (s->initialised) {
        const float a2 = PFC_EST_ATT_STD_OK * PFC_EST_ATT_STD_OK;
        const float v2 = PFC_EST_VEL_STD_OK * PFC_EST_VEL_STD_OK;
        const float p2 = PFC_EST_POS_STD_OK * PFC_EST_POS_STD_OK;
        if (s->yaw_aligned) st |= PFC_EST_ALIGNED;
        if (out->var_att[0] < a2 && out->var_att[1] < a2 && out->var_att[2] < a2 && s->yaw_aligned)
            st |= PFC_EST_ATTITUDE;
        if (out->var_vel[0] < v2 && out->var_vel[1] < v2) st |= PFC_EST_VELOCITY_HORIZ;
        if (out->var_vel[2] < v2) st |= PFC_EST_VELOCITY_VERT;
        if (out->var_pos[0] < p2 && out->var_pos[1] < p2) {
            st |= PFC_EST_POS_HORIZ_REL;
            if (s->age_gps_pos < p->aid_tout) st |= PFC_EST_POS_HORIZ_ABS;
        }
        if (out->var_pos[2] < p2 && s->age_hgt < p->aid_tout) st |= PFC_EST_POS_VERT_ABS;
    }
    out->status = st;
}

uint32_t pfc_est_step(pfc_est_state_t *s, const pfc_est_params_t *p, uint64_t time_usec,
                      const pfc_sens_t *in, pfc_est_output_t *out)
{
    uint32_t flags = 0;
    uint32_t now = (uint32_t)time_usec;
    uint32_t upd = in->updated;
    int type = (p->type >= 0.5f) ? 1 : 0;
    s->job = PFC_EST_JOB_NONE;

    /* 1. inputs: a non-finite or implausible field is rejected, never stored */
    int imu = (upd & PFC_SENS_IMU) != 0;
    if (imu) {
        int g_ok = vec_finite(in->gyro, 3, 40.0f);       /* rad/s: beyond a 2000 dps range */
        int a_ok = vec_finite(in->accel, 3, 200.0f);     /* m/s^2: beyond a 16 g range */
        if (!a_ok) flags |= PFC_EST_ACCEL_ERROR;
        if (g_ok && a_ok) {
            for (int i = 0; i < 3; ++i) { s->gyro_last[i] = in->gyro[i]; s->accel_last[i] = in->accel[i]; }
        } else {
            flags |= PFC_EST_BAD_INPUT;
            if (!s->initialised) imu = 0;                /* nothing held yet to fly on */
        }
    }
    int mag_ok = 0;
    if (upd & PFC_SENS_MAG) {
        mag_ok = vec_finite(in->mag, 3, 10.0f);
        float n2 = in->mag[0] * in->mag[0] + in->mag[1] * in->mag[1] + in->mag[2] * in->mag[2];
        mag_ok = mag_ok && n2 > 1e-4f;
        if (!mag_ok) flags |= PFC_EST_BAD_INPUT;
    }

    /* 2. alignment on the first valid IMU sample (tilt from accel, yaw from mag if present) */
    if (!s->initialised) {
        if (!imu) { outputs(s, p, out, flags); return out->status; }
        pfc_est_align(s, p, s->accel_last, mag_ok ? in->mag : 0);
        if (mag_ok) mag_ok = 0;                           /* that sample is spent */
        s->type_run = type;
        s->t_last_us = now; s->have_time = 1;
        float R[9];
        pfc_est_quat_to_dcm(s->q, R);
        for (int i = 0; i < 3; ++i) {
            s->w_prev[i] = s->cf_wc_prev[i] = s->gyro_last[i];
            s->fn_prev[i] = R[3 * i] * s->accel_last[0] + R[3 * i + 1] * s->accel_last[1]
                          + R[3 * i + 2] * s->accel_last[2];
        }
        imu = 0;                                          /* the state is this sample's time */
        s->n_ticks = 0;
        pfc_est_hist_push(s, now);
    } else if (mag_ok && !s->yaw_aligned) {
        yaw_reset(s, p, in->mag);
        mag_ok = 0;
    }

    /* 3. measurements into their pending slots (one heavy job per tick, newest wins) */
    if (mag_ok && !pfc_est_gps_yaw_active(s, p)) {   /* a GNSS heading in use replaces the mag's */
        for (int i = 0; i < 3; ++i) s->mag[i] = in->mag[i];
        s->mag_new = 1;
    }
    if ((upd & PFC_SENS_GPS_YAW) && p->gps_yaw_use >= 0.5f && s->initialised) {
        if (pfc_est_finite(in->gps_yaw) && pfc_fabsf(in->gps_yaw) <= 2.0f * PFC_PI) {
            s->gyaw = pfc_wrap_pi(in->gps_yaw);
            s->gyaw_new = 1;
        } else {
            flags |= PFC_EST_BAD_INPUT;
        }
    }
    if (upd & PFC_SENS_BARO) {
        if (pfc_est_finite(in->baro_alt) && pfc_fabsf(in->baro_alt) < 1e5f) {
            s->baro = in->baro_alt;
            s->baro_new = 1;
        } else {
            flags |= PFC_EST_BAD_INPUT;
        }
    }
    if (upd & PFC_SENS_GPS) {
        if (vec_finite(in->gps_pos, 3, 1e6f) && vec_finite(in->gps_vel, 3, 1e3f)) {
            for (int i = 0; i < 3; ++i) { s->gps_pos[i] = in->gps_pos[i]; s->gps_vel[i] = in->gps_vel[i]; }
            float eph = in->gps_eph, epv = in->gps_epv;
            if (!(pfc_est_finite(eph) && eph >= 0.0f)) { eph = 0.0f; flags |= PFC_EST_BAD_INPUT; }
            if (!(pfc_est_finite(epv) && epv >= 0.0f)) { epv = 0.0f; flags |= PFC_EST_BAD_INPUT; }
            s->gps_eph = eph; s->gps_epv = epv;
            float delay = pfc_est_clampf(p->gps_delay, 0.0f, PFC_EST_MAX_DELAY);
            s->gps_t_us = now - (uint32_t)(delay * 1e6f + 0.5f);
            if (s->gps_init) s->gps_pending = 1;
            else gps_reset(s, p, delay);                  /* that sample is spent */
        } else {
            flags |= PFC_EST_BAD_INPUT;
        }
    }

    if (type != s->type_run) type_switch(s, p, type);

    /* 4. the filter, on IMU ticks */
    if (imu) {
        float dt = p->dt;
        if (s->have_time) {
            float d = (float)(uint32_t)(now - s->t_last_us) * 1e-6f;
            if (d > 0.0f && d <= 0.05f) dt = d;
        }
        s->t_last_us = now; s->have_time = 1;
        s->age_gps_pos += dt; s->age_gps_vel += dt; s->age_hgt += dt; s->age_mag += dt;
        s->age_gpsz += dt; s->age_gyaw += dt;
        s->baro_age += dt;
        if (s->gps_rej_age >= 0.0f) s->gps_rej_age += dt;
        out_decay(s, p, dt);
        if (type == 0) pfc_est_ekf_tick(s, p, s->gyro_last, s->accel_last, dt, now);
        else pfc_est_cf_tick(s, p, s->gyro_last, s->accel_last, dt, now);
        if (p->gps_tout > 0.0f && s->gps_rej_age > p->gps_tout)
            s->latched |= PFC_EST_DIVERGED | PFC_EST_GPS_TIMEOUT;
        s->n_ticks++;
        if (s->n_ticks % PFC_EST_HIST_DIV == 0) pfc_est_hist_push(s, now);
        if (s->age_gps_pos > 1e6f) s->age_gps_pos = 1e6f;
        if (s->age_gps_vel > 1e6f) s->age_gps_vel = 1e6f;
        if (s->age_hgt > 1e6f) s->age_hgt = 1e6f;
        if (s->age_mag > 1e6f) s->age_mag = 1e6f;
        if (s->age_gpsz > 1e6f) s->age_gpsz = 1e6f;
        if (s->age_gyaw > 1e6f) s->age_gyaw = 1e6f;
    }

    /* 5. health: a non-finite state never reaches the output */
    if (!state_finite(s) || s->p_bad) recover(s, p);
    s->p_bad = 0;
    for (int i = 0; i < 3; ++i) s->good_p[i] = s->p[i];
    for (int i = 0; i < 4; ++i) s->good_q[i] = s->q[i];
    outputs(s, p, out, flags);
    return out->status;
}
