/*
 * pfc_est.h -- prunefc onboard state estimator, float32 build (plain C99, MCU C).
 *
 * Two filters over one nominal state (quaternion, velocity, position, gyro and
 * accel bias), selected by pfc_est_params_t.type:
 *   0  error-state EKF, 15 error states [dtheta(3, NED frame), dv(3), dp(3), dbg(3), dba(3)]
 *      (est_ekf.c), covariance predicted every pred_div ticks from accumulated
 *      IMU deltas, sequential scalar fusion with innovation gates;
 *   1  complementary filter: Mahony attitude + third-order position/velocity
 *      complementary filter (est_cf.c).
 * Shared pieces (alignment, input checks, the GPS delay buffer, the baro offset
 * tracker, status and outputs) are in est_common.c.  No malloc, no double, no
 * libm (sqrtf/fabsf are builtins, trig is trig.c), no globals: caller-owned structs.
 *
 * Frames: earth NED, body FRD, quaternion [w,x,y,z] body->NED.
 * See docs/estimator.md for the equations, the choices and the cost.
 */
#ifndef PFC_EST_H
#define PFC_EST_H

#include <stdint.h>
#include "pfc.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ------------------------------------------------------------ sensor input */
/* bits of pfc_sens_t.updated: which fields hold a new sample this tick */
#define PFC_SENS_IMU  1u
#define PFC_SENS_MAG  2u
#define PFC_SENS_BARO 4u
#define PFC_SENS_GPS  8u
#define PFC_SENS_GPS_YAW 16u   /* gps_yaw holds a heading (a dual-antenna receiver's), same time as the fix */

typedef struct {
    float gyro[3];      /* rad/s, body FRD */
    float accel[3];     /* m/s^2 specific force, body FRD ([0,0,-g] at rest, level) */
    float mag[3];       /* gauss, body */
    float baro_alt;     /* m above the local origin, up positive */
    float gps_pos[3];   /* m NED from the local origin (describes the state gps_delay ago) */
    float gps_vel[3];   /* m/s NED (same time) */
    float gps_eph;      /* m, receiver-reported horizontal 1-sigma */
    float gps_epv;      /* m, receiver-reported vertical 1-sigma */
    float gps_yaw;      /* rad, heading of the body x axis from true north (the antenna baseline), same time as gps_pos */
    uint32_t updated;   /* PFC_SENS_* bits */
} pfc_sens_t;

#define PFC_SENS_NFLOATS 19   /* float fields before `updated` */

/* ------------------------------------------------------------------ output */
/* status bits 0..15: MAVLink ESTIMATOR_STATUS_FLAGS (the message's uint16 field) */
#define PFC_EST_ATTITUDE       0x0001u
#define PFC_EST_VELOCITY_HORIZ 0x0002u
#define PFC_EST_VELOCITY_VERT  0x0004u
#define PFC_EST_POS_HORIZ_REL  0x0008u
#define PFC_EST_POS_HORIZ_ABS  0x0010u
#define PFC_EST_POS_VERT_ABS   0x0020u
#define PFC_EST_GPS_GLITCH     0x0400u   /* the latest GPS sample failed a gate */
#define PFC_EST_ACCEL_ERROR    0x0800u   /* the accelerometer sample was non-finite or implausible */
/* ours, bits 16.. (outside the MAVLink field) */
#define PFC_EST_ALIGNED        0x00010000u  /* tilt aligned from accel and yaw from mag */
#define PFC_EST_DIVERGED       0x00020000u  /* latched until reset: the firmware's failsafe trigger */
#define PFC_EST_BAD_INPUT      0x00040000u  /* a non-finite/implausible input field was rejected this tick */
#define PFC_EST_MAG_REJECT     0x00080000u  /* the latest mag heading failed its gate */
#define PFC_EST_HGT_REJECT     0x00100000u  /* the latest baro height failed its gate */
#define PFC_EST_GPS_TIMEOUT    0x00200000u  /* cause of DIVERGED: GPS position rejected > gps_tout */
#define PFC_EST_NUMERIC        0x00400000u  /* cause of DIVERGED: non-finite or out-of-bounds state/covariance */
#define PFC_EST_CF_ACTIVE      0x00800000u  /* the complementary filter is running (type 1) */
#define PFC_EST_GPS_YAW        0x01000000u  /* the heading comes from the GNSS (the magnetometer is not fused) */
#define PFC_EST_GPS_YAW_REJECT 0x02000000u  /* the latest GNSS heading failed its gate */

typedef struct {
    float pos[3];          /* m NED */
    float vel[3];          /* m/s NED */
    float quat[4];         /* [w,x,y,z] body->NED */
    float omega[3];        /* rad/s body: gyro minus estimated bias (not low-passed) */
    float gyro_bias[3];    /* rad/s */
    float accel_bias[3];   /* m/s^2 body */
    float var_pos[3];      /* m^2, covariance diagonal (CF: nominal constants, see docs) */
    float var_vel[3];      /* (m/s)^2 */
    float var_att[3];      /* rad^2, attitude error about N, E, D */
    float test_ratio_vel;  /* innovation^2 / (gate^2 S), max over axes: > 1 rejected */
    float test_ratio_pos;  /* GPS horizontal position */
    float test_ratio_hgt;  /* max of the latest GPS-vertical and baro ratios */
    float test_ratio_mag;  /* heading (of the source in use: GNSS or magnetometer) */
    uint32_t status;       /* PFC_EST_* bits */
} pfc_est_output_t;

/* -------------------------------------------------------------- parameters */
/* All float, in this order (the Cython layer indexes the struct by field name). */
typedef struct {
    float type;          /* 0 EKF, 1 complementary filter */
    float dt;            /* s, nominal IMU period (used when the time stamps are unusable) */
    float g;             /* m/s^2, gravity the accelerometer sees at rest */
    float mag_n, mag_e, mag_d;   /* gauss, earth field at home, NED */
    float gyr_noise;     /* rad/s/sqrt(Hz), gyro white-noise density */
    float acc_noise;     /* m/s^2/sqrt(Hz), accel white-noise density */
    float gyr_b_noise;   /* rad/s^2/sqrt(Hz), gyro bias random walk */
    float acc_b_noise;   /* m/s^3/sqrt(Hz), accel bias random walk */
    float gps_delay;     /* s, GPS measurement age (0 .. PFC_EST_MAX_DELAY) */
    float gps_p_noise;   /* m, floor on the receiver's eph / epv */
    float gps_v_noise;   /* m/s, GPS velocity 1-sigma */
    float baro_noise;    /* m */
    float mag_noise;     /* gauss, per axis */
    float gps_p_gate, gps_v_gate, baro_gate, mag_gate;  /* gates, standard deviations */
    float gps_tout;      /* s: GPS position rejected continuously this long -> DIVERGED (0: off) */
    float aid_tout;      /* s: an aiding source counts as active this long after its last fusion */
    float baro_tau;      /* s: baro offset tracking time constant (0: offset frozen) */
    float baro_fuse;     /* 0: baro fused only while the GPS height is stale (fallback), 1: always */
    float pred_div;      /* EKF covariance prediction every pred_div ticks (1..16) */
    float init_pos, init_vel, init_tilt, init_yaw, init_gb, init_ab;  /* initial 1-sigma */
    float gb_lim;        /* rad/s, |gyro bias| limit */
    float ab_lim;        /* m/s^2, |accel bias| limit */
    float cf_att_p;      /* rad/s, CF tilt gain (Mahony kP) */
    float cf_att_i;      /* rad/s^2, CF gyro-bias integral gain (Mahony kI) */
    float cf_hdg_p;      /* rad/s, CF heading gain */
    float cf_pos_w;      /* rad/s, CF position/velocity loop bandwidth */
    float cf_baro_w;     /* rad/s, CF baro height loop bandwidth */
    float out_tau;       /* s, EKF output predictor: corrections reach the output over this (0: at once) */
    float gps_yaw_use;   /* 1: fuse a GNSS heading when the receiver gives one (the mag is then not fused), 0: ignore it */
    float gps_yaw_noise; /* rad, GNSS heading 1-sigma */
    float gps_yaw_gate;  /* GNSS heading innovation gate, standard deviations */
} pfc_est_params_t;

#define PFC_EST_PARAMS_NFIELDS 41

/* ------------------------------------------------------------------- state */
#define PFC_EST_NX        15   /* error states */
#define PFC_EST_HIST_LEN  100  /* GPS delay buffer entries ... */
#define PFC_EST_HIST_DIV  4    /* ... one every 4 IMU ticks: 0.396 s at 1 kHz */
#define PFC_EST_MAX_DELAY 0.35f

/* error-state indices */
#define PFC_EST_ITH 0
#define PFC_EST_IV  3
#define PFC_EST_IP  6
#define PFC_EST_IBG 9
#define PFC_EST_IBA 12

/* heavy job run by the last tick (s->job): one per tick, see docs/estimator.md */
#define PFC_EST_JOB_NONE 0
#define PFC_EST_JOB_PRED 1
#define PFC_EST_JOB_GPS  2   /* the GPS velocity half (innovations and gates of the whole sample) */
#define PFC_EST_JOB_MAG  3
#define PFC_EST_JOB_BARO 4
#define PFC_EST_JOB_GPS_POS 5   /* the GPS position half (the velocity half is JOB_GPS) */
#define PFC_EST_JOB_GPS_YAW 6   /* a GNSS heading */

typedef struct {
    uint32_t t_us;       /* low 32 bits of the time stamp */
    float pv[6];         /* position, velocity minus the cumulative correction at storage */
} pfc_est_hist_t;

typedef struct {
    /* nominal state */
    float q[4], v[3], p[3], bg[3], ba[3];
    /* EKF error covariance, row-major 15 x 15, kept exactly symmetric */
    float P[PFC_EST_NX * PFC_EST_NX];
    /* propagation memory (trapezoidal integration) and covariance-prediction accumulators */
    float w_prev[3];     /* bias-corrected rate of the previous IMU tick */
    float fn_prev[3];    /* NED specific force of the previous IMU tick */
    float gyro_last[3], accel_last[3];  /* last valid raw IMU sample (held over a bad one) */
    float dvn_acc[3];    /* sum of NED specific-force increments since the last covariance prediction */
    float dt_acc;        /* s, time since the last covariance prediction */
    int32_t n_acc;       /* ticks since the last covariance prediction */
    /* GPS delay buffer */
    pfc_est_hist_t hist[PFC_EST_HIST_LEN];
    int32_t hist_head;   /* next slot to write */
    int32_t hist_count;
    float corr[6];       /* cumulative corrections applied to p, v (the buffer's offset) */
    /* pending measurements (one heavy job per tick) */
    float gps_pos[3], gps_vel[3], gps_eph, gps_epv;
    uint32_t gps_t_us;   /* time the GPS sample describes */
    float mag[3];
    float baro;
    int32_t mag_new, baro_new;          /* raw sample arrived: innovation formed after this tick's propagation */
    int32_t gps_pending, mag_pending, baro_pending;
    float mag_y, mag_bh;                /* pending heading innovation (kept current by injections), field */
    float mag_h[2];                     /* its H on the tilt errors dtheta_N, dtheta_E (the inclination leak) */
    float gyaw;                         /* the latest GNSS heading (rad), its innovation pending in mag_y */
    int32_t gyaw_new;                   /* a GNSS heading arrived: innovation formed after this tick's propagation */
    int32_t hdg_src;                    /* source of the pending heading innovation: 0 mag, 1 GNSS */
    float baro_y;                       /* pending baro innovation (kept current by injections) */
    float gps_yp[3], gps_rp[3], gps_tau; /* pending GPS position half: innovations, variances, delay */
    int32_t gps_pos_pending;            /* bit 0: N, E passed their gate; bit 1: D */
    /* baro offset tracker */
    float baro_off;      /* m: baro_alt - height, tracked slowly */
    int32_t baro_off_init;
    float baro_age;      /* s since the last baro sample (offset tracker step) */
    /* time and ages (s) */
    uint32_t t_last_us;
    int32_t have_time;
    float age_gps_pos, age_gps_vel, age_hgt, age_mag;  /* since the last accepted fusion */
    float age_gyaw;      /* since the last accepted GNSS heading (the mag is fused only when this is stale) */
    float age_gpsz;      /* since the last accepted GPS height */
    float gps_rej_age;   /* s of continuous GPS position rejection */
    /* test ratios of the latest fusion of each kind (pos: horizontal; gpsz: GPS vertical) */
    float tr_vel, tr_pos, tr_gpsz, tr_baro, tr_mag;
    /* status */
    int32_t initialised; /* tilt aligned (first valid IMU sample seen) */
    int32_t yaw_aligned;
    int32_t type_run;    /* the filter type that ran last tick (switch detection) */
    int32_t job;         /* PFC_EST_JOB_* of the last tick */
    uint32_t latched;    /* DIVERGED and its causes */
    int32_t p_bad;       /* the covariance turned non-finite this tick (recovery) */
    uint32_t sticky;     /* GPS_GLITCH, MAG_REJECT, HGT_REJECT of the latest samples */
    float good_p[3], good_q[4];   /* last finite pose (recovery after a numerical failure) */
    uint32_t n_ticks;
    /* complementary filter */
    float cf_c[3];       /* m/s^2 NED acceleration correction (the accel bias seen in NED: ba = -R^T c) */
    float cf_ep[3];      /* held GPS position innovation (m) */
    float cf_ev[3];      /* held GPS velocity innovation (m/s) */
    float cf_eb;         /* held baro height innovation (m, down positive) */
    float cf_ehdg;       /* held heading error (rad) */
    float cf_alin[3];    /* m/s^2 NED kinematic acceleration used to compensate the accel (0: unaided) */
    float cf_wc_prev[3]; /* corrected rate of the previous tick (trapezoid) */
    int32_t gps_init;    /* position and velocity have been reset to a GPS fix */
    /* output predictor: output = state + offset; a correction moves the state at once and
     * the offset by its opposite, then the offset decays over out_tau */
    float out_off[9];    /* position (m), velocity (m/s), attitude (rad, NED rotation vector) */
} pfc_est_state_t;

/* validity thresholds of the status bits and divergence bounds (1-sigma) */
#define PFC_EST_ATT_STD_OK  0.1f     /* rad: ATTITUDE */
#define PFC_EST_VEL_STD_OK  1.0f     /* m/s: VELOCITY_HORIZ / _VERT */
#define PFC_EST_POS_STD_OK  1.0f     /* m: POS_HORIZ_REL / _ABS, POS_VERT_ABS */
#define PFC_EST_POS_STD_MAX 1000.0f  /* beyond: DIVERGED */
#define PFC_EST_VEL_STD_MAX 100.0f
#define PFC_EST_ATT_STD_MAX 3.0f

/* small helpers shared by the estimator sources */
static inline int pfc_est_finite(float x) { return (x - x) == 0.0f; }   /* false for inf, nan */
static inline float pfc_est_clampf(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* ---------------------------------------------------------------- main API */
/* Defaults (docs/estimator.md; firmware_py/params.py carries the same numbers). */
void pfc_est_params_default(pfc_est_params_t *p);
/* Forget everything: the next tick with a valid IMU sample re-aligns. */
void pfc_est_reset(pfc_est_state_t *s, const pfc_est_params_t *p);
/* One tick: time stamp (us, monotonic), the sensors, the estimate out. Returns out->status. */
uint32_t pfc_est_step(pfc_est_state_t *s, const pfc_est_params_t *p, uint64_t time_usec,
                      const pfc_sens_t *in, pfc_est_output_t *out);
uint32_t pfc_est_state_size(void);
uint32_t pfc_est_params_size(void);
uint32_t pfc_est_sens_size(void);
uint32_t pfc_est_output_size(void);

/* ------------------------------------------- the pieces (cycle attribution) */
/* est_common.c */
void pfc_est_quat_to_dcm(const float q[4], float R[9]);
void pfc_est_quat_from_euler(float roll, float pitch, float yaw, float q[4]);
/* q <- q (x) dq(dtheta), body-frame increment (second-order small-angle quaternion), normalised */
void pfc_est_quat_integrate(float q[4], const float dtheta[3]);
/* q <- dq(dtheta) (x) q, earth-frame rotation (error injection), normalised */
void pfc_est_quat_rotate_earth(float q[4], const float dtheta[3]);
/* heading error decl - heading(R m_b) (rad, wrapped); *bh = horizontal field of R m_b */
float pfc_est_heading_error(const float R[9], const float m_b[3], const pfc_est_params_t *p, float *bh);
/* GNSS heading error: the measured heading, carried forward over the GPS delay at the
 * earth-frame yaw rate, minus the heading of the estimated body x axis (rad, wrapped);
 * h[2] = its H on dtheta_N, dtheta_E (dtheta_D's is 1).  Returns 0 if the x axis is
 * near vertical (no heading). */
int pfc_est_gps_yaw_error(const pfc_est_state_t *s, const pfc_est_params_t *p, const float R[9], float *y, float h[2]);
/* the GNSS heading is the one fused (active within aid_tout) */
int pfc_est_gps_yaw_active(const pfc_est_state_t *s, const pfc_est_params_t *p);
/* s since the last accepted heading of the source in use */
float pfc_est_heading_age(const pfc_est_state_t *s, const pfc_est_params_t *p);
/* turn the estimate about NED down by y (exact), heading variance var, its correlations zeroed */
void pfc_est_heading_reset(pfc_est_state_t *s, float y, float var);
/* align tilt from accel (and yaw from mag if mag != 0), initial covariance */
void pfc_est_align(pfc_est_state_t *s, const pfc_est_params_t *p, const float accel[3], const float *mag);
/* store the current p, v (every PFC_EST_HIST_DIV ticks) / read p, v back-propagated to t_us */
void pfc_est_hist_push(pfc_est_state_t *s, uint32_t t_us);
int  pfc_est_hist_lookup(const pfc_est_state_t *s, uint32_t t_us, uint32_t now_us, float pv[6]);
/* test ratios, GPS_GLITCH, ages, rejection timer after a GPS sample (both filters) */
void pfc_est_gps_result(pfc_est_state_t *s, float trv, float trh, float trz);
/* the baro offset tracker: height measurement (up) from a baro sample */
float pfc_est_baro_height(pfc_est_state_t *s, const pfc_est_params_t *p, float baro, int track);
/* est_ekf.c */
void pfc_est_ekf_propagate(pfc_est_state_t *s, const pfc_est_params_t *p, const float gyro[3],
                           const float accel[3], float dt);
void pfc_est_ekf_predict_cov(pfc_est_state_t *s, const pfc_est_params_t *p);
/* one scalar update of P with h (n entries at idx); dx accumulates the correction.
 * Returns 0 done, 1 skipped (S <= 0 or a variance would turn negative). */
int  pfc_est_ekf_scalar_update(float *P, float *dx, const int *idx, const float *h, int n,
                               float innov, float R);
/* restore the lower triangle from the upper one (fusion jobs work on the upper only) */
void pfc_est_ekf_mirror(float *P);
void pfc_est_ekf_inject(pfc_est_state_t *s, const pfc_est_params_t *p, const float dx[15]);
void pfc_est_ekf_fuse_gps(pfc_est_state_t *s, const pfc_est_params_t *p, uint32_t now_us);
void pfc_est_ekf_fuse_gps_pos(pfc_est_state_t *s, const pfc_est_params_t *p);
void pfc_est_ekf_mag_innov(pfc_est_state_t *s, const pfc_est_params_t *p);
/* fuse the pending heading innovation (magnetometer or GNSS, s->hdg_src) */
void pfc_est_ekf_fuse_heading(pfc_est_state_t *s, const pfc_est_params_t *p);
void pfc_est_ekf_gps_yaw_innov(pfc_est_state_t *s, const pfc_est_params_t *p);
void pfc_est_ekf_baro_innov(pfc_est_state_t *s, const pfc_est_params_t *p);
void pfc_est_ekf_fuse_baro(pfc_est_state_t *s, const pfc_est_params_t *p);
/* clip the diagonal, check bounds; returns 1 if P is unusable */
int  pfc_est_ekf_condition(pfc_est_state_t *s, const pfc_est_params_t *p);
void pfc_est_ekf_tick(pfc_est_state_t *s, const pfc_est_params_t *p, const float gyro[3],
                      const float accel[3], float dt, uint32_t now_us);
/* est_cf.c */
void pfc_est_cf_tick(pfc_est_state_t *s, const pfc_est_params_t *p, const float gyro[3],
                     const float accel[3], float dt, uint32_t now_us);

#ifdef __cplusplus
}
#endif
#endif /* PFC_EST_H */
