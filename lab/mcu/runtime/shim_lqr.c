/* Shim for the hover-LQR baseline (LQI) (cext/include/pfc_base.h, pfc_lqr_tick): the ABI of
 * shim_float.c (shim_words.h).  shim_init does not build parameters: the harness writes the
 * words of cext._kernels.LqrKernel.params through shim_params() (K and K_i come from the
 * Riccati equation solved on the host), then calls shim_init, which resets the state on them. */
#include "pfc_base.h"

#define SHIM_STATE_T pfc_lqr_state_t
#define SHIM_PARAMS_T pfc_lqr_params_t
#define SHIM_TICK pfc_lqr_tick
#include "shim_words.h"

void shim_init(void) { pfc_lqr_reset(&g_state, &g_params); }
