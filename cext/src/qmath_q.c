/*
 * qmath_q.c -- integer square root and fixed-point trigonometry (no float).
 *
 * sin/cos: Q24 angle, reduction by pi/2 with the quadrant from a Q48 product,
 * remainder in Q30, Taylor polynomials to r^9 / r^10 evaluated in Q30 with
 * 64-bit products.  atan2: ratio in Q30 by one 64-bit division, pi/6 shift
 * above tan(pi/12), Taylor to t^11.  asin(x) = atan2(x, sqrt((1-x)(1+x))).
 * Bounds (tests/cext/test_kernels_fixed.py): sin/cos <= 4e-9 + Q30 rounding,
 * atan2/asin <= 1.2e-7 rad (dominated by the Q24 output step of 6e-8).
 */
#include "pfc_q.h"

/* constants written as integers so that no floating literal appears */
#define PIO2_Q30      1686629713LL      /* pi/2 */
#define PI_Q30        3373259426LL
#define PIO6_Q30      562209904LL       /* pi/6 */
#define TWO_OVER_PI_Q24 10680707LL      /* 2/pi */
#define TAN_PI12_Q30  287708255LL       /* tan(pi/12) */
#define SQRT3_Q30     1859775393LL      /* sqrt(3) */

/* floor(sqrt(x)) with 32-bit operations only: two result bits per step */
static uint32_t isqrt32(uint32_t x)
{
    uint32_t res = 0, bit = (uint32_t)1 << 30;
    while (bit > x) bit >>= 2;
    while (bit) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    return res;
}

/* floor(sqrt(v)), exact.  Below 2^32 the 32-bit digit loop; above, the top 32 bits
 * (an even shift 2k) give an estimate r0 <= sqrt(v) within 2^k, one Newton step
 * (which never lands below floor(sqrt(v))) and at most a couple of decrements.
 * A 32-bit CPU then runs 16 cheap steps and one 64/32 division instead of up to
 * 32 steps on 64-bit values. */
uint32_t pfc_isqrt64(uint64_t v)
{
    uint32_t hi = (uint32_t)(v >> 32);
    if (hi == 0) return isqrt32((uint32_t)v);
    int nb = 32;                       /* number of significant bits of v */
    while (hi) { ++nb; hi >>= 1; }
    int k = (nb - 31) >> 1;            /* v >> 2k has at most 32 bits */
    uint64_t r = (uint64_t)isqrt32((uint32_t)(v >> (2 * k))) << k;
    if (r == 0) r = 1;
    r = (r + v / r) >> 1;
    if (r > 0xFFFFFFFFu) r = 0xFFFFFFFFu;
    while (r * r > v) --r;
    return (uint32_t)r;
}

int32_t pfc_q_sqrt(int32_t a, int fb)
{
    if (a <= 0) return 0;
    return (int32_t)pfc_isqrt64((uint64_t)a << fb);
}

/* Q30 multiply of two Q30 values */
static inline int64_t m30(int64_t a, int64_t b) { return (a * b + ((int64_t)1 << 29)) >> 30; }

void pfc_sincos_q(int32_t x, int32_t *s_out, int32_t *c_out)
{
    int64_t k = ((int64_t)x * TWO_OVER_PI_Q24 + ((int64_t)1 << 47)) >> 48;
    int64_t r = ((int64_t)x << (PFC_QT - PFC_QA)) - k * PIO2_Q30;      /* Q30, |r| <= pi/4 */
    int64_t r2 = m30(r, r);
    /* sin r = r (1 + r2 (-1/6 + r2 (1/120 + r2 (-1/5040 + r2/362880)))) */
    int64_t p = 2959LL;                       /* 1/9!  in Q30 */
    p = -213044LL + m30(p, r2);               /* -1/7! */
    p = 8947849LL + m30(p, r2);               /* 1/5!  */
    p = -178956971LL + m30(p, r2);            /* -1/3! */
    int64_t sr = r + m30(r, m30(p, r2));
    /* cos r = 1 + r2 (-1/2 + r2 (1/24 + r2 (-1/720 + r2 (1/40320 - r2/3628800)))) */
    int64_t q = -296LL;                       /* -1/10! */
    q = 26631LL + m30(q, r2);                 /* 1/8!  */
    q = -1491308LL + m30(q, r2);              /* -1/6! */
    q = 44739243LL + m30(q, r2);              /* 1/4!  */
    q = -536870912LL + m30(q, r2);            /* -1/2  */
    int64_t cr = ((int64_t)1 << 30) + m30(q, r2);
    int64_t s, c;
    switch ((int)(k & 3)) {
    case 0:  s = sr;  c = cr;  break;
    case 1:  s = cr;  c = -sr; break;
    case 2:  s = -sr; c = -cr; break;
    default: s = -cr; c = sr;  break;
    }
    *s_out = pfc_q_sat(s);
    *c_out = pfc_q_sat(c);
}

/* atan of t in [0, 1] (Q30) -> Q30 */
static int64_t atan_unit_q(int64_t t)
{
    int64_t base = 0;
    if (t > TAN_PI12_Q30) {
        t = ((m30(SQRT3_Q30, t) - ((int64_t)1 << 30)) << 30) / (t + SQRT3_Q30);
        base = PIO6_Q30;
    }
    int64_t t2 = m30(t, t);
    int64_t p = -97612893LL;                  /* -1/11 */
    p = 119304647LL + m30(p, t2);             /* 1/9 */
    p = -153391689LL + m30(p, t2);            /* -1/7 */
    p = 214748365LL + m30(p, t2);             /* 1/5 */
    p = -357913941LL + m30(p, t2);            /* -1/3 */
    return base + t + m30(t, m30(p, t2));
}

int32_t pfc_atan2_q(int32_t y, int32_t x)
{
    int64_t ax = (x < 0) ? -(int64_t)x : x, ay = (y < 0) ? -(int64_t)y : y, a;
    if (ax == 0 && ay == 0) return 0;
    if (ay <= ax) a = atan_unit_q((ay << 30) / ax);
    else a = PIO2_Q30 - atan_unit_q((ax << 30) / ay);
    if (x < 0) a = PI_Q30 - a;
    if (y < 0) a = -a;
    return (int32_t)pfc_q_shr(a, PFC_QT - PFC_QA);
}

int32_t pfc_asin_q(int32_t x)
{
    int64_t one = (int64_t)1 << 30;
    int64_t v = x;
    if (v > one) v = one;
    if (v < -one) v = -one;
    uint64_t c2 = (uint64_t)((one - v) * (one + v));      /* Q60 */
    int32_t c = (int32_t)pfc_isqrt64(c2);                  /* Q30 */
    return pfc_atan2_q((int32_t)v, c);
}

int32_t pfc_wrap_pi_q(int32_t x)
{
    if (x >= PFC_Q_PI_A) return x - PFC_Q_2PI_A;
    if (x < -PFC_Q_PI_A) return x + PFC_Q_2PI_A;
    return x;
}
