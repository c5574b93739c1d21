/* Stand-in control kernel for the timing harness's own tests: a four-channel
 * ADRC (TD + ESO + NLSEF, Han's fhan and fal) written the way the real kernels
 * must be written for an MCU: float32 only, sqrtf/fabsf only, state owned by
 * the caller.  It lets the harness be tested independently of cext/. */
#include <math.h>
#include <stdint.h>

typedef struct {
    float v1, v2;           /* tracking differentiator */
    float z1, z2, z3;       /* extended state observer */
    float u;                /* last control */
} st_chan;

typedef struct {
    st_chan ch[4];
    float r0, h0;           /* TD speed factor and step */
    float beta1, beta2, beta3, delta, b0;
    float r1, h1, c;        /* NLSEF */
    float umin, umax, h;
} st_state;

static float st_sign(float x) { return (x > 0.0f) ? 1.0f : ((x < 0.0f) ? -1.0f : 0.0f); }

/* Han (2009) fhan: time-optimal synthesis function. */
float st_fhan(float x1, float x2, float r, float h)
{
    float d = r * h;
    float d0 = h * d;
    float y = x1 + h * x2;
    float a;
    if (fabsf(y) > d0) {
        float a0 = sqrtf(d * d + 8.0f * r * fabsf(y));
        a = x2 + 0.5f * (a0 - d) * st_sign(y);
    } else {
        a = x2 + y / h;
    }
    if (fabsf(a) > d)
        return -r * st_sign(a);
    return -r * a / d;
}

/* fal(e, 0.5, delta) with the power written as sqrtf. */
float st_fal_half(float e, float delta)
{
    if (fabsf(e) > delta)
        return st_sign(e) * sqrtf(fabsf(e));
    return e / sqrtf(delta);
}

/* fal(e, 0.25, delta): |e|^0.25 = sqrt(sqrt(|e|)). */
float st_fal_quarter(float e, float delta)
{
    if (fabsf(e) > delta)
        return st_sign(e) * sqrtf(sqrtf(fabsf(e)));
    return e / (sqrtf(delta) * sqrtf(sqrtf(delta)));   /* delta^0.75 */
}

static float st_sat(float u, float lo, float hi) { return u < lo ? lo : (u > hi ? hi : u); }

void st_init(st_state *s)
{
    for (int i = 0; i < 4; ++i) {
        st_chan *c = &s->ch[i];
        c->v1 = c->v2 = c->z1 = c->z2 = c->z3 = c->u = 0.0f;
    }
    s->r0 = 40.0f; s->h0 = 0.001f; s->h = 0.001f;
    s->beta1 = 100.0f; s->beta2 = 300.0f; s->beta3 = 1000.0f; s->delta = 0.01f; s->b0 = 1.0f;
    s->r1 = 20.0f; s->h1 = 0.01f; s->c = 0.5f;
    s->umin = -10.0f; s->umax = 10.0f;
}

/* One tick: ref[4] set points, y[4] measurements, u[4] controls out. */
void st_tick(st_state *s, const float *ref, const float *y, float *u)
{
    for (int i = 0; i < 4; ++i) {
        st_chan *c = &s->ch[i];
        float fh = st_fhan(c->v1 - ref[i], c->v2, s->r0, s->h0);
        c->v1 += s->h * c->v2;
        c->v2 += s->h * fh;
        float e = c->z1 - y[i];
        float fe = st_fal_half(e, s->delta);
        float fe1 = st_fal_quarter(e, s->delta);
        c->z1 += s->h * (c->z2 - s->beta1 * e);
        c->z2 += s->h * (c->z3 - s->beta2 * fe + s->b0 * c->u);
        c->z3 += s->h * (-s->beta3 * fe1);
        float u0 = -st_fhan(c->z1 - c->v1, s->c * (c->z2 - c->v2), s->r1, s->h1);
        c->u = st_sat(u0 - c->z3 / s->b0, s->umin, s->umax);
        u[i] = c->u;
    }
}

/* ---- uniform shim ABI (see prunefc/mcu/build.py) ---- */
static st_state g_state;

uint32_t shim_info(uint32_t what)
{
    switch (what) {
    case 0: return (uint32_t)sizeof(st_state);   /* state bytes */
    case 1: return 8u;                            /* words in */
    case 2: return 4u;                            /* words out */
    default: return 0u;
    }
}
void shim_init(void) { st_init(&g_state); }
void *shim_state(void) { return &g_state; }
void shim_tick(const float *in, float *out) { st_tick(&g_state, in, in + 4, out); }
