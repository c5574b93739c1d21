/* Fixed-point (Q16.16, int32) stand-in of the harness's selftest ADRC kernel, for
 * FPU-less targets: integer only, 64-bit intermediate products (SMULL on an M3),
 * integer square root.  It exercises the fixed-point route of the harness (no
 * soft-float helper may appear) independently of cext's *_q.c kernels. */
#include <stdint.h>

typedef int32_t q16;
#define Q_ONE 65536

static q16 qmul(q16 a, q16 b) { return (q16)(((int64_t)a * b) >> 16); }
static q16 qdiv(q16 a, q16 b) { return b ? (q16)(((int64_t)a * Q_ONE) / b) : 0; }
static q16 qabs(q16 a) { return a < 0 ? -a : a; }
static q16 qsign(q16 a) { return (a > 0) ? Q_ONE : ((a < 0) ? -Q_ONE : 0); }

/* sqrt of a non-negative Q16.16: isqrt(x << 16), bit by bit (no divide). */
q16 stq_sqrt(q16 x)
{
    if (x <= 0) return 0;
    uint64_t v = (uint64_t)(uint32_t)x << 16;
    uint64_t res = 0, bit = (uint64_t)1 << 46;
    while (bit > v) bit >>= 2;
    while (bit) {
        if (v >= res + bit) { v -= res + bit; res = (res >> 1) + bit; }
        else res >>= 1;
        bit >>= 2;
    }
    return (q16)res;
}

q16 stq_fhan(q16 x1, q16 x2, q16 r, q16 h)
{
    q16 d = qmul(r, h), d0 = qmul(h, d), y = x1 + qmul(h, x2), a;
    if (qabs(y) > d0) {
        q16 a0 = stq_sqrt(qmul(d, d) + 8 * qmul(r, qabs(y)));
        a = x2 + qmul((a0 - d) / 2, qsign(y));
    } else {
        a = x2 + qdiv(y, h);
    }
    if (qabs(a) > d) return -qmul(r, qsign(a));
    return -qdiv(qmul(r, a), d);
}

q16 stq_fal_half(q16 e, q16 delta)
{
    if (qabs(e) > delta) return qmul(qsign(e), stq_sqrt(qabs(e)));
    return qdiv(e, stq_sqrt(delta));
}

typedef struct { q16 v1, v2, z1, z2, z3, u; } stq_chan;
typedef struct { stq_chan ch[4]; q16 r0, h0, h, beta1, beta2, beta3, delta, r1, h1, c, umin, umax; } stq_state;

static q16 sat(q16 u, q16 lo, q16 hi) { return u < lo ? lo : (u > hi ? hi : u); }

void stq_tick(stq_state *s, const q16 *ref, const q16 *y, q16 *u)
{
    for (int i = 0; i < 4; ++i) {
        stq_chan *c = &s->ch[i];
        q16 fh = stq_fhan(c->v1 - ref[i], c->v2, s->r0, s->h0);
        c->v1 += qmul(s->h, c->v2);
        c->v2 += qmul(s->h, fh);
        q16 e = c->z1 - y[i];
        q16 fe = stq_fal_half(e, s->delta);
        c->z1 += qmul(s->h, c->z2 - qmul(s->beta1, e));
        c->z2 += qmul(s->h, c->z3 - qmul(s->beta2, fe) + c->u);
        c->z3 += qmul(s->h, -qmul(s->beta3, fe));
        q16 u0 = -stq_fhan(c->z1 - c->v1, qmul(s->c, c->z2 - c->v2), s->r1, s->h1);
        c->u = sat(u0 - c->z3, s->umin, s->umax);
        u[i] = c->u;
    }
}

static stq_state g_state;

uint32_t shim_info(uint32_t what)
{
    switch (what) {
    case 0: return (uint32_t)sizeof(stq_state);
    case 1: return 8u;
    case 2: return 4u;
    default: return 0u;
    }
}

void shim_init(void)
{
    for (int i = 0; i < 4; ++i) {
        stq_chan *c = &g_state.ch[i];
        c->v1 = c->v2 = c->z1 = c->z2 = c->z3 = c->u = 0;
    }
    g_state.r0 = 40 * Q_ONE; g_state.h0 = 66; g_state.h = 66;          /* h ~ 0.001 */
    g_state.beta1 = 100 * Q_ONE; g_state.beta2 = 300 * Q_ONE; g_state.beta3 = 1000 * Q_ONE;
    g_state.delta = 655; g_state.r1 = 20 * Q_ONE; g_state.h1 = 655; g_state.c = Q_ONE / 2;
    g_state.umin = -10 * Q_ONE; g_state.umax = 10 * Q_ONE;
}

void *shim_state(void) { return &g_state; }
void shim_tick(const void *in, void *out)
{
    const q16 *v = (const q16 *)in;
    stq_tick(&g_state, v, v + 4, (q16 *)out);
}
