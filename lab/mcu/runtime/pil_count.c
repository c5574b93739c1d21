/* Host-side cycle counter of the processor-in-the-loop backend (lab/mcu/pil.py).
 *
 * Built for the host (cc -O2 -shared) and loaded with ctypes; never cross-compiled.
 *
 * pil_tick runs one shim_tick through unicorn's C API.  pil_on_block is a unicorn
 * UC_HOOK_BLOCK callback registered natively (uc_hook_add with this function's
 * address), so executing a block costs one C call and no Python.  It appends
 * (address, size) to a trace buffer.
 *
 * pil_price walks one call's trace with a per-block cost table built in Python from
 * the image's decoded instructions (lab.mcu.isa.block_cost and stream, the very
 * pricing lab.mcu.emulator.Counter uses), so a block costs two table reads here:
 *
 *   slot[(address - base) / 2] -> block id, or -1 for a block never priced
 *   rec[id * stride + 0]       -> the block's size in bytes (a second translation of
 *                                 the same start address with another size is a miss)
 *   rec[id * stride + 1]       -> fall-through address (taken = next block elsewhere)
 *   rec[id * stride + 2 + 4 r + 2 t + 0] -> cycles of the block entered with the FPU
 *                                 busy for r more cycles (VDIV/VSQRT beside the
 *                                 pipeline), t = final branch taken
 *   rec[id * stride + 2 + 4 r + 2 t + 1] -> the FPU's remaining busy cycles after it
 *
 * Only blocks from the counted function's entry (reached by a call) up to its return
 * count, as in Counter.profile with the tick on the shadow stack.
 */
#include <stddef.h>
#include <stdint.h>

typedef struct {
    uint32_t *trace;     /* pairs (address, size) */
    uint32_t cap;        /* capacity in pairs */
    uint32_t n;          /* pairs recorded */
    uint32_t overflow;   /* blocks that did not fit */
    uint32_t pad;
} pil_trace_t;

void pil_on_block(void *uc, uint64_t address, uint32_t size, void *user)
{
    pil_trace_t *t = (pil_trace_t *)user;
    (void)uc;
    if (size == 0u) return;               /* Counter.profile drops empty blocks too */
    if (t->n < t->cap) {
        t->trace[2u * t->n] = (uint32_t)address;
        t->trace[2u * t->n + 1u] = size;
        t->n++;
    } else {
        t->overflow++;
    }
}

void *pil_on_block_address(void) { return (void *)&pil_on_block; }

typedef struct {
    const int32_t *slot;
    const int32_t *rec;
    uint32_t nslots, base, stride, rmax, entry, pad;
} pil_table_t;

/* One shim_tick(in, out) through unicorn's C API (the function pointers come from the
 * Python binding's own libunicorn), so a tick is one ctypes call instead of a dozen
 * binding calls: input words into the scratch buffer, r0/r1/SP/LR, run to the magic
 * return address, output words and the kernel's state struct back. */
typedef struct {
    void *uc;
    int (*reg_write)(void *uc, int regid, const void *value);
    int (*emu_start)(void *uc, uint64_t begin, uint64_t until, uint64_t timeout, size_t count);
    int (*mem_write)(void *uc, uint64_t address, const void *bytes, uint64_t size);
    int (*mem_read)(void *uc, uint64_t address, void *bytes, uint64_t size);
    int32_t reg_r0, reg_r1, reg_sp, reg_lr;
    uint32_t entry, until, stack_top;
    uint32_t in_addr, out_addr, state_addr;
    uint32_t in_bytes, out_bytes, state_bytes;
} pil_call_t;

int pil_tick(const pil_call_t *c, pil_trace_t *t, const void *in, void *out, void *state)
{
    int err;
    uint32_t r0 = c->in_addr, r1 = c->out_addr, sp = c->stack_top, lr = c->until | 1u;
    t->n = 0;
    t->overflow = 0;
    if ((err = c->mem_write(c->uc, c->in_addr, in, c->in_bytes)) != 0) return err;
    if ((err = c->reg_write(c->uc, c->reg_r0, &r0)) != 0) return err;
    if ((err = c->reg_write(c->uc, c->reg_r1, &r1)) != 0) return err;
    if ((err = c->reg_write(c->uc, c->reg_sp, &sp)) != 0) return err;
    if ((err = c->reg_write(c->uc, c->reg_lr, &lr)) != 0) return err;
    if ((err = c->emu_start(c->uc, c->entry | 1u, c->until, 0, 0)) != 0) return err;
    if ((err = c->mem_read(c->uc, c->out_addr, out, c->out_bytes)) != 0) return err;
    if (state && (err = c->mem_read(c->uc, c->state_addr, state, c->state_bytes)) != 0) return err;
    return 0;
}

/* Returns the cycles spent inside the counted function, or -(i + 1) when block i of
 * the trace has no (matching) table entry; out[0] = blocks counted, out[1] = taken
 * control transfers counted (the refill-penalty sensitivity). */
int64_t pil_price(const pil_trace_t *t, const pil_table_t *tb, int64_t *out)
{
    const int32_t *slot = tb->slot, *rec = tb->rec;
    const uint32_t nslots = tb->nslots, base = tb->base, stride = tb->stride, rmax = tb->rmax,
                   entry = tb->entry;
    int64_t total = 0, blocks = 0, taken_n = 0;
    int inside = 0, done = 0;
    uint32_t ret = 0xFFFFFFFFu, r = 0;
    int32_t prev = -1;
    for (uint32_t i = 0; i < t->n; ++i) {
        uint32_t a = t->trace[2u * i], s = t->trace[2u * i + 1u];
        uint32_t k = (a - base) >> 1;
        if (a < base || k >= nslots) return -(int64_t)i - 1;
        int32_t id = slot[k];
        if (id < 0 || (uint32_t)rec[(int64_t)id * stride] != s) return -(int64_t)i - 1;
        const int32_t *b = rec + (int64_t)id * stride;
        /* the transfer that led here: the call into the counted function, or its return */
        if (!inside && !done && a == entry && prev >= 0) {
            inside = 1;
            ret = (uint32_t)rec[(int64_t)prev * stride + 1];
        } else if (inside && a == ret) {
            inside = 0;
            done = 1;
        }
        uint32_t next = i + 1u < t->n ? t->trace[2u * (i + 1u)] : 0xFFFFFFFFu;
        uint32_t tk = next != (uint32_t)b[1];
        if (r > rmax) r = rmax;           /* cannot happen: the table is built for every r */
        const int32_t *c = b + 2 + 4u * r + 2u * tk;
        if (inside) {
            total += c[0];
            blocks++;
            taken_n += tk;
        }
        r = (uint32_t)c[1];
        prev = id;
    }
    out[0] = blocks;
    out[1] = taken_n;
    return total;
}

/* pil_tick then pil_price: one C call per tick in the steady state.  Returns the
 * cycles, a negative value when a block is missing from the table (price again after
 * filling it), or INT64_MIN with res[2] = unicorn's error. */
int64_t pil_tick_priced(const pil_call_t *c, pil_trace_t *t, const pil_table_t *tb, const void *in,
                        void *out, void *state, int64_t *res)
{
    int err = pil_tick(c, t, in, out, state);
    res[2] = err;
    if (err) return INT64_MIN;
    return pil_price(t, tb, res);
}
