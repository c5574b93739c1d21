/* Shim for the fixed-point kernels (cext/include/pfc_q.h).  in/out = raw words of
 * pfc_input_q_t / pfc_output_q_t (all int32).  The Q parameters are converted from
 * the paper preset at init with pfc_params_to_q (float; on an FPU-less MCU that is
 * software float at boot, never in the tick - the harness checks the tick).
 * shim_in_to_q / shim_out_from_q are host-side helpers for the harness's inputs. */
#include <stdint.h>
#include "pfc.h"
#include "pfc_q.h"

static pfc_state_q_t g_state;
static pfc_params_q_t g_params;
static pfc_input_q_t g_in;
static pfc_output_q_t g_out;

uint32_t shim_info(uint32_t what)
{
    switch (what) {
    case 0: return (uint32_t)sizeof(pfc_state_q_t);
    case 1: return (uint32_t)(sizeof(pfc_input_q_t) / 4u);
    case 2: return (uint32_t)(sizeof(pfc_output_q_t) / 4u);
    case 3: return (uint32_t)sizeof(pfc_params_q_t);
    default: return 0u;
    }
}

void shim_init(void)
{
    pfc_params_t p;
    pfc_params_paper(&p);
    (void)pfc_params_to_q(&p, &g_params);
    pfc_ctrl_reset_q(&g_state, &g_params);
}

void *shim_state(void) { return &g_state; }

void shim_tick(const void *in, void *out)
{
    const uint32_t *src = (const uint32_t *)in;
    uint32_t *dst = (uint32_t *)&g_in;
    for (uint32_t i = 0; i < sizeof(pfc_input_q_t) / 4u; ++i) dst[i] = src[i];
    (void)pfc_tick_q(&g_state, &g_params, &g_in, &g_out);
    src = (const uint32_t *)&g_out;
    dst = (uint32_t *)out;
    for (uint32_t i = 0; i < sizeof(pfc_output_q_t) / 4u; ++i) dst[i] = src[i];
}

/* Arguments for direct calls of the leaf kernels (worst-path forcing):
 * 0..5 &ch[i].td, 10..15 &ch[i].nl, 20..25 &ch[i].fal, 30 &params, 31 &state.inv */
void *shim_q_arg(uint32_t which)
{
    if (which < 6u) return &g_params.ch[which].td;
    if (which >= 10u && which < 16u) return &g_params.ch[which - 10u].nl;
    if (which >= 20u && which < 26u) return &g_params.ch[which - 20u].fal;
    if (which == 30u) return &g_params;
    if (which == 31u) return g_state.inv;
    return 0;
}

/* host-side conversions (float <-> Q) for building inputs and reading outputs */
void shim_in_to_q(const void *in_float, void *in_q)
{
    pfc_input_to_q((const pfc_input_t *)in_float, (pfc_input_q_t *)in_q);
}
void shim_out_from_q(const void *out_q, void *out_float)
{
    pfc_output_from_q((const pfc_output_q_t *)out_q, (pfc_output_t *)out_float);
}
