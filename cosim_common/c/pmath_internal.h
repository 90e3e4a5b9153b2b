/*
 * pmath_internal.h -- portable, bit-reproducible asin, log, exp, expm1, sin, cos.
 *
 * A transcription of Sun's fdlibm 5.3 as kept in FreeBSD lib/msun/src and in
 * JuliaMath/openlibm src/ (read at openlibm commit
 * 82e90aef0657289192efe77be89791c07dea0775): e_asin.c, e_log.c, e_exp.c,
 * s_expm1.c, k_sin.c, k_cos.c, s_sin.c, s_cos.c, e_rem_pio2.c (with Bruce D.
 * Evans's optimisations, FreeBSD r1.22), k_rem_pio2.c, and the helpers
 * s_scalbn.c and s_floor.c.  The algorithms, the branch thresholds and every
 * coefficient are fdlibm's, with the hexadecimal bit patterns fdlibm gives
 * for them repeated beside each constant.
 *
 * What changed, and why (none of it changes a finite result):
 *   - the word access macros (GET_HIGH_WORD, ...) are functions that memcpy
 *     the double into a uint64_t (no union punning), and signed/unsigned
 *     conversions and shifts of negative values, which C99 leaves
 *     implementation-defined or undefined, are written as well-defined
 *     arithmetic;
 *   - NaN inputs return the input NaN with its quiet bit set, and invalid
 *     operations (asin(|x|>1), log(x<0), sin/cos(+-inf)) return the one
 *     default NaN 0x7ff8000000000000, built from its bits: the hardware's own
 *     default NaN differs (x86 produces 0xfff8..., aarch64 0x7ff8...), and the
 *     point of this file is one bit pattern everywhere;
 *   - overflow and underflow results (+inf, +0, -1 for expm1) are returned
 *     as constants instead of fdlibm's huge*huge and tiny*tiny, whose only
 *     purpose is to raise the floating-point exception flags (the flags are
 *     not a goal here; the values are the same);
 *   - __kernel_rem_pio2 keeps only its double-precision (prec = 1) path and
 *     the 66-entry 2/pi table that path needs (the extra entries in fdlibm are
 *     for long double exponents);
 *   - scalbn/floor, which __kernel_rem_pio2 calls, are fdlibm's own
 *     bit-twiddling versions, so nothing comes from the platform's libm.
 *     The only <math.h> function used is sqrt (correctly rounded by IEEE 754).
 *
 * Requirements on the compiler (all the project's builds satisfy them):
 * double is IEEE 754 binary64 evaluated in double (FLT_EVAL_METHOD 0: SSE2
 * on x86_64, the aarch64 FPU; no x87), round-to-nearest, no contraction of
 * a*b+c into FMA (-ffp-contract=off), no value-changing optimisations
 * (-fno-fast-math).  Build flags of the project:
 *     -std=c99 -O2 -ffp-contract=off -fno-fast-math -fno-math-errno
 *
 * ---------------------------------------------------------------------------
 * The fdlibm sources carry this notice, which is preserved here as it asks:
 *
 * ====================================================
 * Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
 *
 * Developed at SunSoft, a Sun Microsystems, Inc. business.
 * Permission to use, copy, modify, and distribute this
 * software is freely granted, provided that this notice
 * is preserved.
 * ====================================================
 *
 * and e_exp.c (version 1.6 04/04/22):
 *
 * ====================================================
 * Copyright (C) 2004 by Sun Microsystems, Inc. All rights reserved.
 *
 * Permission to use, copy, modify, and distribute this
 * software is freely granted, provided that this notice
 * is preserved.
 * ====================================================
 *
 * e_rem_pio2.c: "Optimized by Bruce D. Evans."
 * ---------------------------------------------------------------------------
 */
#ifndef PMATH_INTERNAL_H
#define PMATH_INTERNAL_H
/* The parts (this notice covers each): pmath_asin_log.c, pmath_exp.c (exp, expm1), pmath_trig.c
 * (sin, cos and their kernels), pmath_rem_pio2.c (the reduction by pi/2), pmath_scalbn.c (scalbn,
 * floor). */

#include "pmath.h"

#include <math.h>   /* sqrt only */
#include <stdint.h>
#include <string.h>

/* ------------------------------------------------------------------------ */
/* Bit access (replaces fdlibm's math_private.h macros).                     */
/* ------------------------------------------------------------------------ */

static inline uint64_t pm_bits(double x)
{
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static inline double pm_from_bits(uint64_t u)
{
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* uint32_t -> int32_t two's complement, without implementation-defined
 * conversion. */
static inline int32_t pm_s32(uint32_t v)
{
    return v < 0x80000000u ? (int32_t)v : (int32_t)(v - 0x80000000u) - 0x7fffffff - 1;
}

/* GET_HIGH_WORD (signed, as fdlibm's int32_t hx) */
static inline int32_t pm_hi(double x) { return pm_s32((uint32_t)(pm_bits(x) >> 32)); }
/* GET_LOW_WORD */
static inline uint32_t pm_lo(double x) { return (uint32_t)(pm_bits(x) & 0xffffffffu); }
/* INSERT_WORDS */
static inline double pm_words(uint32_t hi, uint32_t lo)
{
    return pm_from_bits(((uint64_t)hi << 32) | (uint64_t)lo);
}
/* SET_HIGH_WORD */
static inline double pm_set_hi(double x, uint32_t hi) { return pm_words(hi, pm_lo(x)); }
/* SET_LOW_WORD */
static inline double pm_set_lo(double x, uint32_t lo)
{
    return pm_words((uint32_t)(pm_bits(x) >> 32), lo);
}

#define PM_ABS_MASK   UINT64_C(0x7fffffffffffffff)
#define PM_INF_BITS   UINT64_C(0x7ff0000000000000)
#define PM_QUIET_BIT  UINT64_C(0x0008000000000000)
#define PM_DNAN_BITS  UINT64_C(0x7ff8000000000000) /* default quiet NaN */

static inline int pm_isnan(double x) { return (pm_bits(x) & PM_ABS_MASK) > PM_INF_BITS; }
/* the input NaN, quieted (what x+x gives on x86_64 and aarch64, written out) */
static inline double pm_quiet(double x) { return pm_from_bits(pm_bits(x) | PM_QUIET_BIT); }
/* the result of an invalid operation: one pattern on every platform */
static inline double pm_default_nan(void) { return pm_from_bits(PM_DNAN_BITS); }
static inline double pm_inf(void) { return pm_from_bits(PM_INF_BITS); }

/* 2^n for -1022 <= n <= 1023 as a high word, without shifting a negative int */
static inline uint32_t pm_hi_of_exponent(int32_t biased_exp_offset_from_0x3ff)
{
    return (uint32_t)(0x3ff00000 + biased_exp_offset_from_0x3ff * 0x100000);
}


/* x 2^n, the floor of x (pmath_scalbn.c: what the reduction below uses) */
double pm_scalbn(double x, int n);
double pm_floor(double x);

/* x = y[0] + y[1] + n pi/2, |y[0] + y[1]| <= pi/4 (e_rem_pio2.c); returns n (pmath_rem_pio2.c) */
int32_t pm_rem_pio2(double x, double *y);

#endif
