/* Arithmetic whose bits do not depend on the CPU: the C side of curiotorch/portable.py.
 *
 * The same operations, in the same order, as the torch helpers there (see its docstring and docs/native.md):
 * every product and sum rounded as written (the file is compiled with -ffp-contract=off), so the C kernel
 * and the torch modules give the same bits on every CPU capability and at any batch size.
 * tests/test_portable.py compares both on a sweep of floats, and this table with portable.EXP2_TABLE.
 */
#ifndef CURIOTORCH_PORTABLE_H
#define CURIOTORCH_PORTABLE_H

#include <math.h>
#include <stdint.h>
#include <string.h>

/* bits(2^(i/32)) - i * 2^47 (portable.EXP2_TABLE): adding k * 2^47 to entry k mod 32 gives the bits of 2^(k/32) */
static const uint64_t PORTABLE_EXP2_TABLE[32] = {
    0x3ff0000000000000, 0x3fefd9b0d3158574, 0x3fefb5586cf9890f, 0x3fef9301d0125b51,
    0x3fef72b83c7d517b, 0x3fef54873168b9aa, 0x3fef387a6e756238, 0x3fef1e9df51fdee1,
    0x3fef06fe0a31b715, 0x3feef1a7373aa9cb, 0x3feedea64c123422, 0x3feece086061892d,
    0x3feebfdad5362a27, 0x3feeb42b569d4f82, 0x3feeab07dd485429, 0x3feea47eb03a5585,
    0x3feea09e667f3bcd, 0x3fee9f75e8ec5f74, 0x3feea11473eb0187, 0x3feea589994cce13,
    0x3feeace5422aa0db, 0x3feeb737b0cdc5e5, 0x3feec49182a3f090, 0x3feed503b23e255d,
    0x3feee89f995ad3ad, 0x3feeff76f2fb5e47, 0x3fef199bdd85529c, 0x3fef3720dcef9069,
    0x3fef5818dcfba487, 0x3fef7c97337b9b5f, 0x3fefa4afa2a490da, 0x3fefd0765b6e4540,
};

/* x * 32 / ln 2 = k + r: returns z = x * 32 / ln 2, sets *k (as a double) and *scale = 2^(k/32), exactly */
static inline double portable_reduce(double x, double *k, double *scale) {
    const double z = x * (0x1.71547652b82fep+0 * 32), shifted = z + 0x1.8p52;
    uint64_t ki;
    memcpy(&ki, &shifted, sizeof ki);
    ki -= 0x4338000000000000ull; /* round(z), ties to even */
    const uint64_t bits = PORTABLE_EXP2_TABLE[ki & 31] + ki * (1ull << 47);
    memcpy(scale, &bits, sizeof bits);
    *k = shifted - 0x1.8p52;
    return z;
}

/* e^x in float32: glibc's expf algorithm (portable.exp) */
static inline float portable_expf(float x) {
    double xd = x, k, scale;
    xd = xd < -104.0 ? -104.0 : xd > 89.0 ? 89.0 : xd; /* NaN stays NaN */
    const double z = portable_reduce(xd, &k, &scale), r = z - k;
    const double y = (0x1.c6af84b912394p-20 * r + 0x1.ebfce50fac4f3p-13) * (r * r) + (0x1.62e42ff0c52d6p-6 * r + 1.0);
    return (float)(y * scale);
}

/* e^x in float64 (portable.exp): the same reduction, a degree-6 Taylor polynomial, 0 below 2^-1022 */
static inline double portable_exp(double x) {
    if (x < -708.0) return 0.0;
    if (x > 709.0) return INFINITY;
    double k, scale;
    portable_reduce(x, &k, &scale);
    const double r = x - k * 0x1.62e42fee00000p-6 - k * 0x1.a39ef35793c76p-38;
    double y = 0x1.6c16c16c16c17p-10;
    y = y * r + 0x1.1111111111111p-7;
    y = y * r + 0x1.5555555555555p-5;
    y = y * r + 0x1.5555555555555p-3;
    y = y * r + 0x1.0000000000000p-1;
    y = y * r + 1.0;
    y = y * r + 1.0;
    return y * scale;
}

/* 1 / (1 + e^-x) in float32 (portable.sigmoid) */
static inline float portable_sigmoidf(float x) { return 1.0f / (1.0f + portable_expf(-x)); }

/* tanh x in float32 (portable.tanh): sign(x) (1 - e) / (1 + e), e = e^(-2|x|), or |x| - |x|^3 / 3 below 2^-13 */
static inline float portable_tanhf(float x) {
    const double a = fabs((double)x), e = portable_exp(a * -2.0);
    const double t = a < 0x1p-13 ? a - a * a * a / 3.0 : (1.0 - e) / (1.0 + e);
    return (float)copysign(t, (double)x);
}

/* a * b + c: product and sum in float64, one rounding to float32 (portable.mul_add) */
static inline float portable_mul_addf(float a, float b, float c) { return (float)((double)a * (double)b + (double)c); }

#endif
