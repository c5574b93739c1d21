/* Shim for the cascaded-PID baseline (cext/include/pfc_base.h, pfc_pid_tick): the ABI of
 * shim_float.c.  in = the raw words of pfc_input_t, out = those of pfc_output_t (all
 * 32-bit fields: the same image on the host and on Cortex-M, checked through shim_info).
 * shim_init does not build parameters: the harness writes the words of
 * cext._kernels.PidKernel.params through shim_params() (the host computes tan(FC_TILT_MAX)
 * at parameter change), then calls shim_init, which resets the state on them. */
#include <stdint.h>
#include "pfc_base.h"

static pfc_pid_state_t g_state;
static pfc_pid_params_t g_params;
static pfc_input_t g_in;
static pfc_output_t g_out;

uint32_t shim_info(uint32_t what)
{
    switch (what) {
    case 0: return (uint32_t)sizeof(pfc_pid_state_t);
    case 1: return (uint32_t)(sizeof(pfc_input_t) / 4u);
    case 2: return (uint32_t)(sizeof(pfc_output_t) / 4u);
    case 3: return (uint32_t)sizeof(pfc_pid_params_t);
    default: return 0u;
    }
}

void shim_init(void) { pfc_pid_reset(&g_state, &g_params); }

void *shim_state(void) { return &g_state; }
void *shim_params(void) { return &g_params; }

void shim_tick(const void *in, void *out)
{
    const uint32_t *src = (const uint32_t *)in;
    uint32_t *dst = (uint32_t *)&g_in;
    for (uint32_t i = 0; i < sizeof(pfc_input_t) / 4u; ++i) dst[i] = src[i];
    (void)pfc_pid_tick(&g_state, &g_params, &g_in, &g_out);
    src = (const uint32_t *)&g_out;
    dst = (uint32_t *)out;
    for (uint32_t i = 0; i < sizeof(pfc_output_t) / 4u; ++i) dst[i] = src[i];
}
