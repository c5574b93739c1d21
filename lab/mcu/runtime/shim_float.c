/* Shim for the float32 kernels (cext/include/pfc.h): one fixed ABI for the
 * emulator and for the host library (shim_words.h). */
#include "pfc.h"

#define SHIM_STATE_T pfc_state_t
#define SHIM_PARAMS_T pfc_params_t
#define SHIM_TICK pfc_tick
#include "shim_words.h"

void shim_init(void)
{
    pfc_params_paper(&g_params);
    pfc_ctrl_reset(&g_state, &g_params);
}
