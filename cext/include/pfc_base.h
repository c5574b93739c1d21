/*
 * pfc_base.h -- the comparison's baselines as firmware kernels (plain C99, float32):
 * the cascaded PID and the hover LQR with integral action (LQI).
 *
 * They are the C twins of firmware_py/pid.py (CascadedPID) and firmware_py/lqr.py
 * (HoverLQR), which stay the float64 oracles.  Each tick takes the ADRC tick's
 * pfc_input_t (measured state, setpoint and mode, measured arms, armed) and fills its
 * pfc_output_t (rotor commands, requested and achieved wrench, attitude reference,
 * measured Euler angles, allocation guard, flags), and allocates through the same
 * pfc_wrench_map / pfc_alloc_invert / pfc_alloc_saturate as pfc_tick, so FlightCore
 * can swap the three controllers without anything else changing.
 *
 * What is not computed here: the LQR gain matrices come from the Riccati equation,
 * solved on the host at parameter change (docs/controller.md, "Baselines"), as an MCU
 * port would precompute them; so does tan(FC_TILT_MAX) of the PID.  No malloc, no
 * double, no libm (trig through trig.c, sqrtf/fabsf as builtins), no global state.
 *
 * Non-finite inputs are not screened, as in pfc_tick: they reach the outputs (and the
 * integrators, until a reset); the vehicle layer's non-finite-state failsafe acts on
 * them (docs/controller.md, "Baselines").
 */
#ifndef PFC_BASE_H
#define PFC_BASE_H

#include "pfc.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The model both baselines fly on and allocate with (the ADRC's pfc_params_t has the
 * same fields under the same names). */
typedef struct {
    float dt;           /* s, tick period */
    float mass;         /* kg, model mass */
    float g;            /* m/s^2 */
    float inertia[3];   /* kg m^2, model I_B diagonal */
    float kf, km;       /* N/(rad/s)^2, N m/(rad/s)^2 */
    float speed_min, speed_max;   /* rad/s */
    float lever_ref;    /* m, normalisation of the moment rows */
    float guard_min;    /* allocation guard threshold on |det Cn|/||Cn||_F^3 */
} pfc_base_model_t;

#define PFC_BASE_MODEL_NFIELDS 12

/* ------------------------------------------------------------ base_common.c */
/* The nominal X map's normalised inverse (arms at lever_ref, no fold): what the
 * allocation falls back to before any measured map was accepted. */
void pfc_base_nominal_inverse(const pfc_base_model_t *m, float Cn_inv[16]);
/* The measured map C and its guarded inverse into Cn_inv (kept when refused);
 * returns PFC_FLAG_ALLOC_REFUSE or 0 and writes out->guard. */
uint32_t pfc_base_map(const pfc_base_model_t *m, const pfc_input_t *in, float C[16],
                      float Cn_inv[16], pfc_output_t *out);
/* Wrench U -> saturated rotor speeds, achieved wrench C n^2 and U into out;
 * returns the PFC_FLAG_SAT_* bits. */
uint32_t pfc_base_allocate(const pfc_base_model_t *m, const float C[16], const float Cn_inv[16],
                           const float U[4], pfc_output_t *out);
/* Disarmed outputs, as pfc_tick's: speed_min, zero wrench, att_ref = measured attitude. */
void pfc_base_disarmed(const pfc_base_model_t *m, const float euler[3], pfc_output_t *out);
/* v clamped to [lo, hi]; NaN passes through (as numpy.clip). */
float pfc_clampf(float v, float lo, float hi);

/* ---------------------------------------------------------------- base_pid.c */
/* Gains, the PID_* rows of the parameter table (firmware_py/params.py). */
typedef struct {
    pfc_base_model_t model;
    float xy_p, z_p;            /* 1/s, position P -> velocity setpoint */
    float vxy_p, vxy_i;         /* 1/s, 1/s^2, horizontal velocity PI */
    float vz_p, vz_i;           /* 1/s, 1/s^2, vertical velocity PI */
    float vel_max;              /* m/s, norm of the velocity setpoint */
    float acc_imax;             /* m/s^2, velocity integral clamp */
    float att_p, yaw_p;         /* 1/s, angle P -> rate setpoint */
    float rate_p, rate_i, rate_d;   /* roll/pitch rate PID */
    float yrate_p, yrate_i;     /* yaw rate PI */
    float rate_max;             /* rad/s, rate setpoint clamp per axis */
    float aacc_imax;            /* rad/s^2, rate integral clamp */
    float tan_tilt_max;         /* tan(FC_TILT_MAX), precomputed at parameter change */
    float min_up_acc;           /* m/s^2, eq. 30 keeps at least this upward specific force */
} pfc_pid_params_t;

#define PFC_PID_NFIELDS (PFC_BASE_MODEL_NFIELDS + 19)

typedef struct {
    float vel_int[3];        /* m/s^2, velocity-loop integrals (NED) */
    float rate_int[3];       /* rad/s^2, rate-loop integrals (body) */
    float prev_rate_err[3];  /* rad/s, last tick's rate error, for the D term */
    float Cn_inv[16];        /* last accepted normalised inverse map */
    uint32_t prev_flags;     /* last tick's flags: the anti-windup freezes read them */
} pfc_pid_state_t;

/* Integrators, D memory and last flags zeroed, allocation back to the nominal map. */
void pfc_pid_reset(pfc_pid_state_t *s, const pfc_pid_params_t *p);
/* One tick of firmware_py.pid.CascadedPID.update plus the allocation. Returns out->flags. */
uint32_t pfc_pid_tick(pfc_pid_state_t *s, const pfc_pid_params_t *p, const pfc_input_t *in,
                      pfc_output_t *out);

/* ---------------------------------------------------------------- base_lqr.c */
#define PFC_LQR_NX 12   /* [p_N p_E p_D, v_N v_E v_D (yaw frame), roll pitch yaw, p q r] */
#define PFC_LQR_NU 4    /* [dT, Mx, My, Mz] */

/* Gains and operating point: K and K_I from the discrete Riccati equation on the
 * host (firmware_py/lqr.py HoverLQR.set_gains), copied in at parameter change. */
typedef struct {
    pfc_base_model_t model;
    float K[PFC_LQR_NU * PFC_LQR_NX];   /* row-major 4 x 12: u = -K e */
    float K_i[PFC_LQR_NU * 3];          /* row-major 4 x 3, on the position-error integrals */
    float pos_int_max[3];               /* m s, integral clamps (0: no integral on that axis) */
    float pos_err_max;                  /* m, horizontal error radius fed back (may be +inf) */
    float thrust_hover;                 /* N, operating point m g of the model */
    float tilt_cos_min;                 /* floor of cos(roll) cos(pitch) in the hover thrust */
} pfc_lqr_params_t;

#define PFC_LQR_NFIELDS (PFC_BASE_MODEL_NFIELDS + PFC_LQR_NU * PFC_LQR_NX + PFC_LQR_NU * 3 + 6)

typedef struct {
    float pos_int[3];        /* m s, yaw-frame integrals of the position error */
    float Cn_inv[16];        /* last accepted normalised inverse map */
    uint32_t prev_flags;     /* last tick's flags: the anti-windup freezes read them */
} pfc_lqr_state_t;

/* Integrals and last flags zeroed, allocation back to the nominal map. */
void pfc_lqr_reset(pfc_lqr_state_t *s, const pfc_lqr_params_t *p);
/* New limits after a gain change: the integrals are kept (they hold the disturbance
 * the vehicle is flying against) but re-clamped. */
void pfc_lqr_params_changed(pfc_lqr_state_t *s, const pfc_lqr_params_t *p);
/* One tick of firmware_py.lqr.HoverLQR.update plus the allocation. Returns out->flags.
 * PFC_FLAG_TILT_LIMIT reports the far-target clip of the position error, which is
 * what bounds this regulator's tilt demand. */
uint32_t pfc_lqr_tick(pfc_lqr_state_t *s, const pfc_lqr_params_t *p, const pfc_input_t *in,
                      pfc_output_t *out);

uint32_t pfc_pid_state_size(void);
uint32_t pfc_lqr_state_size(void);

#ifdef __cplusplus
}
#endif
#endif /* PFC_BASE_H */
