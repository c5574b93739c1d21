/*
 * est_cf.c -- the complementary filter (pfc_est_params_t.type == 1): far cheaper
 * than the EKF, no covariance.
 *
 * Attitude: Mahony's explicit complementary filter on SO(3), body-frame error
 *   e = d_meas x d_est (down direction), plus the heading error about the NED down
 *   axis rotated into the body; omega_c = gyro - bg + kP e_tilt + kH e_hdg,
 *   dbg/dt = -kI (e_tilt + e_hdg).  While GPS aids the position loop the
 *   accelerometer is compensated with the loop's kinematic acceleration
 *   a = R f + g e_z + u (u = the loop's acceleration correction), so the tilt
 *   correction is driven by u (a velocity-aided AHRS, docs/estimator.md); unaided
 *   it is the plain gravity direction.
 * Position/velocity, per NED axis, a third-order complementary filter on the held
 *   GPS innovations (position e_p, velocity e_v, against the same delay buffer as
 *   the EKF), all poles at -w (w = cf_pos_w):
 *     p' = v + w e_p,  v' = R f + g e_z + c + (w^2/2) e_p + 2 w e_v,
 *     c' = (w^3/2) e_p + (w^2/2) e_v,
 *   and on z a baro loop (3 wb, 3 wb^2, wb^3) on the held baro innovation.
 */
#include "pfc_est.h"

static float gate2(float gate)
{
    float g = gate < 0.5f ? 0.5f : gate;
    return g * g;
}

static void cf_gps(pfc_est_state_t *s, const pfc_est_params_t *p, uint32_t now_us)
{
    float pv[6];
    (void)pfc_est_hist_lookup(s, s->gps_t_us, now_us, pv);
    float sh = p->gps_p_noise > s->gps_eph ? p->gps_p_noise : s->gps_eph;
    float sv = p->gps_p_noise > s->gps_epv ? p->gps_p_noise : s->gps_epv;
    /* prior spread of the CF: the nominal figures of the outputs (est_common.c) */
    float cp = p->gps_p_noise + 0.05f * s->age_gps_pos * s->age_gps_pos;
    float cv = p->gps_v_noise + 0.1f * s->age_gps_vel;
    float gp2 = gate2(p->gps_p_gate), gv2 = gate2(p->gps_v_gate);
    float trp = 0.0f, trv = 0.0f, trz = 0.0f, ep[3], ev[3];
    for (int i = 0; i < 3; ++i) {
        float r = (i < 2) ? sh : sv;
        ep[i] = s->gps_pos[i] - pv[i];
        ev[i] = s->gps_vel[i] - pv[3 + i];
        float a = ep[i] * ep[i] / (gp2 * (r * r + cp * cp));
        float b = ev[i] * ev[i] / (gv2 * (p->gps_v_noise * p->gps_v_noise + cv * cv));
        if (i < 2) trp = a > trp ? a : trp; else trz = a;
        trv = b > trv ? b : trv;
    }
    if (!pfc_est_finite(trp)) trp = 1e30f;
    if (!pfc_est_finite(trz)) trz = 1e30f;
    if (!pfc_est_finite(trv)) trv = 1e30f;
    int hor_ok = trp <= 1.0f, ver_ok = trz <= 1.0f, vel_ok = trv <= 1.0f;
    for (int i = 0; i < 3; ++i) {
        s->cf_ep[i] = ((i < 2) ? hor_ok : ver_ok) ? ep[i] : 0.0f;
        s->cf_ev[i] = vel_ok ? ev[i] : 0.0f;
    }
    pfc_est_gps_result(s, trv, trp, trz);
}

static void cf_mag(pfc_est_state_t *s, const pfc_est_params_t *p, const float R[9])
{
    float bh;
    s->mag_new = 0;
    float y = pfc_est_heading_error(R, s->mag, p, &bh);
    float bh_e = pfc_sqrtf(p->mag_n * p->mag_n + p->mag_e * p->mag_e);
    float bn = pfc_sqrtf(s->mag[0] * s->mag[0] + s->mag[1] * s->mag[1] + s->mag[2] * s->mag[2]);
    if (bh_e < 1e-4f || bh < 0.1f * bn) {
        s->sticky |= PFC_EST_MAG_REJECT;
        s->cf_ehdg = 0.0f;
        return;
    }
    float sig = p->mag_noise / bh_e, sy = 0.02f + 0.001f * s->age_mag;
    float tr = y * y / (gate2(p->mag_gate) * (sig * sig + sy * sy));
    s->tr_mag = tr;
    if (!(tr <= 1.0f)) {
        s->sticky |= PFC_EST_MAG_REJECT;
        s->cf_ehdg = 0.0f;
        return;
    }
    s->sticky &= ~PFC_EST_MAG_REJECT;
    s->cf_ehdg = y;
    s->age_mag = 0.0f;
}

/* GNSS heading: the same held heading error as the mag's; a first sample (or one after
 * the GNSS heading was lost) that fails the gate resets the heading, as in the EKF. */
static void cf_gps_yaw(pfc_est_state_t *s, const pfc_est_params_t *p, const float R[9])
{
    float y, h[2];
    s->gyaw_new = 0;
    if (!pfc_est_gps_yaw_error(s, p, R, &y, h)) return;
    const int active = pfc_est_gps_yaw_active(s, p);
    float sig = p->gps_yaw_noise, sy = 0.02f + 0.001f * pfc_est_heading_age(s, p);   /* the spread reported */
    float tr = y * y / (gate2(p->gps_yaw_gate) * (sig * sig + sy * sy));
    if (!(tr <= 1.0f)) {
        if (active) {
            s->tr_mag = tr;
            s->sticky |= PFC_EST_GPS_YAW_REJECT;
            s->cf_ehdg = 0.0f;
            return;
        }
        pfc_est_heading_reset(s, y, sig * sig);
        y = 0.0f;
        tr = 0.0f;
    }
    s->tr_mag = tr;
    s->sticky &= ~(PFC_EST_GPS_YAW_REJECT | PFC_EST_MAG_REJECT);
    s->cf_ehdg = y;
    s->age_gyaw = 0.0f;
}

static void cf_baro(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    s->baro_new = 0;
    float hb = pfc_est_baro_height(s, p, s->baro, s->age_gpsz < p->aid_tout);
    float e = -hb - s->p[2];                 /* measured minus estimated p_z (down) */
    float sz = 1.5f * p->gps_p_noise + 0.05f * s->age_hgt * s->age_hgt;
    float tr = e * e / (gate2(p->baro_gate) * (p->baro_noise * p->baro_noise + sz * sz));
    s->tr_baro = tr;
    if (!(tr <= 1.0f)) {
        s->sticky |= PFC_EST_HGT_REJECT;
        s->cf_eb = 0.0f;
        return;
    }
    s->sticky &= ~PFC_EST_HGT_REJECT;
    if (p->baro_fuse < 0.5f && s->age_gpsz < p->aid_tout) { s->cf_eb = 0.0f; return; }
    s->cf_eb = e;
    s->age_hgt = 0.0f;
}

void pfc_est_cf_tick(pfc_est_state_t *s, const pfc_est_params_t *p, const float gyro[3],
                     const float accel[3], float dt, uint32_t now_us)
{
    float R[9], w[3], fc[3], e[3], dth[3], fn[3];
    pfc_est_quat_to_dcm(s->q, R);
    /* held innovations expire: the loops coast on the IMU without them */
    int aided = s->age_gps_pos < 0.3f || s->age_gps_vel < 0.3f;
    if (s->age_gps_pos >= 0.3f) for (int i = 0; i < 3; ++i) s->cf_ep[i] = 0.0f;
    if (s->age_gps_vel >= 0.3f) for (int i = 0; i < 3; ++i) s->cf_ev[i] = 0.0f;
    if (s->baro_age >= 0.2f) s->cf_eb = 0.0f;
    if (pfc_est_heading_age(s, p) >= 0.2f) s->cf_ehdg = 0.0f;

    const float wp = p->cf_pos_w, wb = p->cf_baro_w;
    const float k1 = wp, kv = 2.0f * wp, k2 = 0.5f * wp * wp, kcv = 0.5f * wp * wp, k3 = 0.5f * wp * wp * wp;
    const float b1 = 3.0f * wb, b2 = 3.0f * wb * wb, b3 = wb * wb * wb;
    float u[3];                               /* the loops' NED acceleration correction */
    for (int i = 0; i < 3; ++i) u[i] = s->cf_c[i] + k2 * s->cf_ep[i] + kv * s->cf_ev[i];
    u[2] += b2 * s->cf_eb;

    /* ---- attitude */
    for (int i = 0; i < 3; ++i) {
        s->cf_alin[i] = aided ? s->fn_prev[i] + u[i] + (i == 2 ? p->g : 0.0f) : 0.0f;
        w[i] = gyro[i] - s->bg[i];
    }
    for (int i = 0; i < 3; ++i)
        fc[i] = accel[i] - (R[i] * s->cf_alin[0] + R[3 + i] * s->cf_alin[1] + R[6 + i] * s->cf_alin[2]);
    float n2 = fc[0] * fc[0] + fc[1] * fc[1] + fc[2] * fc[2];
    float g = p->g;
    const float *dp = &R[6];                  /* R^T e_z: the estimated down direction in body */
    e[0] = e[1] = e[2] = 0.0f;
    if (n2 > 0.25f * g * g && n2 < 2.25f * g * g) {
        float k = -1.0f / pfc_sqrtf(n2);      /* measured down = -fc/|fc| */
        float m0 = k * fc[0], m1 = k * fc[1], m2 = k * fc[2];
        e[0] = m1 * dp[2] - m2 * dp[1];
        e[1] = m2 * dp[0] - m0 * dp[2];
        e[2] = m0 * dp[1] - m1 * dp[0];
    }
    float wc[3];
    for (int i = 0; i < 3; ++i) {
        float eh = s->cf_ehdg * dp[i];
        wc[i] = w[i] + p->cf_att_p * e[i] + p->cf_hdg_p * eh;
        s->bg[i] = pfc_est_clampf(s->bg[i] - p->cf_att_i * (e[i] + eh) * dt, -p->gb_lim, p->gb_lim);
        dth[i] = 0.5f * (wc[i] + s->cf_wc_prev[i]) * dt;
        s->cf_wc_prev[i] = wc[i];
    }
    pfc_est_quat_integrate(s->q, dth);

    /* ---- position / velocity */
    pfc_est_quat_to_dcm(s->q, R);
    for (int i = 0; i < 3; ++i)
        fn[i] = R[3 * i] * accel[0] + R[3 * i + 1] * accel[1] + R[3 * i + 2] * accel[2];
    for (int i = 0; i < 3; ++i) {
        float cp = k1 * s->cf_ep[i], cv = k2 * s->cf_ep[i] + kv * s->cf_ev[i];
        float cc = k3 * s->cf_ep[i] + kcv * s->cf_ev[i];
        if (i == 2) { cp += b1 * s->cf_eb; cv += b2 * s->cf_eb; cc += b3 * s->cf_eb; }
        float v0 = s->v[i];
        float v1 = v0 + 0.5f * (fn[i] + s->fn_prev[i]) * dt + (s->cf_c[i] + cv) * dt + (i == 2 ? g * dt : 0.0f);
        s->v[i] = v1;
        s->p[i] += 0.5f * (v0 + v1) * dt + cp * dt;
        s->corr[i] += cp * dt;
        s->corr[3 + i] += cv * dt;
        s->cf_c[i] = pfc_est_clampf(s->cf_c[i] + cc * dt, -p->ab_lim, p->ab_lim);
        s->fn_prev[i] = fn[i];
        s->w_prev[i] = wc[i];
    }
    for (int i = 0; i < 3; ++i)               /* the body-frame accel bias it amounts to (outputs) */
        s->ba[i] = -(R[i] * s->cf_c[0] + R[3 + i] * s->cf_c[1] + R[6 + i] * s->cf_c[2]);

    /* ---- new measurements against the state of their tick: held from the next tick on */
    if (s->gps_pending) { cf_gps(s, p, now_us); s->job = PFC_EST_JOB_GPS; }
    if (s->gyaw_new) { cf_gps_yaw(s, p, R); s->job = PFC_EST_JOB_GPS_YAW; s->mag_new = 0; }
    if (s->mag_new) { cf_mag(s, p, R); s->job = PFC_EST_JOB_MAG; }
    if (s->baro_new) { cf_baro(s, p); s->job = PFC_EST_JOB_BARO; }
}
