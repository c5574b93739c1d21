/*
 * trig.c -- sin, cos, atan, atan2, asin for the float32 build without libm.
 *
 * sin/cos: Cody-Waite reduction by pi/2 (pi/2 split into an 8-bit head, exact
 * for |k| < 2^15, and a tail), then Taylor polynomials on [-pi/4, pi/4] whose
 * truncation error (< 2e-9) is far below float32 rounding.
 * atan: reduced to [0, 1] by 1/x, then to [0, tan(pi/12)] by the pi/6 shift,
 * Taylor to t^11 (truncation < 3e-9).  asin(x) = atan2(x, sqrt((1-x)(1+x))).
 * Measured bounds (tests/cext/test_kernels.py): |err| <= 6e-7 abs on |x| <= 100 rad
 * for sin/cos, <= 4e-7 rad for atan2/asin.  Valid domain of sin/cos: |x| < 3e4.
 */
#include "pfc.h"

#define PIO2_HI 1.5703125f               /* 201/128, exact */
#define PIO2_LO 4.83826794896619e-4f     /* pi/2 - PIO2_HI */
#define TWO_OVER_PI 0.636619772367581f
#define PI_OVER_6 0.523598775598299f
#define TAN_PI_12 0.267949192431123f
#define SQRT3 1.73205080756888f

static float sin_poly(float r)
{
    float r2 = r * r;
    float p = 2.75573192e-6f;               /* 1/9! */
    p = p * r2 - 1.98412698e-4f;            /* 1/7! */
    p = p * r2 + 8.33333333e-3f;            /* 1/5! */
    p = p * r2 - 1.66666667e-1f;            /* 1/3! */
    return r + r * r2 * p;
}

static float cos_poly(float r)
{
    float r2 = r * r;
    float p = -2.75573192e-7f;              /* 1/10! */
    p = p * r2 + 2.48015873e-5f;            /* 1/8! */
    p = p * r2 - 1.38888889e-3f;            /* 1/6! */
    p = p * r2 + 4.16666667e-2f;            /* 1/4! */
    p = p * r2 - 0.5f;
    return 1.0f + r2 * p;
}

void pfc_sincosf(float x, float *s, float *c)
{
    float fk = x * TWO_OVER_PI;
    int32_t k = (int32_t)(fk + (fk >= 0.0f ? 0.5f : -0.5f));
    float kf = (float)k;
    float r = (x - kf * PIO2_HI) - kf * PIO2_LO;
    float sr = sin_poly(r), cr = cos_poly(r);
    switch (k & 3) {
    case 0:  *s = sr;  *c = cr;  break;
    case 1:  *s = cr;  *c = -sr; break;
    case 2:  *s = -sr; *c = -cr; break;
    default: *s = -cr; *c = sr;  break;
    }
}

float pfc_sinf(float x) { float s, c; pfc_sincosf(x, &s, &c); return s; }
float pfc_cosf(float x) { float s, c; pfc_sincosf(x, &s, &c); return c; }

/* atan on t in [0, 1] */
static float atan_unit(float t)
{
    float base = 0.0f;
    if (t > TAN_PI_12) {                    /* atan t = pi/6 + atan((sqrt3 t - 1)/(t + sqrt3)) */
        t = (SQRT3 * t - 1.0f) / (t + SQRT3);
        base = PI_OVER_6;
    }
    float t2 = t * t;
    float p = -1.0f / 11.0f;
    p = p * t2 + 1.0f / 9.0f;
    p = p * t2 - 1.0f / 7.0f;
    p = p * t2 + 1.0f / 5.0f;
    p = p * t2 - 1.0f / 3.0f;
    return base + (t + t * t2 * p);
}

float pfc_atanf(float x)
{
    float ax = pfc_fabsf(x), a;
    if (ax > 1.0f) a = PFC_HALF_PI - atan_unit(1.0f / ax);
    else a = atan_unit(ax);
    return x < 0.0f ? -a : a;
}

float pfc_atan2f(float y, float x)
{
    float ax = pfc_fabsf(x), ay = pfc_fabsf(y), a;
    if (ax == 0.0f && ay == 0.0f) return 0.0f;
    if (ay <= ax) a = atan_unit(ay / ax);
    else a = PFC_HALF_PI - atan_unit(ax / ay);
    if (x < 0.0f) a = PFC_PI - a;
    return y < 0.0f ? -a : a;
}

float pfc_asinf(float x)
{
    if (x > 1.0f) x = 1.0f;
    if (x < -1.0f) x = -1.0f;
    return pfc_atan2f(x, pfc_sqrtf((1.0f - x) * (1.0f + x)));
}

float pfc_wrap_pi(float x)
{
    if (x >= PFC_PI) x -= PFC_TWO_PI;
    else if (x < -PFC_PI) x += PFC_TWO_PI;
    return x;
}
