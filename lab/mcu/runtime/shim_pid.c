/* Shim for the cascaded-PID baseline (cext/include/pfc_base.h, pfc_pid_tick): the ABI of
 * shim_float.c (shim_words.h).  shim_init does not build parameters: the harness writes the
 * words of cext._kernels.PidKernel.params through shim_params() (the host computes
 * tan(FC_TILT_MAX) at parameter change), then calls shim_init, which resets the state on them. */
#include "pfc_base.h"

#define SHIM_STATE_T pfc_pid_state_t
#define SHIM_PARAMS_T pfc_pid_params_t
#define SHIM_TICK pfc_pid_tick
#include "shim_words.h"

void shim_init(void) { pfc_pid_reset(&g_state, &g_params); }
