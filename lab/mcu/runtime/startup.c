/* Minimal Cortex-M startup for the timing harness: vector table, .data copy,
 * .bss clear, FPU enable.  The emulator calls mcu_runtime_init() the way a
 * reset would, then calls the shim functions directly with AAPCS arguments. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
void shim_init(void);
void Reset_Handler(void);

void mcu_runtime_init(void)
{
#if defined(__ARM_FP)
    /* CPACR: full access to CP10/CP11, or the first VFP instruction faults (NOCP). */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile ("dsb\n\tisb" ::: "memory");
#endif
    for (uint32_t *src = &_sidata, *dst = &_sdata; dst < &_edata;)
        *dst++ = *src++;
    for (uint32_t *dst = &_sbss; dst < &_ebss;)
        *dst++ = 0u;
}

void Reset_Handler(void)
{
    mcu_runtime_init();
    shim_init();
    for (;;)
        __asm volatile ("wfi");
}

__attribute__((section(".isr_vector"), used))
static void (*const vector_table[2])(void) = {
    (void (*)(void))&_estack,
    Reset_Handler,
};
