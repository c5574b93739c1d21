@ Counting probe: a routine whose instruction mix and cycle cost are known by
@ hand, so the harness's counter can be checked against arithmetic.
@ cnt_probe(n): loop n >= 1 times; returns n.
    .syntax unified
    .thumb
    .text
    .global cnt_probe
    .type cnt_probe, %function
    .align 2
cnt_probe:
    push    {r4, lr}            @ multiple: 1 + 2
    movs    r4, #0              @ alu
1:  adds    r4, r4, #1          @ alu
    ldr     r1, [sp]            @ load: 2
    ldr     r2, [sp, #4]        @ load pipelined: 1
    cmp     r4, r0              @ alu
    bne     1b                  @ branch: 1 (+refill when taken)
    mov     r0, r4              @ alu
    pop     {r4, pc}            @ multiple: 1 + 2, + refill
    .size cnt_probe, . - cnt_probe

#if defined(__ARM_FP)
@ cnt_probe_fp(s0, s1): one of each priced FP class; returns a float in s0.
    .global cnt_probe_fp
    .type cnt_probe_fp, %function
    .align 2
cnt_probe_fp:
    vadd.f32    s2, s0, s1      @ fp_alu
    vmul.f32    s3, s0, s1      @ fp_alu
    vfma.f32    s2, s3, s1      @ fp_mac
    vdiv.f32    s4, s2, s1      @ fp_div
    vsqrt.f32   s5, s4          @ fp_sqrt
    vpush       {s16, s17}      @ fp_multiple: 1 + 2
    vpop        {s16, s17}      @ fp_multiple: 1 + 2
    vmov.f32    s0, s5          @ fp_alu
    bx          lr              @ branch: 1 + refill
    .size cnt_probe_fp, . - cnt_probe_fp

@ cnt_probe_overlap(r0, s0, s1): a VDIV followed by integer work, then an FPU
@ instruction that must wait for the divider.
    .global cnt_probe_overlap
    .type cnt_probe_overlap, %function
    .align 2
cnt_probe_overlap:
    vdiv.f32    s2, s0, s1      @ issue 1, FPU busy for the divide latency
    adds        r0, r0, #1      @ alu, overlaps
    adds        r0, r0, #1      @ alu, overlaps
    adds        r0, r0, #1      @ alu, overlaps
    vmov.f32    s0, s2          @ fp_alu: waits for the divider, then 1
    bx          lr              @ branch: 1 + refill
    .size cnt_probe_overlap, . - cnt_probe_overlap
#endif

@ cnt_probe_agu(r0 = address of a word holding its own address): the load/store
@ timing rules: AGU interlock, no pipelining through an address dependency,
@ one-cycle store, load after a store not pipelined.
    .global cnt_probe_agu
    .type cnt_probe_agu, %function
    .align 2
cnt_probe_agu:
    adds    r1, r0, #0          @ alu 1 (writes r1)
    ldr     r2, [r1]            @ load 2 + 1 (base written by the previous instruction)
    ldr     r3, [r2]            @ load 2 (base is the previous load's result: not pipelined)
    str     r3, [r1]            @ store 1
    ldr     r0, [r1]            @ load 2 (after a store)
    bx      lr                  @ branch 1 + refill
    .size cnt_probe_agu, . - cnt_probe_agu
