/* Shim for the onboard state estimator (cext/include/pfc_est.h), the same ABI as
 * shim_float.c so the emulator and ctypes drive it alike.
 *   in  = time_usec (2 words, low first), the 19 floats of pfc_sens_t, updated (22 words)
 *   out = the 33 words of pfc_est_output_t, then the heavy job the tick ran (34 words)
 * Every field is a 32-bit word, so the images are the same on the host and on Cortex-M.
 * shim_est_type(t) selects EST_TYPE (0 EKF, 1 CF) for the next shim_init, which resets
 * the parameters to pfc_est_params_default and the state (pfc_est_reset); shim_est_ptr
 * gives the harness the fields it forces for the worst-path bound (lab/mcu/estimator.py). */
#include <stdint.h>
#include "pfc_est.h"

static pfc_est_state_t g_state;
static pfc_est_params_t g_params;
static pfc_sens_t g_in;
static pfc_est_output_t g_out;
static uint32_t g_type;

uint32_t shim_info(uint32_t what)
{
    switch (what) {
    case 0: return (uint32_t)sizeof(pfc_est_state_t);
    case 1: return 2u + (uint32_t)(sizeof(pfc_sens_t) / 4u);
    case 2: return (uint32_t)(sizeof(pfc_est_output_t) / 4u) + 1u;
    case 3: return (uint32_t)sizeof(pfc_est_params_t);
    default: return 0u;
    }
}

void shim_est_type(uint32_t type) { g_type = type; }

void shim_init(void)
{
    pfc_est_params_default(&g_params);
    g_params.type = (float)g_type;
    pfc_est_reset(&g_state, &g_params);
}

void *shim_state(void) { return &g_state; }
void *shim_params(void) { return &g_params; }

/* 0: the covariance P, 1: the velocity v, 2: the live parameter `type` */
void *shim_est_ptr(uint32_t which)
{
    switch (which) {
    case 0: return g_state.P;
    case 1: return g_state.v;
    case 2: return &g_params.type;
    default: return 0;
    }
}

void shim_tick(const void *in, void *out)
{
    const uint32_t *src = (const uint32_t *)in;
    uint64_t t = (uint64_t)src[0] | ((uint64_t)src[1] << 32);
    uint32_t *dst = (uint32_t *)&g_in;
    for (uint32_t i = 0; i < sizeof(pfc_sens_t) / 4u; ++i) dst[i] = src[2 + i];
    (void)pfc_est_step(&g_state, &g_params, t, &g_in, &g_out);
    src = (const uint32_t *)&g_out;
    dst = (uint32_t *)out;
    for (uint32_t i = 0; i < sizeof(pfc_est_output_t) / 4u; ++i) dst[i] = src[i];
    dst[sizeof(pfc_est_output_t) / 4u] = (uint32_t)g_state.job;
}
