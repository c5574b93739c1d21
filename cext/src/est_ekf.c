/*
 * est_ekf.c -- the 15-state error-state EKF (pfc_est_params_t.type == 0).
 *
 * Error state dx = [dtheta (rotation of the estimate in the NED frame: true R =
 * Exp(dtheta) R_est), dv, dp, dbg, dba].  The nominal state is propagated every
 * IMU tick (trapezoidal rate and specific force); the covariance every pred_div
 * ticks with the accumulated NED delta velocity, through the block structure of
 * the transition matrix (no dense product).  Measurements are fused as sequential
 * scalar updates (no inversion) after a gate on the prior innovation variance;
 * the accumulated correction is injected into the nominal state once per
 * measurement.  One heavy job (covariance prediction, GPS, heading from the mag or
 * the GNSS, baro) per tick.
 * docs/estimator.md has the equations, the operation counts and the reasons.
 */
#include "pfc_est.h"

#define NX PFC_EST_NX
#define IX(i, j) ((i) * NX + (j))

void pfc_est_ekf_propagate(pfc_est_state_t *s, const pfc_est_params_t *p, const float gyro[3],
                           const float accel[3], float dt)
{
    float w[3], f[3], dth[3], R[9], fn[3], dvn[3];
    for (int i = 0; i < 3; ++i) {
        w[i] = gyro[i] - s->bg[i];
        f[i] = accel[i] - s->ba[i];
        dth[i] = 0.5f * (w[i] + s->w_prev[i]) * dt;
    }
    pfc_est_quat_integrate(s->q, dth);
    pfc_est_quat_to_dcm(s->q, R);
    for (int i = 0; i < 3; ++i) {
        fn[i] = R[3 * i] * f[0] + R[3 * i + 1] * f[1] + R[3 * i + 2] * f[2];
        dvn[i] = 0.5f * (fn[i] + s->fn_prev[i]) * dt;
    }
    for (int i = 0; i < 3; ++i) {
        float v0 = s->v[i];
        float v1 = v0 + dvn[i] + (i == 2 ? p->g * dt : 0.0f);
        s->v[i] = v1;
        s->p[i] += 0.5f * (v0 + v1) * dt;
        s->w_prev[i] = w[i];
        s->fn_prev[i] = fn[i];
        s->dvn_acc[i] += dvn[i];
    }
    s->dt_acc += dt;
    s->n_acc++;
}

/* P <- Phi P Phi^T + Q over the accumulated interval T, with
 *   Phi = I except  th<-bg: -R T,  v<-th: -[dV]x,  v<-ba: -R T,  p<-v: T I
 * (dV = sum of the NED specific-force increments, R = current attitude).
 * Row pass M = Phi P, then column pass M Phi^T; both read the old blocks before
 * overwriting them (p from v, v from th, th from bg).  ~810 multiply-adds. */
void pfc_est_ekf_predict_cov(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float *P = s->P;
    float T = s->dt_acc;
    float R[9], A[9];
    pfc_est_quat_to_dcm(s->q, R);
    for (int i = 0; i < 9; ++i) A[i] = -R[i] * T;
    const float d0 = s->dvn_acc[0], d1 = s->dvn_acc[1], d2 = s->dvn_acc[2];

    for (int j = 0; j < NX; ++j) {          /* rows: M = Phi P, column j at a time */
        float t0 = P[IX(0, j)], t1 = P[IX(1, j)], t2 = P[IX(2, j)];
        float v0 = P[IX(3, j)], v1 = P[IX(4, j)], v2 = P[IX(5, j)];
        float g0 = P[IX(9, j)], g1 = P[IX(10, j)], g2 = P[IX(11, j)];
        float b0 = P[IX(12, j)], b1 = P[IX(13, j)], b2 = P[IX(14, j)];
        P[IX(6, j)] += T * v0;
        P[IX(7, j)] += T * v1;
        P[IX(8, j)] += T * v2;
        P[IX(3, j)] = v0 + (d2 * t1 - d1 * t2) + (A[0] * b0 + A[1] * b1 + A[2] * b2);
        P[IX(4, j)] = v1 + (d0 * t2 - d2 * t0) + (A[3] * b0 + A[4] * b1 + A[5] * b2);
        P[IX(5, j)] = v2 + (d1 * t0 - d0 * t1) + (A[6] * b0 + A[7] * b1 + A[8] * b2);
        P[IX(0, j)] = t0 + (A[0] * g0 + A[1] * g1 + A[2] * g2);
        P[IX(1, j)] = t1 + (A[3] * g0 + A[4] * g1 + A[5] * g2);
        P[IX(2, j)] = t2 + (A[6] * g0 + A[7] * g1 + A[8] * g2);
    }
    /* columns: P' = M Phi^T, row i at a time; the bias rows' th/v/p columns are the lower
     * triangle (restored from rows 0..8 by the mirror), their bias columns are M's */
    for (int i = 0; i < 9; ++i) {
        float *r = &P[IX(i, 0)];
        float t0 = r[0], t1 = r[1], t2 = r[2], v0 = r[3], v1 = r[4], v2 = r[5];
        float g0 = r[9], g1 = r[10], g2 = r[11], b0 = r[12], b1 = r[13], b2 = r[14];
        r[6] += T * v0;
        r[7] += T * v1;
        r[8] += T * v2;
        r[3] = v0 + (d2 * t1 - d1 * t2) + (A[0] * b0 + A[1] * b1 + A[2] * b2);
        r[4] = v1 + (d0 * t2 - d2 * t0) + (A[3] * b0 + A[4] * b1 + A[5] * b2);
        r[5] = v2 + (d1 * t0 - d0 * t1) + (A[6] * b0 + A[7] * b1 + A[8] * b2);
        r[0] = t0 + (A[0] * g0 + A[1] * g1 + A[2] * g2);
        r[1] = t1 + (A[3] * g0 + A[4] * g1 + A[5] * g2);
        r[2] = t2 + (A[6] * g0 + A[7] * g1 + A[8] * g2);
    }
    float sum = 0.0f;                       /* exact symmetry (upper wins); a NaN anywhere shows */
    for (int i = 0; i < NX; ++i) {
        sum += P[IX(i, i)];
        for (int j = i + 1; j < NX; ++j) { float v = P[IX(i, j)]; P[IX(j, i)] = v; sum += v; }
    }
    if (!pfc_est_finite(sum)) s->p_bad = 1;
    float qa = p->gyr_noise * p->gyr_noise * T, qv = p->acc_noise * p->acc_noise * T;
    float qg = p->gyr_b_noise * p->gyr_b_noise * T, qb = p->acc_b_noise * p->acc_b_noise * T;
    for (int k = 0; k < 3; ++k) {
        P[IX(PFC_EST_ITH + k, PFC_EST_ITH + k)] += qa;
        P[IX(PFC_EST_IV + k, PFC_EST_IV + k)] += qv;
        P[IX(PFC_EST_IBG + k, PFC_EST_IBG + k)] += qg;
        P[IX(PFC_EST_IBA + k, PFC_EST_IBA + k)] += qb;
        s->dvn_acc[k] = 0.0f;
    }
    s->dt_acc = 0.0f;
    s->n_acc = 0;
}

/* P is kept full and symmetric between jobs; inside a fusion job only its upper triangle
 * is read and written (upper(i, k) below) and pfc_est_ekf_mirror restores the lower one. */
void pfc_est_ekf_mirror(float *P)
{
    for (int i = 0; i < NX; ++i)
        for (int j = i + 1; j < NX; ++j) P[IX(j, i)] = P[IX(i, j)];
}

/* y[j] += a x[j], j < n: 4-way unrolled (the loop overhead of a taken branch is 3 cycles
 * on the M4, as much as the work of one element) */
static void axpy(float *restrict y, const float *restrict x, float a, int n)
{
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        float y0 = y[j] + a * x[j], y1 = y[j + 1] + a * x[j + 1];
        float y2 = y[j + 2] + a * x[j + 2], y3 = y[j + 3] + a * x[j + 3];
        y[j] = y0; y[j + 1] = y1; y[j + 2] = y2; y[j + 3] = y3;
    }
    for (; j < n; ++j) y[j] += a * x[j];
}

int pfc_est_ekf_scalar_update(float *restrict P, float *restrict dx, const int *restrict idx,
                              const float *restrict h, int n, float innov, float R)
{
    float PHt[NX];
    {                                        /* PH^T: column idx[k] of the upper triangle */
        const int c = idx[0];
        const float hk = h[0];
        for (int i = 0; i < c; ++i) PHt[i] = hk * P[IX(i, c)];
        for (int i = c; i < NX; ++i) PHt[i] = hk * P[IX(c, i)];
    }
    for (int k = 1; k < n; ++k) {
        const int c = idx[k];
        const float hk = h[k];
        for (int i = 0; i < c; ++i) PHt[i] += hk * P[IX(i, c)];
        axpy(&PHt[c], &P[IX(c, c)], hk, NX - c);
    }
    float S = R, y = innov;
    for (int k = 0; k < n; ++k) {
        S += h[k] * PHt[idx[k]];
        y -= h[k] * dx[idx[k]];              /* innovation against the corrected state */
    }
    if (!(S > 0.0f)) return 1;               /* also catches NaN */
    const float Si = 1.0f / S;
    int bad = 0;
    for (int i = 0; i < NX; ++i)             /* a variance would turn negative */
        bad |= PHt[i] * PHt[i] * Si > P[IX(i, i)];
    if (bad) return 1;
    for (int i = 0; i < NX; ++i) {
        const float ki = PHt[i] * Si;
        axpy(&P[IX(i, i)], &PHt[i], -ki, NX - i);
        dx[i] += ki * y;
    }
    return 0;
}

void pfc_est_ekf_inject(pfc_est_state_t *s, const pfc_est_params_t *p, const float dx[15])
{
    float R[9], f[3];
    pfc_est_quat_rotate_earth(s->q, &dx[PFC_EST_ITH]);
    /* the output keeps its value: the correction reaches it over out_tau (output predictor) */
    for (int i = 0; i < 3; ++i) {
        s->out_off[i] -= dx[PFC_EST_IP + i];
        s->out_off[3 + i] -= dx[PFC_EST_IV + i];
        s->out_off[6 + i] -= dx[PFC_EST_ITH + i];
    }
    for (int i = 0; i < 3; ++i) {
        s->v[i] += dx[PFC_EST_IV + i];
        s->p[i] += dx[PFC_EST_IP + i];
        s->corr[i] += dx[PFC_EST_IP + i];
        s->corr[3 + i] += dx[PFC_EST_IV + i];
        s->bg[i] = pfc_est_clampf(s->bg[i] + dx[PFC_EST_IBG + i], -p->gb_lim, p->gb_lim);
        s->ba[i] = pfc_est_clampf(s->ba[i] + dx[PFC_EST_IBA + i], -p->ab_lim, p->ab_lim);
        s->w_prev[i] -= dx[PFC_EST_IBG + i];
    }
    /* pending innovations follow the corrected state */
    s->mag_y -= dx[PFC_EST_ITH + 2] + s->mag_h[0] * dx[PFC_EST_ITH] + s->mag_h[1] * dx[PFC_EST_ITH + 1];
    s->baro_y += dx[PFC_EST_IP + 2];
    for (int i = 0; i < 3; ++i) s->gps_yp[i] -= dx[PFC_EST_IP + i] - s->gps_tau * dx[PFC_EST_IV + i];
    /* the previous tick's NED specific force as the corrected state sees it (trapezoid) */
    const float *th = &dx[PFC_EST_ITH];
    for (int i = 0; i < 3; ++i) f[i] = s->fn_prev[i];
    pfc_est_quat_to_dcm(s->q, R);
    const float *db = &dx[PFC_EST_IBA];
    s->fn_prev[0] = f[0] + (th[1] * f[2] - th[2] * f[1]) - (R[0] * db[0] + R[1] * db[1] + R[2] * db[2]);
    s->fn_prev[1] = f[1] + (th[2] * f[0] - th[0] * f[2]) - (R[3] * db[0] + R[4] * db[1] + R[5] * db[2]);
    s->fn_prev[2] = f[2] + (th[0] * f[1] - th[1] * f[0]) - (R[6] * db[0] + R[7] * db[1] + R[8] * db[2]);
}

static float gate2(float gate)
{
    float g = gate < 0.5f ? 0.5f : gate;
    return g * g;
}

static float maxf(float a, float b) { return a > b ? a : b; }

/* GPS, in two jobs on two free ticks.  First: the innovations against the delay buffer,
 * three gates on the prior innovation variances (velocity, 3 axes together; horizontal
 * position, N and E together; vertical position), the velocity scalars
 * (H = I on dv + tau [f]x on dtheta + tau R on dba: the delayed velocity seen from the
 * current error).  Second (pfc_est_ekf_fuse_gps_pos): the position scalars
 * (H = I on dp - tau I on dv: dp_d = dp - tau dv). */
void pfc_est_ekf_fuse_gps(pfc_est_state_t *s, const pfc_est_params_t *p, uint32_t now_us)
{
    float pv[6], dx[NX], yv[3], yp[3], Rp[3];
    int idx[6];
    float h[6];
    float *P = s->P;
    (void)pfc_est_hist_lookup(s, s->gps_t_us, now_us, pv);
    float tau = (float)(int32_t)(now_us - s->gps_t_us) * 1e-6f;
    if (tau < 0.0f) tau = 0.0f;
    float sh = maxf(p->gps_p_noise, s->gps_eph), sv = maxf(p->gps_p_noise, s->gps_epv);
    Rp[0] = Rp[1] = maxf(sh * sh, 1e-8f);
    Rp[2] = maxf(sv * sv, 1e-8f);
    float Rv = maxf(p->gps_v_noise * p->gps_v_noise, 1e-8f);
    float gv2 = gate2(p->gps_v_gate), gp2 = gate2(p->gps_p_gate);
    float trv = 0.0f, trp = 0.0f, trz = 0.0f;
    for (int i = 0; i < 3; ++i) {
        int iv = PFC_EST_IV + i, ip = PFC_EST_IP + i;
        yv[i] = s->gps_vel[i] - pv[3 + i];
        yp[i] = s->gps_pos[i] - pv[i];
        float Sv = P[IX(iv, iv)] + Rv;
        float Sp = P[IX(ip, ip)] - 2.0f * tau * P[IX(ip, iv)] + tau * tau * P[IX(iv, iv)] + Rp[i];
        float rp = yp[i] * yp[i] / (gp2 * Sp);
        trv = maxf(trv, yv[i] * yv[i] / (gv2 * Sv));
        if (i < 2) trp = maxf(trp, rp); else trz = rp;
    }
    if (!pfc_est_finite(trv)) trv = 1e30f;
    if (!pfc_est_finite(trp)) trp = 1e30f;
    if (!pfc_est_finite(trz)) trz = 1e30f;
    int vel_ok = trv <= 1.0f, hor_ok = trp <= 1.0f, ver_ok = trz <= 1.0f;
    for (int i = 0; i < NX; ++i) dx[i] = 0.0f;
    if (vel_ok) {
        /* dv_d = dv + tau ([f]x dtheta + R dba): the specific-force error over the delay, f
         * the mean NED specific force (from the buffer).  Both terms or neither: in hover
         * tilt and horizontal accel bias are nearly one direction of P, and fusing through
         * only one of them moves the other spuriously (measured: 1 deg of attitude error). */
        float R[9], f[3];
        pfc_est_quat_to_dcm(s->q, R);
        float it = tau > 1e-4f ? 1.0f / tau : 0.0f;
        for (int i = 0; i < 3; ++i) f[i] = (s->v[i] - pv[3 + i]) * it;
        f[2] -= p->g;
        if (tau <= 1e-4f) { f[0] = f[1] = 0.0f; f[2] = -p->g; }
        for (int i = 0; i < 3; ++i) {
            int a = (i + 1) % 3, b = (i + 2) % 3;       /* [f]x row i: -f_b at a, +f_a at b */
            idx[0] = PFC_EST_IV + i; h[0] = 1.0f;
            idx[1] = PFC_EST_ITH + a; h[1] = -tau * f[b];
            idx[2] = PFC_EST_ITH + b; h[2] = tau * f[a];
            idx[3] = PFC_EST_IBA; h[3] = tau * R[3 * i];
            idx[4] = PFC_EST_IBA + 1; h[4] = tau * R[3 * i + 1];
            idx[5] = PFC_EST_IBA + 2; h[5] = tau * R[3 * i + 2];
            (void)pfc_est_ekf_scalar_update(P, dx, idx, h, tau > 0.0f ? 6 : 1, yv[i], Rv);
        }
    }
    if (vel_ok) {
        pfc_est_ekf_mirror(P);
        pfc_est_ekf_inject(s, p, dx);
    }
    /* the position half waits for the next free tick (its innovation kept current) */
    for (int i = 0; i < 3; ++i) {
        s->gps_yp[i] = yp[i] - (dx[PFC_EST_IP + i] - tau * dx[PFC_EST_IV + i]);
        s->gps_rp[i] = Rp[i];
    }
    s->gps_tau = tau;
    s->gps_pos_pending = (hor_ok ? 1 : 0) | (ver_ok ? 2 : 0);
    pfc_est_gps_result(s, trv, trp, trz);
}

/* GPS, second half: the position scalars (H = [I on dp, -tau I on dv]). */
void pfc_est_ekf_fuse_gps_pos(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float dx[NX];
    int idx[2];
    float h[2];
    int ok = s->gps_pos_pending;
    s->gps_pos_pending = 0;
    for (int i = 0; i < NX; ++i) dx[i] = 0.0f;
    const float tau = s->gps_tau;
    h[0] = 1.0f; h[1] = -tau;
    for (int i = 0; i < 3; ++i) {
        if (!(ok & ((i < 2) ? 1 : 2))) continue;
        idx[0] = PFC_EST_IP + i; idx[1] = PFC_EST_IV + i;
        (void)pfc_est_ekf_scalar_update(s->P, dx, idx, h, tau > 0.0f ? 2 : 1, s->gps_yp[i], s->gps_rp[i]);
    }
    pfc_est_ekf_mirror(s->P);
    pfc_est_ekf_inject(s, p, dx);
}

/* Heading: y = decl - heading(R_est m_b) = dtheta_z - (m_d/B_h) (h . dtheta_h) + noise:
 * the tilt errors leak into the tilt-compensated heading through the field's inclination.
 * The tilt terms are in H (so S and the correlations are right).  The innovation and H
 * are formed on the tick the sample arrives (the attitude of its time) and fused on a
 * free tick; injections in between update it (pfc_est_ekf_inject). */
void pfc_est_ekf_mag_innov(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float R[9];
    s->mag_new = 0;
    pfc_est_quat_to_dcm(s->q, R);
    s->mag_y = pfc_est_heading_error(R, s->mag, p, &s->mag_bh);
    float bh2 = p->mag_n * p->mag_n + p->mag_e * p->mag_e;
    float k = bh2 > 1e-8f ? -p->mag_d / bh2 : 0.0f;     /* H = [-c hn, -c he, 1], c = m_d / B_h */
    s->mag_h[0] = k * p->mag_n;
    s->mag_h[1] = k * p->mag_e;
    s->mag_pending = 1;
    s->hdg_src = 0;
}

/* GNSS heading (a dual-antenna receiver's): y = heading_meas - heading(x axis), H as the
 * mag's with the x axis's own inclination (pfc_est_gps_yaw_error).  When the GNSS heading
 * is not yet in use (the first sample, or after it was lost for aid_tout) a sample that
 * fails the gate resets the heading to it instead of being rejected: the mag-aligned
 * heading may be off by more than the gate (hard iron), and rejecting every sample would
 * keep it so.  This is what PX4's EKF2 does when it starts GNSS yaw fusion. */
void pfc_est_ekf_gps_yaw_innov(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float R[9], y, h[2];
    s->gyaw_new = 0;
    pfc_est_quat_to_dcm(s->q, R);
    if (!pfc_est_gps_yaw_error(s, p, R, &y, h)) return;
    float r = maxf(p->gps_yaw_noise * p->gps_yaw_noise, 1e-10f);
    if (!pfc_est_gps_yaw_active(s, p)) {
        float *P = s->P;
        float S = P[IX(2, 2)] + 2.0f * (h[0] * P[IX(0, 2)] + h[1] * P[IX(1, 2)])
                  + h[0] * h[0] * P[IX(0, 0)] + 2.0f * h[0] * h[1] * P[IX(0, 1)] + h[1] * h[1] * P[IX(1, 1)] + r;
        float tr = y * y / (gate2(p->gps_yaw_gate) * S);
        if (!(tr <= 1.0f)) {
            pfc_est_heading_reset(s, y, r);
            s->tr_mag = 0.0f;
            s->age_gyaw = 0.0f;
            s->sticky &= ~(PFC_EST_GPS_YAW_REJECT | PFC_EST_MAG_REJECT);
            s->mag_pending = 0;
            return;
        }
    }
    s->mag_y = y;
    s->mag_h[0] = h[0];
    s->mag_h[1] = h[1];
    s->mag_pending = 1;
    s->hdg_src = 1;
}

/* The update is a Schmidt ("consider") update restricted to the heading dtheta_z and the
 * gyro bias along the body's down axis (the bias that turns the heading): every other
 * state keeps its value and its variance, and the update's covariance is exact for that
 * gain.  Reason (measured in hover, docs/estimator.md): through the inclination leak the
 * innovation correlates with the tilt and so with the velocity, the position, the
 * horizontal gyro bias and above all the accelerometer bias (one direction of P with the
 * tilt in hover); a full gain there moved the tilt through them, 0.3 deg of roll from the
 * magnetometer's noise alone.  General gain K = u/S, w = PH^T, d = w - u:
 *   P -= (u w^T + d u^T) / S  (symmetric: u w^T + w u^T - u u^T),  dx = u y / S. */
void pfc_est_ekf_fuse_heading(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float dx[NX], w[NX];
    float *P = s->P;
    s->mag_pending = 0;
    float y = s->mag_y;
    const int gnss = s->hdg_src == 1;
    const uint32_t reject = gnss ? PFC_EST_GPS_YAW_REJECT : PFC_EST_MAG_REJECT;
    float r, gate;
    if (gnss) {
        r = p->gps_yaw_noise * p->gps_yaw_noise;
        gate = p->gps_yaw_gate;
    } else {
        float bh_e = pfc_sqrtf(p->mag_n * p->mag_n + p->mag_e * p->mag_e);
        float bn = pfc_sqrtf(s->mag[0] * s->mag[0] + s->mag[1] * s->mag[1] + s->mag[2] * s->mag[2]);
        if (bh_e < 1e-4f || s->mag_bh < 0.1f * bn) {    /* no usable horizontal field */
            s->sticky |= PFC_EST_MAG_REJECT;
            return;
        }
        float sig = p->mag_noise / bh_e;
        r = sig * sig;
        gate = p->mag_gate;
    }
    const float h0 = s->mag_h[0], h1 = s->mag_h[1];
    for (int i = 0; i < NX; ++i) w[i] = h0 * P[IX(i, 0)] + h1 * P[IX(i, 1)] + P[IX(i, 2)];
    float S = h0 * w[0] + h1 * w[1] + w[2] + maxf(r, 1e-10f);
    float tr = y * y / (gate2(gate) * S);
    s->tr_mag = tr;
    if (!(tr <= 1.0f) || !(S > 0.0f)) {
        s->sticky |= reject;
        return;
    }
    s->sticky &= ~reject;
    if (gnss) s->sticky &= ~PFC_EST_MAG_REJECT;         /* the mag is no longer gated */
    const float Si = 1.0f / S;
    /* u: w on dtheta_z, the projection r (r . w_bg) on the gyro bias, r = R^T e_z (the
     * third row of R) */
    const float *q = s->q;
    const float r0 = 2.0f * (q[1] * q[3] - q[0] * q[2]), r1 = 2.0f * (q[2] * q[3] + q[0] * q[1]);
    const float r2 = 1.0f - 2.0f * (q[1] * q[1] + q[2] * q[2]);
    const float wr = r0 * w[PFC_EST_IBG] + r1 * w[PFC_EST_IBG + 1] + r2 * w[PFC_EST_IBG + 2];
    float u[4];
    u[0] = w[2]; u[1] = r0 * wr; u[2] = r1 * wr; u[3] = r2 * wr;
    static const int ia[4] = {PFC_EST_ITH + 2, PFC_EST_IBG, PFC_EST_IBG + 1, PFC_EST_IBG + 2};
    for (int a = 0; a < 4; ++a) {           /* diagonal change u_i (2 w_i - u_i) / S: stays positive */
        const int i = ia[a];
        if (u[a] * (2.0f * w[i] - u[a]) * Si >= P[IX(i, i)]) return;
    }
    /* u w^T: the four rows of u (upper triangle from the diagonal) */
    for (int a = 0; a < 4; ++a) {
        const int i = ia[a];
        axpy(&P[IX(i, i)], &w[i], -u[a] * Si, NX - i);
    }
    /* d u^T: the four columns of u, rows above or at the diagonal (d = w - u, in w) */
    w[PFC_EST_ITH + 2] = 0.0f;
    for (int a = 1; a < 4; ++a) w[ia[a]] -= u[a];
    for (int a = 0; a < 4; ++a) {
        const int j = ia[a];
        const float uj = -u[a] * Si;
        for (int i = 0; i <= j; ++i) P[IX(i, j)] += w[i] * uj;
    }
    for (int i = 0; i < NX; ++i) dx[i] = 0.0f;
    for (int a = 0; a < 4; ++a) dx[ia[a]] = u[a] * Si * y;
    pfc_est_ekf_mirror(P);
    pfc_est_ekf_inject(s, p, dx);
    if (gnss) s->age_gyaw = 0.0f; else s->age_mag = 0.0f;
}

/* Baro: height = -p_z (H = -1 on dp_z), measurement baro - offset (est_common.c); the
 * innovation is formed on the tick the sample arrives, fused on a free tick. */
void pfc_est_ekf_baro_innov(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    s->baro_new = 0;
    float hb = pfc_est_baro_height(s, p, s->baro, s->age_gpsz < p->aid_tout);
    s->baro_y = hb + s->p[2];
    s->baro_pending = 1;
}

/* The baro is always gated (its test ratio is reported); it is fused when the GPS height
 * is stale (the fallback height source) or always if baro_fuse >= 0.5. */
void pfc_est_ekf_fuse_baro(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float dx[NX];
    s->baro_pending = 0;
    float y = s->baro_y;
    float Rb = maxf(p->baro_noise * p->baro_noise, 1e-8f);
    int idx = PFC_EST_IP + 2;
    float S = s->P[IX(idx, idx)] + Rb;
    float tr = y * y / (gate2(p->baro_gate) * S);
    s->tr_baro = tr;
    if (!(tr <= 1.0f)) {
        s->sticky |= PFC_EST_HGT_REJECT;
        return;
    }
    s->sticky &= ~PFC_EST_HGT_REJECT;
    if (p->baro_fuse < 0.5f && s->age_gpsz < p->aid_tout) return;
    for (int i = 0; i < NX; ++i) dx[i] = 0.0f;
    float h = -1.0f;
    if (pfc_est_ekf_scalar_update(s->P, dx, &idx, &h, 1, y, Rb) == 0) {
        pfc_est_ekf_mirror(s->P);
        pfc_est_ekf_inject(s, p, dx);
        s->age_hgt = 0.0f;
    }
}

/* Diagonal floors (float32 resolution), bias variances capped at their initial value
 * (congruence scaling keeps P positive semi-definite), bounds.  0 ok, 1 out of the sane
 * bounds, 2 non-finite diagonal (an off-diagonal NaN is caught by the prediction's sum). */
int pfc_est_ekf_condition(pfc_est_state_t *s, const pfc_est_params_t *p)
{
    float *P = s->P;
    float sum = 0.0f;
    for (int i = 0; i < NX; ++i) sum += P[IX(i, i)];
    if (!pfc_est_finite(sum)) return 2;
    for (int i = 0; i < NX; ++i) {
        const int b = i / 3;
        const float lo = (b == 0) ? 1e-12f : (b == 3) ? 1e-16f : (b == 4) ? 1e-12f : 1e-10f;
        float d = P[IX(i, i)];
        if (d < lo) { P[IX(i, i)] = lo; continue; }
        if (b < 3) continue;
        float hi = (b == 3) ? maxf(p->init_gb * p->init_gb, 1e-12f) : maxf(p->init_ab * p->init_ab, 1e-10f);
        if (d > hi) {
            float c = pfc_sqrtf(hi / d);
            for (int j = 0; j < NX; ++j) { P[IX(i, j)] *= c; P[IX(j, i)] *= c; }
        }
    }
    const float pm = PFC_EST_POS_STD_MAX * PFC_EST_POS_STD_MAX;
    const float vm = PFC_EST_VEL_STD_MAX * PFC_EST_VEL_STD_MAX;
    const float am = PFC_EST_ATT_STD_MAX * PFC_EST_ATT_STD_MAX;
    for (int k = 0; k < 3; ++k) {
        if (P[IX(PFC_EST_IP + k, PFC_EST_IP + k)] > pm || P[IX(PFC_EST_IV + k, PFC_EST_IV + k)] > vm
            || P[IX(PFC_EST_ITH + k, PFC_EST_ITH + k)] > am)
            return 1;
    }
    return 0;
}

void pfc_est_ekf_tick(pfc_est_state_t *s, const pfc_est_params_t *p, const float gyro[3],
                      const float accel[3], float dt, uint32_t now_us)
{
    pfc_est_ekf_propagate(s, p, gyro, accel, dt);
    /* one heading slot: a GNSS heading wins over a mag sample, and a pending GNSS one is not
     * overwritten by the mag (which is not even stored while the GNSS heading is in use) */
    if (s->gyaw_new) { pfc_est_ekf_gps_yaw_innov(s, p); s->mag_new = 0; }
    else if (s->mag_new) {
        if (s->mag_pending && s->hdg_src == 1) s->mag_new = 0;
        else pfc_est_ekf_mag_innov(s, p);
    }
    if (s->baro_new) pfc_est_ekf_baro_innov(s, p);
    int div = (int)(p->pred_div + 0.5f);
    if (div < 1) div = 1;
    if (div > 16) div = 16;
    int busy = 0;
    if (s->n_acc >= div) {
        pfc_est_ekf_predict_cov(s, p);
        s->job = PFC_EST_JOB_PRED;
        busy = div >= 2;            /* div 1: no tick is free, so fusion shares the tick */
    }
    if (!busy) {
        if (s->gps_pos_pending) { pfc_est_ekf_fuse_gps_pos(s, p); s->job = PFC_EST_JOB_GPS_POS; }
        else if (s->gps_pending) { pfc_est_ekf_fuse_gps(s, p, now_us); s->job = PFC_EST_JOB_GPS; }
        else if (s->mag_pending) {
            s->job = s->hdg_src == 1 ? PFC_EST_JOB_GPS_YAW : PFC_EST_JOB_MAG;
            pfc_est_ekf_fuse_heading(s, p);
        }
        else if (s->baro_pending) { pfc_est_ekf_fuse_baro(s, p); s->job = PFC_EST_JOB_BARO; }
    }
    if (s->job != PFC_EST_JOB_NONE) {
        int c = pfc_est_ekf_condition(s, p);
        if (c == 2) s->p_bad = 1;
        else if (c == 1) s->latched |= PFC_EST_DIVERGED | PFC_EST_NUMERIC;
    }
}
