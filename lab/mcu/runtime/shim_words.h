/* The part of the shim ABI every word-marshalling shim shares (shim_float.c, shim_pid.c,
 * shim_lqr.c): the state, parameter, input and output structs as statics, shim_info,
 * shim_state, shim_params and shim_tick, which copies the input words in, calls the tick
 * and copies the output words out.  in = the raw words of pfc_input_t, out = those of
 * pfc_output_t; both are all 32-bit fields, so the word image is the same on the host and
 * on Cortex-M (checked through shim_info).  The including file defines SHIM_STATE_T,
 * SHIM_PARAMS_T and SHIM_TICK (the tick function), includes the kernels' header first,
 * and writes its own shim_init. */
#include <stdint.h>

static SHIM_STATE_T g_state;
static SHIM_PARAMS_T g_params;
static pfc_input_t g_in;
static pfc_output_t g_out;

uint32_t shim_info(uint32_t what)
{
    switch (what) {
    case 0: return (uint32_t)sizeof(SHIM_STATE_T);
    case 1: return (uint32_t)(sizeof(pfc_input_t) / 4u);
    case 2: return (uint32_t)(sizeof(pfc_output_t) / 4u);
    case 3: return (uint32_t)sizeof(SHIM_PARAMS_T);
    default: return 0u;
    }
}

void *shim_state(void) { return &g_state; }
void *shim_params(void) { return &g_params; }

void shim_tick(const void *in, void *out)
{
    const uint32_t *src = (const uint32_t *)in;
    uint32_t *dst = (uint32_t *)&g_in;
    for (uint32_t i = 0; i < sizeof(pfc_input_t) / 4u; ++i) dst[i] = src[i];
    (void)SHIM_TICK(&g_state, &g_params, &g_in, &g_out);
    src = (const uint32_t *)&g_out;
    dst = (uint32_t *)out;
    for (uint32_t i = 0; i < sizeof(pfc_output_t) / 4u; ++i) dst[i] = src[i];
}
