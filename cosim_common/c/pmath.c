/*
 * pmath.c -- portable, bit-reproducible asin, log, exp, expm1, sin, cos.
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
#include "pmath.h"

#include <math.h>   /* sqrt only */
#include <stdint.h>
#include <string.h>

/* ------------------------------------------------------------------------ */
/* Bit access (replaces fdlibm's math_private.h macros).                     */
/* ------------------------------------------------------------------------ */

static uint64_t pm_bits(double x)
{
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static double pm_from_bits(uint64_t u)
{
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* uint32_t -> int32_t two's complement, without implementation-defined
 * conversion. */
static int32_t pm_s32(uint32_t v)
{
    return v < 0x80000000u ? (int32_t)v : (int32_t)(v - 0x80000000u) - 0x7fffffff - 1;
}

/* GET_HIGH_WORD (signed, as fdlibm's int32_t hx) */
static int32_t pm_hi(double x) { return pm_s32((uint32_t)(pm_bits(x) >> 32)); }
/* GET_LOW_WORD */
static uint32_t pm_lo(double x) { return (uint32_t)(pm_bits(x) & 0xffffffffu); }
/* INSERT_WORDS */
static double pm_words(uint32_t hi, uint32_t lo)
{
    return pm_from_bits(((uint64_t)hi << 32) | (uint64_t)lo);
}
/* SET_HIGH_WORD */
static double pm_set_hi(double x, uint32_t hi) { return pm_words(hi, pm_lo(x)); }
/* SET_LOW_WORD */
static double pm_set_lo(double x, uint32_t lo)
{
    return pm_words((uint32_t)(pm_bits(x) >> 32), lo);
}

#define PM_ABS_MASK   UINT64_C(0x7fffffffffffffff)
#define PM_INF_BITS   UINT64_C(0x7ff0000000000000)
#define PM_QUIET_BIT  UINT64_C(0x0008000000000000)
#define PM_DNAN_BITS  UINT64_C(0x7ff8000000000000) /* default quiet NaN */

static int pm_isnan(double x) { return (pm_bits(x) & PM_ABS_MASK) > PM_INF_BITS; }
/* the input NaN, quieted (what x+x gives on x86_64 and aarch64, written out) */
static double pm_quiet(double x) { return pm_from_bits(pm_bits(x) | PM_QUIET_BIT); }
/* the result of an invalid operation: one pattern on every platform */
static double pm_default_nan(void) { return pm_from_bits(PM_DNAN_BITS); }
static double pm_inf(void) { return pm_from_bits(PM_INF_BITS); }

/* 2^n for -1022 <= n <= 1023 as a high word, without shifting a negative int */
static uint32_t pm_hi_of_exponent(int32_t biased_exp_offset_from_0x3ff)
{
    return (uint32_t)(0x3ff00000 + biased_exp_offset_from_0x3ff * 0x100000);
}

/* ------------------------------------------------------------------------ */
/* s_scalbn.c, s_floor.c (used by __kernel_rem_pio2 only)                    */
/* ------------------------------------------------------------------------ */

static const double
sc_two54  = 1.80143985094819840000e+16, /* 0x43500000, 0x00000000 (s_scalbn.c) */
sc_twom54 = 5.55111512312578270212e-17, /* 0x3C900000, 0x00000000 (s_scalbn.c) */
sc_huge   = 1.0e+300,                   /* s_scalbn.c */
sc_tiny   = 1.0e-300;                   /* s_scalbn.c */

static double pm_copysign(double x, double y)
{
    return pm_from_bits((pm_bits(x) & PM_ABS_MASK) | (pm_bits(y) & ~PM_ABS_MASK));
}

static double pm_scalbn(double x, int n)
{
    int32_t k;
    uint32_t hx = (uint32_t)(pm_bits(x) >> 32), lx = pm_lo(x);
    k = (int32_t)((hx & 0x7ff00000u) >> 20);            /* extract exponent */
    if (k == 0) {                                        /* 0 or subnormal x */
        if ((lx | (hx & 0x7fffffffu)) == 0) return x;    /* +-0 */
        x *= sc_two54;
        hx = (uint32_t)(pm_bits(x) >> 32);
        k = (int32_t)((hx & 0x7ff00000u) >> 20) - 54;
        if (n < -50000) return sc_tiny * x;              /* underflow */
    }
    if (k == 0x7ff) return x + x;                        /* NaN or Inf */
    k = k + n;
    if (k > 0x7fe) return sc_huge * pm_copysign(sc_huge, x);  /* overflow */
    if (k > 0)                                           /* normal result */
        return pm_set_hi(x, (hx & 0x800fffffu) | ((uint32_t)k << 20));
    if (k <= -54) {
        if (n > 50000)    /* in case integer overflow in n+k */
            return sc_huge * pm_copysign(sc_huge, x);    /* overflow */
        else
            return sc_tiny * pm_copysign(sc_tiny, x);    /* underflow */
    }
    k += 54;                                             /* subnormal result */
    x = pm_set_hi(x, (hx & 0x800fffffu) | ((uint32_t)k << 20));
    return x * sc_twom54;
}

static double pm_floor(double x)
{
    static const double huge = 1.0e300; /* s_floor.c */
    uint32_t i0 = (uint32_t)(pm_bits(x) >> 32), i1 = pm_lo(x), i, j;
    int32_t j0 = (int32_t)((i0 >> 20) & 0x7ff) - 0x3ff;
    int neg = (i0 & 0x80000000u) != 0;
    if (j0 < 20) {
        if (j0 < 0) {   /* raise inexact if x != 0 */
            if (huge + x > 0.0) {   /* return 0*sign(x) if |x|<1 */
                if (!neg) { i0 = i1 = 0; }
                else if (((i0 & 0x7fffffffu) | i1) != 0) { i0 = 0xbff00000u; i1 = 0; }
            }
        } else {
            i = 0x000fffffu >> j0;
            if (((i0 & i) | i1) == 0) return x;   /* x is integral */
            if (huge + x > 0.0) {                 /* raise inexact flag */
                if (neg) i0 += 0x00100000u >> j0;
                i0 &= ~i; i1 = 0;
            }
        }
    } else if (j0 > 51) {
        if (j0 == 0x400) return x + x;  /* inf or NaN */
        else return x;                  /* x is integral */
    } else {
        i = 0xffffffffu >> (j0 - 20);
        if ((i1 & i) == 0) return x;    /* x is integral */
        if (huge + x > 0.0) {           /* raise inexact flag */
            if (neg) {
                if (j0 == 20) i0 += 1;
                else {
                    j = i1 + (1u << (52 - j0));
                    if (j < i1) i0 += 1;   /* got a carry */
                    i1 = j;
                }
            }
            i1 &= ~i;
        }
    }
    return pm_words(i0, i1);
}

/* ------------------------------------------------------------------------ */
/* e_asin.c                                                                  */
/* ------------------------------------------------------------------------ */
/* __ieee754_asin(x)
 * Method :
 *	Since  asin(x) = x + x^3/6 + x^5*3/40 + x^7*15/336 + ...
 *	we approximate asin(x) on [0,0.5] by
 *		asin(x) = x + x*x^2*R(x^2)
 *	where
 *		R(x^2) is a rational approximation of (asin(x)-x)/x^3
 *	and its remez error is bounded by
 *		|(asin(x)-x)/x^3 - R(x^2)| < 2^(-58.75)
 *
 *	For x in [0.5,1]
 *		asin(x) = pi/2-2*asin(sqrt((1-x)/2))
 *	Let y = (1-x), z = y/2, s := sqrt(z), and pio2_hi+pio2_lo=pi/2;
 *	then for x>0.98
 *		asin(x) = pi/2 - 2*(s+s*z*R(z))
 *			= pio2_hi - (2*(s+s*z*R(z)) - pio2_lo)
 *	For x<=0.98, let pio4_hi = pio2_hi/2, then
 *		f = hi part of s;
 *		c = sqrt(z) - f = (z-f*f)/(s+f) 	...f+c=sqrt(z)
 *	and
 *		asin(x) = pi/2 - 2*(s+s*z*R(z))
 *			= pio4_hi+(pio4-2s)-(2s*z*R(z)-pio2_lo)
 *			= pio4_hi+(pio4-2f)-(2s*z*R(z)-(pio2_lo+2c))
 *
 * Special cases:
 *	if x is NaN, return x itself;
 *	if |x|>1, return NaN with invalid signal.
 */
static const double
as_one    = 1.00000000000000000000e+00, /* 0x3FF00000, 0x00000000 */
as_pio2_hi = 1.57079632679489655800e+00, /* 0x3FF921FB, 0x54442D18 */
as_pio2_lo = 6.12323399573676603587e-17, /* 0x3C91A626, 0x33145C07 */
as_pio4_hi = 7.85398163397448278999e-01, /* 0x3FE921FB, 0x54442D18 */
	/* coefficient for R(x^2) (e_asin.c) */
pS0 =  1.66666666666666657415e-01, /* 0x3FC55555, 0x55555555 */
pS1 = -3.25565818622400915405e-01, /* 0xBFD4D612, 0x03EB6F7D */
pS2 =  2.01212532134862925881e-01, /* 0x3FC9C155, 0x0E884455 */
pS3 = -4.00555345006794114027e-02, /* 0xBFA48228, 0xB5688F3B */
pS4 =  7.91534994289814532176e-04, /* 0x3F49EFE0, 0x7501B288 */
pS5 =  3.47933107596021167570e-05, /* 0x3F023DE1, 0x0DFDF709 */
qS1 = -2.40339491173441421878e+00, /* 0xC0033A27, 0x1C8A2D4B */
qS2 =  2.02094576023350569471e+00, /* 0x40002AE5, 0x9C598AC8 */
qS3 = -6.88283971605453293030e-01, /* 0xBFE6066C, 0x1B8D0159 */
qS4 =  7.70381505559019352791e-02; /* 0x3FB3B8C5, 0xB12E9282 */

double pm_asin(double x)
{
    double t = 0.0, w, p, q, c, r, s;
    int32_t hx, ix;
    if (pm_isnan(x)) return pm_quiet(x);
    hx = pm_hi(x);
    ix = hx & 0x7fffffff;
    if (ix >= 0x3ff00000) {            /* |x|>= 1 */
        uint32_t lx = pm_lo(x);
        if (((ix - 0x3ff00000) | (int32_t)(lx != 0)) == 0)
            /* asin(1)=+-pi/2 with inexact */
            return x * as_pio2_hi + x * as_pio2_lo;
        return pm_default_nan();       /* asin(|x|>1) is NaN */
    } else if (ix < 0x3fe00000) {      /* |x|<0.5 */
        if (ix < 0x3e500000) {         /* if |x| < 2**-26 */
            return x;                  /* fdlibm: if(huge+x>one) return x; */
        }
        t = x * x;
        p = t * (pS0 + t * (pS1 + t * (pS2 + t * (pS3 + t * (pS4 + t * pS5)))));
        q = as_one + t * (qS1 + t * (qS2 + t * (qS3 + t * qS4)));
        w = p / q;
        return x + x * w;
    }
    /* 1> |x|>= 0.5 */
    w = as_one - fabs(x);
    t = w * 0.5;
    p = t * (pS0 + t * (pS1 + t * (pS2 + t * (pS3 + t * (pS4 + t * pS5)))));
    q = as_one + t * (qS1 + t * (qS2 + t * (qS3 + t * qS4)));
    s = sqrt(t);
    if (ix >= 0x3FEF3333) {            /* if |x| > 0.975 */
        w = p / q;
        t = as_pio2_hi - (2.0 * (s + s * w) - as_pio2_lo);
    } else {
        w  = s;
        w  = pm_set_lo(w, 0);
        c  = (t - w * w) / (s + w);
        r  = p / q;
        p  = 2.0 * s * r - (as_pio2_lo - 2.0 * c);
        q  = as_pio4_hi - 2.0 * w;
        t  = as_pio4_hi - (p - q);
    }
    if (hx > 0) return t; else return -t;
}

/* ------------------------------------------------------------------------ */
/* e_log.c                                                                   */
/* ------------------------------------------------------------------------ */
/* __ieee754_log(x)
 * Return the logrithm of x
 *
 * Method :
 *   1. Argument Reduction: find k and f such that
 *			x = 2^k * (1+f),
 *	   where  sqrt(2)/2 < 1+f < sqrt(2) .
 *
 *   2. Approximation of log(1+f).
 *	Let s = f/(2+f) ; based on log(1+f) = log(1+s) - log(1-s)
 *		 = 2s + 2/3 s**3 + 2/5 s**5 + .....,
 *	     	 = 2s + s*R
 *      We use a special Reme algorithm on [0,0.1716] to generate
 * 	a polynomial of degree 14 to approximate R The maximum error
 *	of this polynomial approximation is bounded by 2**-58.45. In
 *	other words,
 *		        2      4      6      8      10      12      14
 *	    R(z) ~ Lg1*s +Lg2*s +Lg3*s +Lg4*s +Lg5*s  +Lg6*s  +Lg7*s
 *	and
 *	    |      2          14          |     -58.45
 *	    | Lg1*s +...+Lg7*s    -  R(z) | <= 2
 *	    |                             |
 *	Note that 2s = f - s*f = f - hfsq + s*hfsq, where hfsq = f*f/2.
 *	In order to guarantee error in log below 1ulp, we compute log
 *	by
 *		log(1+f) = f - s*(f - R)	(if f is not too large)
 *		log(1+f) = f - (hfsq - s*(hfsq+R)).	(better accuracy)
 *
 *	3. Finally,  log(x) = k*ln2 + log(1+f).
 *			    = k*ln2_hi+(f-(hfsq-(s*(hfsq+R)+k*ln2_lo)))
 *	   Here ln2 is split into two floating point number:
 *			ln2_hi + ln2_lo,
 *	   where n*ln2_hi is always exact for |n| < 2000.
 *
 * Special cases:
 *	log(x) is NaN with signal if x < 0 (including -INF) ;
 *	log(+INF) is +INF; log(0) is -INF with signal;
 *	log(NaN) is that NaN with no signal.
 *
 * Accuracy:
 *	according to an error analysis, the error is always less than
 *	1 ulp (unit in the last place).
 */
static const double
ln2_hi  =  6.93147180369123816490e-01,	/* 3fe62e42 fee00000 (e_log.c, e_exp.c, s_expm1.c) */
ln2_lo  =  1.90821492927058770002e-10,	/* 3dea39ef 35793c76 (e_log.c, e_exp.c, s_expm1.c) */
lg_two54 = 1.80143985094819840000e+16,  /* 43500000 00000000 (e_log.c) */
Lg1 = 6.666666666666735130e-01,  /* 3FE55555 55555593 (e_log.c) */
Lg2 = 3.999999999940941908e-01,  /* 3FD99999 9997FA04 */
Lg3 = 2.857142874366239149e-01,  /* 3FD24924 94229359 */
Lg4 = 2.222219843214978396e-01,  /* 3FCC71C5 1D8E78AF */
Lg5 = 1.818357216161805012e-01,  /* 3FC74664 96CB03DE */
Lg6 = 1.531383769920937332e-01,  /* 3FC39A09 D078C69F */
Lg7 = 1.479819860511658591e-01;  /* 3FC2F112 DF3E5244 */

double pm_log(double x)
{
    double hfsq, f, s, z, R, w, t1, t2, dk;
    int32_t k, hx, i, j;
    uint32_t lx;

    if (pm_isnan(x)) return pm_quiet(x);
    hx = pm_hi(x);
    lx = pm_lo(x);

    k = 0;
    if (hx < 0x00100000) {                      /* x < 2**-1022  */
        if (((hx & 0x7fffffff) | (int32_t)(lx != 0)) == 0)
            return -pm_inf();                   /* log(+-0)=-inf (fdlibm: -two54/zero) */
        if (hx < 0) return pm_default_nan();    /* log(-#) = NaN (fdlibm: (x-x)/zero) */
        k -= 54; x *= lg_two54;                 /* subnormal number, scale up x */
        hx = pm_hi(x);
    }
    if (hx >= 0x7ff00000) return x;             /* +inf (NaN handled above; fdlibm: x+x) */
    k += (hx >> 20) - 1023;                     /* hx >= 0 here */
    hx &= 0x000fffff;
    i = (hx + 0x95f64) & 0x100000;
    x = pm_set_hi(x, (uint32_t)(hx | (i ^ 0x3ff00000)));  /* normalize x or x/2 */
    k += (i >> 20);
    f = x - 1.0;
    if ((0x000fffff & (2 + hx)) < 3) {          /* -2**-20 <= f < 2**-20 */
        if (f == 0.0) {
            if (k == 0) {
                return 0.0;
            } else {
                dk = (double)k;
                return dk * ln2_hi + dk * ln2_lo;
            }
        }
        R = f * f * (0.5 - 0.33333333333333333 * f);   /* e_log.c */
        if (k == 0) return f - R; else {
            dk = (double)k;
            return dk * ln2_hi - ((R - dk * ln2_lo) - f);
        }
    }
    s = f / (2.0 + f);
    dk = (double)k;
    z = s * s;
    i = hx - 0x6147a;
    w = z * z;
    j = 0x6b851 - hx;
    t1 = w * (Lg2 + w * (Lg4 + w * Lg6));
    t2 = z * (Lg1 + w * (Lg3 + w * (Lg5 + w * Lg7)));
    i |= j;
    R = t2 + t1;
    if (i > 0) {
        hfsq = 0.5 * f * f;
        if (k == 0) return f - (hfsq - s * (hfsq + R)); else
            return dk * ln2_hi - ((hfsq - (s * (hfsq + R) + dk * ln2_lo)) - f);
    } else {
        if (k == 0) return f - s * (f - R); else
            return dk * ln2_hi - ((s * (f - R) - dk * ln2_lo) - f);
    }
}

/* ------------------------------------------------------------------------ */
/* e_exp.c                                                                   */
/* ------------------------------------------------------------------------ */
/* __ieee754_exp(x)
 * Returns the exponential of x.
 *
 * Method
 *   1. Argument reduction:
 *      Reduce x to an r so that |r| <= 0.5*ln2 ~ 0.34658.
 *	Given x, find r and integer k such that
 *
 *               x = k*ln2 + r,  |r| <= 0.5*ln2.
 *
 *      Here r will be represented as r = hi-lo for better
 *	accuracy.
 *
 *   2. Approximation of exp(r) by a special rational function on
 *	the interval [0,0.34658]:
 *	Write
 *	    R(r**2) = r*(exp(r)+1)/(exp(r)-1) = 2 + r*r/6 - r**4/360 + ...
 *      We use a special Remes algorithm on [0,0.34658] to generate
 * 	a polynomial of degree 5 to approximate R. The maximum error
 *	of this polynomial approximation is bounded by 2**-59. In
 *	other words,
 *	    R(z) ~ 2.0 + P1*z + P2*z**2 + P3*z**3 + P4*z**4 + P5*z**5
 *  	(where z=r*r, and the values of P1 to P5 are listed below)
 *	and
 *	    |                  5          |     -59
 *	    | 2.0+P1*z+...+P5*z   -  R(z) | <= 2
 *	    |                             |
 *	The computation of exp(r) thus becomes
 *                             2*r
 *		exp(r) = 1 + -------
 *		              R - r
 *                                 r*R1(r)
 *		       = 1 + r + ----------- (for better accuracy)
 *		                  2 - R1(r)
 *	where
 *			         2       4             10
 *		R1(r) = r - (P1*r  + P2*r  + ... + P5*r   ).
 *
 *   3. Scale back to obtain exp(x):
 *	From step 1, we have
 *	   exp(x) = 2^k * exp(r)
 *
 * Special cases:
 *	exp(INF) is INF, exp(NaN) is NaN;
 *	exp(-INF) is 0, and
 *	for finite argument, only exp(0)=1 is exact.
 *
 * Accuracy:
 *	according to an error analysis, the error is always less than
 *	1 ulp (unit in the last place).
 *
 * Misc. info.
 *	For IEEE double
 *	    if x >  7.09782712893383973096e+02 then exp(x) overflow
 *	    if x < -7.45133219101941108420e+02 then exp(x) underflow
 */
static const double
ex_one   = 1.0,
ex_halF[2] = {0.5, -0.5,},                  /* e_exp.c */
ex_huge  = 1.0e+300,                        /* e_exp.c */
o_threshold =  7.09782712893383973096e+02,  /* 0x40862E42, 0xFEFA39EF (e_exp.c, s_expm1.c) */
u_threshold = -7.45133219101941108420e+02,  /* 0xc0874910, 0xD52D3051 (e_exp.c) */
ln2HI[2]   = { 6.93147180369123816490e-01,  /* 0x3fe62e42, 0xfee00000 */
              -6.93147180369123816490e-01,},/* 0xbfe62e42, 0xfee00000 */
ln2LO[2]   = { 1.90821492927058770002e-10,  /* 0x3dea39ef, 0x35793c76 */
              -1.90821492927058770002e-10,},/* 0xbdea39ef, 0x35793c76 */
invln2 =  1.44269504088896338700e+00, /* 0x3ff71547, 0x652b82fe (e_exp.c, s_expm1.c) */
P1   =  1.66666666666666019037e-01, /* 0x3FC55555, 0x5555553E (e_exp.c) */
P2   = -2.77777777770155933842e-03, /* 0xBF66C16C, 0x16BEBD93 */
P3   =  6.61375632143793436117e-05, /* 0x3F11566A, 0xAF25DE2C */
P4   = -1.65339022054652515390e-06, /* 0xBEBBBD41, 0xC5D26BF1 */
P5   =  4.13813679705723846039e-08, /* 0x3E663769, 0x72BEA4D0 */
twom1000 = 9.33263618503218878990e-302,    /* 2**-1000=0x01700000,0 (e_exp.c) */
two1023  = 8.98846567431157953865e+307;    /* 2**1023 = 0x7FE00000,0 (fdlibm's 0x1p1023) */

double pm_exp(double x)     /* default IEEE double exp */
{
    double y, hi = 0.0, lo = 0.0, c, t, twopk;
    int32_t k = 0, xsb;
    uint32_t hx;

    if (pm_isnan(x)) return pm_quiet(x);
    hx = (uint32_t)(pm_bits(x) >> 32);
    xsb = (int32_t)((hx >> 31) & 1);   /* sign bit of x */
    hx &= 0x7fffffffu;                 /* high word of |x| */

    /* filter out non-finite argument */
    if (hx >= 0x40862E42u) {           /* if |x|>=709.78... */
        if (hx >= 0x7ff00000u)         /* +-inf (NaN handled above) */
            return (xsb == 0) ? x : 0.0;    /* exp(+-inf)={inf,0} */
        if (x > o_threshold) return pm_inf();   /* overflow (fdlibm: huge*huge) */
        if (x < u_threshold) return 0.0;        /* underflow (fdlibm: twom1000*twom1000) */
    }

    /* openlibm's addition to e_exp.c: "this implementation gives
       2.7182818284590455 for exp(1.0), which is well within the allowable
       error. however, 2.718281828459045 is closer to the true value so we
       prefer that answer, given that 1.0 is such an important argument
       value." */
    if (x == 1.0)
        return 2.718281828459045235360;    /* 0x4005BF0A, 0x8B145769 */

    /* argument reduction */
    if (hx > 0x3fd62e42u) {            /* if  |x| > 0.5 ln2 */
        if (hx < 0x3FF0A2B2u) {        /* and |x| < 1.5 ln2 */
            hi = x - ln2HI[xsb]; lo = ln2LO[xsb]; k = 1 - xsb - xsb;
        } else {
            k  = (int32_t)(invln2 * x + ex_halF[xsb]);
            t  = k;
            hi = x - t * ln2HI[0];     /* t*ln2HI is exact here */
            lo = t * ln2LO[0];
        }
        x = hi - lo;
    }
    else if (hx < 0x3e300000u) {       /* when |x|<2**-28 */
        if (ex_huge + x > ex_one) return ex_one + x;  /* trigger inexact */
    }
    else k = 0;

    /* x is now in primary range */
    t  = x * x;
    if (k >= -1021)
        twopk = pm_words(pm_hi_of_exponent(k), 0);
    else
        twopk = pm_words(pm_hi_of_exponent(k + 1000), 0);
    c  = x - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
    if (k == 0) return ex_one - ((x * c) / (c - 2.0) - x);
    else        y = ex_one - ((lo - (x * c) / (2.0 - c)) - hi);
    if (k >= -1021) {
        if (k == 1024) return y * 2.0 * two1023;
        return y * twopk;
    } else {
        return y * twopk * twom1000;
    }
}

/* ------------------------------------------------------------------------ */
/* s_expm1.c                                                                 */
/* ------------------------------------------------------------------------ */
/* expm1(x)
 * Returns exp(x)-1, the exponential of x minus 1.
 *
 * Method
 *   1. Argument reduction:
 *	Given x, find r and integer k such that
 *
 *               x = k*ln2 + r,  |r| <= 0.5*ln2 ~ 0.34658
 *
 *      Here a correction term c will be computed to compensate
 *	the error in r when rounded to a floating-point number.
 *
 *   2. Approximating expm1(r) by a special rational function on
 *	the interval [0,0.34658]:
 *	Since
 *	    r*(exp(r)+1)/(exp(r)-1) = 2+ r^2/6 - r^4/360 + ...
 *	we define R1(r*r) by
 *	    r*(exp(r)+1)/(exp(r)-1) = 2+ r^2/6 * R1(r*r)
 *	That is,
 *	    R1(r**2) = 6/r *((exp(r)+1)/(exp(r)-1) - 2/r)
 *		     = 6/r * ( 1 + 2.0*(1/(exp(r)-1) - 1/r))
 *		     = 1 - r^2/60 + r^4/2520 - r^6/100800 + ...
 *      We use a special Reme algorithm on [0,0.347] to generate
 * 	a polynomial of degree 5 in r*r to approximate R1. The
 *	maximum error of this polynomial approximation is bounded
 *	by 2**-61. In other words,
 *	    R1(z) ~ 1.0 + Q1*z + Q2*z**2 + Q3*z**3 + Q4*z**4 + Q5*z**5
 *	where 	Q1  =  -1.6666666666666567384E-2,
 * 		Q2  =   3.9682539681370365873E-4,
 * 		Q3  =  -9.9206344733435987357E-6,
 * 		Q4  =   2.5051361420808517002E-7,
 * 		Q5  =  -6.2843505682382617102E-9;
 *		z   =  r*r,
 *	with error bounded by
 *	    |                  5           |     -61
 *	    | 1.0+Q1*z+...+Q5*z   -  R1(z) | <= 2
 *	    |                              |
 *
 *	expm1(r) = exp(r)-1 is then computed by the following
 * 	specific way which minimize the accumulation rounding error:
 *			       2     3
 *			      r     r    [ 3 - (R1 + R1*r/2)  ]
 *	      expm1(r) = r + --- + --- * [--------------------]
 *		              2     2    [ 6 - r*(3 - R1*r/2) ]
 *
 *	To compensate the error in the argument reduction, we use
 *		expm1(r+c) = expm1(r) + c + expm1(r)*c
 *			   ~ expm1(r) + c + r*c
 *	Thus c+r*c will be added in as the correction terms for
 *	expm1(r+c). Now rearrange the term to avoid optimization
 * 	screw up:
 *		        (      2                                    2 )
 *		        ({  ( r    [ R1 -  (3 - R1*r/2) ]  )  }    r  )
 *	 expm1(r+c)~r - ({r*(--- * [--------------------]-c)-c} - --- )
 *	                ({  ( 2    [ 6 - r*(3 - R1*r/2) ]  )  }    2  )
 *                      (                                             )
 *
 *		   = r - E
 *   3. Scale back to obtain expm1(x):
 *	From step 1, we have
 *	   expm1(x) = either 2^k*[expm1(r)+1] - 1
 *		    = or     2^k*[expm1(r) + (1-2^-k)]
 *   4. Implementation notes:
 *	(A). To save one multiplication, we scale the coefficient Qi
 *	     to Qi*2^i, and replace z by (x^2)/2.
 *	(B). To achieve maximum accuracy, we compute expm1(x) by
 *	  (i)   if x < -56*ln2, return -1.0, (raise inexact if x!=inf)
 *	  (ii)  if k=0, return r-E
 *	  (iii) if k=-1, return 0.5*(r-E)-0.5
 *        (iv)	if k=1 if r < -0.25, return 2*((r+0.5)- E)
 *	       	       else	     return  1.0+2.0*(r-E);
 *	  (v)   if (k<-2||k>56) return 2^k(1-(E-r)) - 1 (or exp(x)-1)
 *	  (vi)  if k <= 20, return 2^k((1-2^-k)-(E-r)), else
 *	  (vii) return 2^k(1-((E+2^-k)-r))
 *
 * Special cases:
 *	expm1(INF) is INF, expm1(NaN) is NaN;
 *	expm1(-INF) is -1, and
 *	for finite argument, only expm1(0)=0 is exact.
 *
 * Accuracy:
 *	according to an error analysis, the error is always less than
 *	1 ulp (unit in the last place).
 *
 * Misc. info.
 *	For IEEE double
 *	    if x >  7.09782712893383973096e+02 then expm1(x) overflow
 */
static const double
/* Scaled Q's: Qn_here = 2**n * Qn_above, for R(2*z) where z = hxs = x*x/2: (s_expm1.c) */
Q1  =  -3.33333333333331316428e-02, /* BFA11111 111110F4 */
Q2  =   1.58730158725481460165e-03, /* 3F5A01A0 19FE5585 */
Q3  =  -7.93650757867487942473e-05, /* BF14CE19 9EAADBB7 */
Q4  =   4.00821782732936239552e-06, /* 3ED0CFCA 86E65239 */
Q5  =  -2.01099218183624371326e-07; /* BE8AFDB7 6E09C32D */

double pm_expm1(double x)
{
    double y, hi, lo, c = 0.0, t, e, hxs, hfx, r1, twopk;
    int32_t k, xsb;
    uint32_t hx;

    if (pm_isnan(x)) return pm_quiet(x);
    hx = (uint32_t)(pm_bits(x) >> 32);
    xsb = (int32_t)(hx >> 31);         /* sign bit of x (fdlibm: hx&0x80000000) */
    hx &= 0x7fffffffu;                 /* high word of |x| */

    /* filter out huge and non-finite argument */
    if (hx >= 0x4043687Au) {           /* if |x|>=56*ln2 */
        if (hx >= 0x40862E42u) {       /* if |x|>=709.78... */
            if (hx >= 0x7ff00000u)     /* +-inf (NaN handled above) */
                return (xsb == 0) ? x : -1.0;   /* exp(+-inf)-1={inf,-1} */
            if (x > o_threshold) return pm_inf();   /* overflow (fdlibm: huge*huge) */
        }
        if (xsb != 0) {    /* x < -56*ln2, return -1.0 (fdlibm: tiny-one) */
            return -1.0;
        }
    }

    /* argument reduction */
    if (hx > 0x3fd62e42u) {            /* if  |x| > 0.5 ln2 */
        if (hx < 0x3FF0A2B2u) {        /* and |x| < 1.5 ln2 */
            if (xsb == 0)
                { hi = x - ln2_hi; lo =  ln2_lo;  k =  1; }
            else
                { hi = x + ln2_hi; lo = -ln2_lo;  k = -1; }
        } else {
            k  = (int32_t)(invln2 * x + ((xsb == 0) ? 0.5 : -0.5));
            t  = k;
            hi = x - t * ln2_hi;       /* t*ln2_hi is exact here */
            lo = t * ln2_lo;
        }
        x  = hi - lo;
        c  = (hi - x) - lo;
    }
    else if (hx < 0x3c900000u) {       /* when |x|<2**-54, return x */
        return x;                      /* fdlibm: t = huge+x; return x - (t-(huge+x)); */
    }
    else k = 0;

    /* x is now in primary range */
    hfx = 0.5 * x;
    hxs = x * hfx;
    r1 = 1.0 + hxs * (Q1 + hxs * (Q2 + hxs * (Q3 + hxs * (Q4 + hxs * Q5))));
    t  = 3.0 - r1 * hfx;
    e  = hxs * ((r1 - t) / (6.0 - x * t));
    if (k == 0) return x - (x * e - hxs);      /* c is 0 */
    else {
        twopk = pm_words(pm_hi_of_exponent(k), 0);  /* 2^k */
        e  = (x * (e - c) - c);
        e -= hxs;
        if (k == -1) return 0.5 * (x - e) - 0.5;
        if (k == 1) {
            if (x < -0.25) return -2.0 * (e - (x + 0.5));
            else           return  1.0 + 2.0 * (x - e);
        }
        if (k <= -2 || k > 56) {   /* suffice to return exp(x)-1 */
            y = 1.0 - (e - x);
            if (k == 1024) y = y * 2.0 * two1023;
            else y = y * twopk;
            return y - 1.0;
        }
        t = 1.0;
        if (k < 20) {
            t = pm_set_hi(t, 0x3ff00000u - (0x200000u >> k));  /* t=1-2^-k */
            y = t - (e - x);
            y = y * twopk;
        } else {
            t = pm_set_hi(t, (uint32_t)(0x3ff - k) << 20);     /* 2^-k */
            y = x - (e + t);
            y += 1.0;
            y = y * twopk;
        }
    }
    return y;
}

/* ------------------------------------------------------------------------ */
/* k_sin.c                                                                   */
/* ------------------------------------------------------------------------ */
/* __kernel_sin( x, y, iy)
 * kernel sin function on ~[-pi/4, pi/4] (except on -0), pi/4 ~ 0.7854
 * Input x is assumed to be bounded by ~pi/4 in magnitude.
 * Input y is the tail of x.
 * Input iy indicates whether y is 0. (if iy=0, y assume to be 0).
 *
 * Algorithm
 *	1. Since sin(-x) = -sin(x), we need only to consider positive x.
 *	2. Callers must return sin(-0) = -0 without calling here since our
 *	   odd polynomial is not evaluated in a way that preserves -0.
 *	   Callers may do the optimization sin(x) ~ x for tiny x.
 *	3. sin(x) is approximated by a polynomial of degree 13 on
 *	   [0,pi/4]
 *		  	         3            13
 *	   	sin(x) ~ x + S1*x + ... + S6*x
 *	   where
 *
 * 	|sin(x)         2     4     6     8     10     12  |     -58
 * 	|----- - (1+S1*x +S2*x +S3*x +S4*x +S5*x  +S6*x   )| <= 2
 * 	|  x 					           |
 *
 *	4. sin(x+y) = sin(x) + sin'(x')*y
 *		    ~ sin(x) + (1-x*x/2)*y
 *	   For better accuracy, let
 *		     3      2      2      2      2
 *		r = x *(S2+x *(S3+x *(S4+x *(S5+x *S6))))
 *	   then                   3    2
 *		sin(x) = x + (S1*x + (x *(r-y/2)+y))
 */
static const double
ks_half =  5.00000000000000000000e-01, /* 0x3FE00000, 0x00000000 (k_sin.c) */
S1  = -1.66666666666666324348e-01, /* 0xBFC55555, 0x55555549 (k_sin.c) */
S2  =  8.33333333332248946124e-03, /* 0x3F811111, 0x1110F8A6 */
S3  = -1.98412698298579493134e-04, /* 0xBF2A01A0, 0x19C161D5 */
S4  =  2.75573137070700676789e-06, /* 0x3EC71DE3, 0x57B1FE7D */
S5  = -2.50507602534068634195e-08, /* 0xBE5AE5E6, 0x8A2B9CEB */
S6  =  1.58969099521155010221e-10; /* 0x3DE5D93A, 0x5ACFD57C */

static double pm_kernel_sin(double x, double y, int iy)
{
    double z, r, v, w;

    z = x * x;
    w = z * z;
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    v = z * x;
    if (iy == 0) return x + v * (S1 + z * r);
    else         return x - ((z * (ks_half * y - v * r) - y) - v * S1);
}

/* ------------------------------------------------------------------------ */
/* k_cos.c                                                                   */
/* ------------------------------------------------------------------------ */
/*
 * __kernel_cos( x,  y )
 * kernel cos function on [-pi/4, pi/4], pi/4 ~ 0.785398164
 * Input x is assumed to be bounded by ~pi/4 in magnitude.
 * Input y is the tail of x.
 *
 * Algorithm
 *	1. Since cos(-x) = cos(x), we need only to consider positive x.
 *	2. if x < 2^-27 (hx<0x3e400000 0), return 1 with inexact if x!=0.
 *	3. cos(x) is approximated by a polynomial of degree 14 on
 *	   [0,pi/4]
 *		  	                 4            14
 *	   	cos(x) ~ 1 - x*x/2 + C1*x + ... + C6*x
 *	   where the remez error is
 *
 * 	|              2     4     6     8     10    12     14 |     -58
 * 	|cos(x)-(1-.5*x +C1*x +C2*x +C3*x +C4*x +C5*x  +C6*x  )| <= 2
 * 	|    					               |
 *
 * 	               4     6     8     10    12     14
 *	4. let r = C1*x +C2*x +C3*x +C4*x +C5*x  +C6*x  , then
 *	       cos(x) ~ 1 - x*x/2 + r
 *	   since cos(x+y) ~ cos(x) - sin(x)*y
 *			  ~ cos(x) - x*y,
 *	   a correction term is necessary in cos(x) and hence
 *		cos(x+y) = 1 - (x*x/2 - (r - x*y))
 *	   For better accuracy, rearrange to
 *		cos(x+y) ~ w + (tmp + (r-x*y))
 *	   where w = 1 - x*x/2 and tmp is a tiny correction term
 *	   (1 - x*x/2 == w + tmp exactly in infinite precision).
 */
static const double
C1  =  4.16666666666666019037e-02, /* 0x3FA55555, 0x5555554C (k_cos.c) */
C2  = -1.38888888888741095749e-03, /* 0xBF56C16C, 0x16C15177 */
C3  =  2.48015872894767294178e-05, /* 0x3EFA01A0, 0x19CB1590 */
C4  = -2.75573143513906633035e-07, /* 0xBE927E4F, 0x809C52AD */
C5  =  2.08757232129817482790e-09, /* 0x3E21EE9E, 0xBDB4B1C4 */
C6  = -1.13596475577881948265e-11; /* 0xBDA8FAE9, 0xBE8838D4 */

static double pm_kernel_cos(double x, double y)
{
    double hz, z, r, w;

    z  = x * x;
    w  = z * z;
    r  = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    hz = 0.5 * z;
    w  = 1.0 - hz;
    return w + (((1.0 - w) - hz) + (z * r - x * y));
}

/* ------------------------------------------------------------------------ */
/* k_rem_pio2.c (double precision path, prec = 1)                            */
/* ------------------------------------------------------------------------ */
/*
 * __kernel_rem_pio2(x,y,e0,nx,prec)
 * double x[],y[]; int e0,nx,prec;
 *
 * __kernel_rem_pio2 return the last three digits of N with
 *		y = x - N*pi/2
 * so that |y| < pi/2.
 *
 * The method is to compute the integer (mod 8) and fraction parts of
 * (2/pi)*x without doing the full multiplication. In general we
 * skip the part of the product that are known to be a huge integer (
 * more accurately, = 0 mod 8 ). Thus the number of operations are
 * independent of the exponent of the input.
 *
 * (2/pi) is represented by an array of 24-bit integers in ipio2[].
 *
 * Input parameters:
 * 	x[]	The input value (must be positive) is broken into nx
 *		pieces of 24-bit integers in double precision format.
 *		x[i] will be the i-th 24 bit of x. The scaled exponent
 *		of x[0] is given in input parameter e0 (i.e., x[0]*2^e0
 *		match x's up to 24 bits.
 *
 *		Example of breaking a double positive z into x[0]+x[1]+x[2]:
 *			e0 = ilogb(z)-23
 *			z  = scalbn(z,-e0)
 *		for i = 0,1,2
 *			x[i] = floor(z)
 *			z    = (z-x[i])*2**24
 *
 *	y[]	ouput result in an array of double precision numbers.
 *		For 53-bit precision its dimension is 2; the actual value
 *		is the sum of them.
 *
 *	e0	The exponent of x[0]. Must be <= 16360 or you need to
 *              expand the ipio2 table.
 *
 *	nx	dimension of x[]
 *
 * Here is the description of some local variables:
 *
 * 	jk	jk+1 is the initial number of terms of ipio2[] needed
 *		in the computation. The minimum and recommended value
 *		for jk is 3,4,4,6 for single, double, extended, and quad.
 *		jk+1 must be 2 larger than you might expect so that our
 *		recomputation test works. (Up to 24 bits in the integer
 *		part (the 24 bits of it that we compute) and 23 bits in
 *		the fraction part may be lost to cancelation before we
 *		recompute.)
 *
 * 	jz	local integer variable indicating the number of
 *		terms of ipio2[] used.
 *
 *	jx	nx - 1
 *
 *	jv	index for pointing to the suitable ipio2[] for the
 *		computation. In general, we want
 *			( 2^e0*x[0] * ipio2[jv-1]*2^(-24jv) )/8
 *		is an integer. Thus
 *			e0-3-24*jv >= 0 or (e0-3)/24 >= jv
 *		Hence jv = max(0,(e0-3)/24).
 *
 *	jp	jp+1 is the number of terms in PIo2[] needed, jp = jk.
 *
 * 	q[]	double array with integral value, representing the
 *		24-bits chunk of the product of x and 2/pi.
 *
 *	q0	the corresponding exponent of q[0]. Note that the
 *		exponent for q[i] would be q0-24*i.
 *
 *	PIo2[]	double precision array, obtained by cutting pi/2
 *		into 24 bits chunks.
 *
 *	f[]	ipio2[] in floating point
 *
 *	iq[]	integer array by breaking up q[] in 24-bits chunk.
 *
 *	fq[]	final product of x*(2/pi) in fq[0],..,fq[jk]
 *
 *	ih	integer. If >0 it indicates q[] is >= 0.5, hence
 *		it also indicates the *sign* of the result.
 */

/*
 * Table of constants for 2/pi (k_rem_pio2.c), the first 66 entries of
 * fdlibm's 396 hex digits: integer array, contains the (24*i)-th to
 * (24*i+23)-th bit of 2/pi after binary point. The corresponding floating
 * value is
 *
 *			ipio2[i] * 2^(-24(i+1)).
 *
 * NB: This table must have at least (e0-3)/24 + jk terms; for a double
 * (e0 <= 1023-23, jk = 4) that is 46, plus the recomputation's extra terms.
 */
static const int32_t ipio2[] = {
0xA2F983, 0x6E4E44, 0x1529FC, 0x2757D1, 0xF534DD, 0xC0DB62,
0x95993C, 0x439041, 0xFE5163, 0xABDEBB, 0xC561B7, 0x246E3A,
0x424DD2, 0xE00649, 0x2EEA09, 0xD1921C, 0xFE1DEB, 0x1CB129,
0xA73EE8, 0x8235F5, 0x2EBB44, 0x84E99C, 0x7026B4, 0x5F7E41,
0x3991D6, 0x398353, 0x39F49C, 0x845F8B, 0xBDF928, 0x3B1FF8,
0x97FFDE, 0x05980F, 0xEF2F11, 0x8B5A0A, 0x6D1F6D, 0x367ECF,
0x27CB09, 0xB74F46, 0x3F669E, 0x5FEA2D, 0x7527BA, 0xC7EBE5,
0xF17B3D, 0x0739F7, 0x8A5292, 0xEA6BFB, 0x5FB11F, 0x8D5D08,
0x560330, 0x46FC7B, 0x6BABF0, 0xCFBC20, 0x9AF436, 0x1DA9E3,
0x91615E, 0xE61B08, 0x659985, 0x5F14A0, 0x68408D, 0xFFD880,
0x4D7327, 0x310606, 0x1556CA, 0x73A8C9, 0x60E27B, 0xC08C6B,
};

/* pi/2 cut into 24-bit chunks (k_rem_pio2.c) */
static const double PIo2[] = {
  1.57079625129699707031e+00, /* 0x3FF921FB, 0x40000000 */
  7.54978941586159635335e-08, /* 0x3E74442D, 0x00000000 */
  5.39030252995776476554e-15, /* 0x3CF84698, 0x80000000 */
  3.28200341580791294123e-22, /* 0x3B78CC51, 0x60000000 */
  1.27065575308067607349e-29, /* 0x39F01B83, 0x80000000 */
  1.22933308981111328932e-36, /* 0x387A2520, 0x40000000 */
  2.73370053816464559624e-44, /* 0x36E38222, 0x80000000 */
  2.16741683877804819444e-51, /* 0x3569F31D, 0x00000000 */
};

static const double
two24   =  1.67772160000000000000e+07, /* 0x41700000, 0x00000000 (k_rem_pio2.c, e_rem_pio2.c) */
twon24  =  5.96046447753906250000e-08; /* 0x3E700000, 0x00000000 (k_rem_pio2.c) */

static int pm_kernel_rem_pio2(const double *x, double *y, int e0, int nx)
{
    int32_t jz, jx, jv, jp, jk, carry, n, iq[20], i, j, k, m, q0, ih;
    double z, fw, f[20], fq[20], q[20];

    /* initialize jk (init_jk[prec] with prec = 1: double) */
    jk = 4;
    jp = jk;

    /* determine jx,jv,q0, note that 3>q0 */
    jx =  nx - 1;
    jv = (e0 - 3) / 24; if (jv < 0) jv = 0;
    q0 =  e0 - 24 * (jv + 1);

    /* set up f[0] to f[jx+jk] where f[jx+jk] = ipio2[jv+jk] */
    j = jv - jx; m = jx + jk;
    for (i = 0; i <= m; i++, j++) f[i] = (j < 0) ? 0.0 : (double)ipio2[j];

    /* compute q[0],q[1],...q[jk] */
    for (i = 0; i <= jk; i++) {
        for (j = 0, fw = 0.0; j <= jx; j++) fw += x[j] * f[jx + i - j];
        q[i] = fw;
    }

    jz = jk;
recompute:
    /* distill q[] into iq[] reversingly */
    for (i = 0, j = jz, z = q[jz]; j > 0; i++, j--) {
        fw    =  (double)((int32_t)(twon24 * z));
        iq[i] =  (int32_t)(z - two24 * fw);
        z     =  q[j - 1] + fw;
    }

    /* compute n */
    z  = pm_scalbn(z, q0);                 /* actual value of z */
    z -= 8.0 * pm_floor(z * 0.125);        /* trim off integer >= 8 */
    n  = (int32_t)z;
    z -= (double)n;
    ih = 0;
    if (q0 > 0) {   /* need iq[jz-1] to determine n */
        i  = (iq[jz - 1] >> (24 - q0)); n += i;
        iq[jz - 1] -= i << (24 - q0);
        ih = iq[jz - 1] >> (23 - q0);
    }
    else if (q0 == 0) ih = iq[jz - 1] >> 23;
    else if (z >= 0.5) ih = 2;

    if (ih > 0) {   /* q > 0.5 */
        n += 1; carry = 0;
        for (i = 0; i < jz; i++) {   /* compute 1-q */
            j = iq[i];
            if (carry == 0) {
                if (j != 0) {
                    carry = 1; iq[i] = 0x1000000 - j;
                }
            } else  iq[i] = 0xffffff - j;
        }
        if (q0 > 0) {       /* rare case: chance is 1 in 12 */
            switch (q0) {
            case 1:
                iq[jz - 1] &= 0x7fffff; break;
            case 2:
                iq[jz - 1] &= 0x3fffff; break;
            }
        }
        if (ih == 2) {
            z = 1.0 - z;
            if (carry != 0) z -= pm_scalbn(1.0, q0);
        }
    }

    /* check if recomputation is needed */
    if (z == 0.0) {
        j = 0;
        for (i = jz - 1; i >= jk; i--) j |= iq[i];
        if (j == 0) { /* need recomputation */
            for (k = 1; iq[jk - k] == 0; k++);   /* k = no. of terms needed */

            for (i = jz + 1; i <= jz + k; i++) {   /* add q[jz+1] to q[jz+k] */
                f[jx + i] = (double)ipio2[jv + i];
                for (j = 0, fw = 0.0; j <= jx; j++) fw += x[j] * f[jx + i - j];
                q[i] = fw;
            }
            jz += k;
            goto recompute;
        }
    }

    /* chop off zero terms */
    if (z == 0.0) {
        jz -= 1; q0 -= 24;
        while (iq[jz] == 0) { jz--; q0 -= 24; }
    } else { /* break z into 24-bit if necessary */
        z = pm_scalbn(z, -q0);
        if (z >= two24) {
            fw = (double)((int32_t)(twon24 * z));
            iq[jz] = (int32_t)(z - two24 * fw);
            jz += 1; q0 += 24;
            iq[jz] = (int32_t)fw;
        } else iq[jz] = (int32_t)z;
    }

    /* convert integer "bit" chunk to floating-point value */
    fw = pm_scalbn(1.0, q0);
    for (i = jz; i >= 0; i--) {
        q[i] = fw * (double)iq[i]; fw *= twon24;
    }

    /* compute PIo2[0,...,jp]*q[jz,...,0] */
    fq[0] = 0.0;   /* (always set below, jz >= 0; this only quiets -Wmaybe-uninitialized) */
    for (i = jz; i >= 0; i--) {
        for (fw = 0.0, k = 0; k <= jp && k <= jz - i; k++) fw += PIo2[k] * q[i + k];
        fq[jz - i] = fw;
    }

    /* compress fq[] into y[] (case prec = 1) */
    fw = 0.0;
    for (i = jz; i >= 0; i--) fw += fq[i];
    y[0] = (ih == 0) ? fw : -fw;
    fw = fq[0] - fw;
    for (i = 1; i <= jz; i++) fw += fq[i];
    y[1] = (ih == 0) ? fw : -fw;
    return n & 7;
}

/* ------------------------------------------------------------------------ */
/* e_rem_pio2.c                                                              */
/* ------------------------------------------------------------------------ */
/* __ieee754_rem_pio2(x,y)
 *
 * return the remainder of x rem pi/2 in y[0]+y[1]
 * use __kernel_rem_pio2()
 *
 * invpio2:  53 bits of 2/pi
 * pio2_1:   first  33 bit of pi/2
 * pio2_1t:  pi/2 - pio2_1
 * pio2_2:   second 33 bit of pi/2
 * pio2_2t:  pi/2 - (pio2_1+pio2_2)
 * pio2_3:   third  33 bit of pi/2
 * pio2_3t:  pi/2 - (pio2_1+pio2_2+pio2_3)
 */
static const double
invpio2 =  6.36619772367581382433e-01, /* 0x3FE45F30, 0x6DC9C883 (e_rem_pio2.c) */
pio2_1  =  1.57079632673412561417e+00, /* 0x3FF921FB, 0x54400000 */
pio2_1t =  6.07710050650619224932e-11, /* 0x3DD0B461, 0x1A626331 */
pio2_2  =  6.07710050630396597660e-11, /* 0x3DD0B461, 0x1A600000 */
pio2_2t =  2.02226624879595063154e-21, /* 0x3BA3198A, 0x2E037073 */
pio2_3  =  2.02226624871116645580e-21, /* 0x3BA3198A, 0x2E000000 */
pio2_3t =  8.47842766036889956997e-32, /* 0x397B839A, 0x252049C1 */
toint   =  6.75539944105574400000e+15; /* 0x1.8p52 = 0x43380000, 0x00000000 (e_rem_pio2.c) */

/* Only called with pi/4 < |x| < inf (the callers handle the rest). */
static int32_t pm_rem_pio2(double x, double *y)
{
    double z, w, t, r, fn;
    double tx[3], ty[2];
    int32_t e0, i, j, nx, n, ix, hx;
    uint32_t low;

    hx = pm_hi(x);                 /* high word of x */
    ix = hx & 0x7fffffff;
    if (ix <= 0x400f6a7a) {        /* |x| ~<= 5pi/4 */
        if ((ix & 0xfffff) == 0x921fb)  /* |x| ~= pi/2 or 2pi/2 */
            goto medium;           /* cancellation -- use medium case */
        if (ix <= 0x4002d97c) {    /* |x| ~<= 3pi/4 */
            if (hx > 0) {
                z = x - pio2_1;    /* one round good to 85 bits */
                y[0] = z - pio2_1t;
                y[1] = (z - y[0]) - pio2_1t;
                return 1;
            } else {
                z = x + pio2_1;
                y[0] = z + pio2_1t;
                y[1] = (z - y[0]) + pio2_1t;
                return -1;
            }
        } else {
            if (hx > 0) {
                z = x - 2 * pio2_1;
                y[0] = z - 2 * pio2_1t;
                y[1] = (z - y[0]) - 2 * pio2_1t;
                return 2;
            } else {
                z = x + 2 * pio2_1;
                y[0] = z + 2 * pio2_1t;
                y[1] = (z - y[0]) + 2 * pio2_1t;
                return -2;
            }
        }
    }
    if (ix <= 0x401c463b) {        /* |x| ~<= 9pi/4 */
        if (ix <= 0x4015fdbc) {    /* |x| ~<= 7pi/4 */
            if (ix == 0x4012d97c)  /* |x| ~= 3pi/2 */
                goto medium;
            if (hx > 0) {
                z = x - 3 * pio2_1;
                y[0] = z - 3 * pio2_1t;
                y[1] = (z - y[0]) - 3 * pio2_1t;
                return 3;
            } else {
                z = x + 3 * pio2_1;
                y[0] = z + 3 * pio2_1t;
                y[1] = (z - y[0]) + 3 * pio2_1t;
                return -3;
            }
        } else {
            if (ix == 0x401921fb)  /* |x| ~= 4pi/2 */
                goto medium;
            if (hx > 0) {
                z = x - 4 * pio2_1;
                y[0] = z - 4 * pio2_1t;
                y[1] = (z - y[0]) - 4 * pio2_1t;
                return 4;
            } else {
                z = x + 4 * pio2_1;
                y[0] = z + 4 * pio2_1t;
                y[1] = (z - y[0]) + 4 * pio2_1t;
                return -4;
            }
        }
    }
    if (ix < 0x413921fb) {   /* |x| ~< 2^20*(pi/2), medium size */
medium:
        /* Use a specialized rint() to get fn.  Assume round-to-nearest. */
        fn = x * invpio2 + toint;
        fn = fn - toint;
        n  = (int32_t)fn;
        r  = x - fn * pio2_1;
        w  = fn * pio2_1t;   /* 1st round good to 85 bit */
        {
            uint32_t high;
            j  = ix >> 20;
            y[0] = r - w;
            high = (uint32_t)(pm_bits(y[0]) >> 32);
            i = j - (int32_t)((high >> 20) & 0x7ff);
            if (i > 16) {  /* 2nd iteration needed, good to 118 */
                t  = r;
                w  = fn * pio2_2;
                r  = t - w;
                w  = fn * pio2_2t - ((t - r) - w);
                y[0] = r - w;
                high = (uint32_t)(pm_bits(y[0]) >> 32);
                i = j - (int32_t)((high >> 20) & 0x7ff);
                if (i > 49)  { /* 3rd iteration need, 151 bits acc */
                    t  = r;    /* will cover all possible cases */
                    w  = fn * pio2_3;
                    r  = t - w;
                    w  = fn * pio2_3t - ((t - r) - w);
                    y[0] = r - w;
                }
            }
        }
        y[1] = (r - y[0]) - w;
        return n;
    }
    /*
     * all other (large) arguments (inf and NaN are handled by the callers)
     */
    /* set z = scalbn(|x|,ilogb(x)-23) */
    low = pm_lo(x);
    e0  = (ix >> 20) - 1046;       /* e0 = ilogb(z)-23; */
    z   = pm_words((uint32_t)(ix - e0 * 0x100000), low);
    for (i = 0; i < 2; i++) {
        tx[i] = (double)((int32_t)(z));
        z     = (z - tx[i]) * two24;
    }
    tx[2] = z;
    nx = 3;
    while (tx[nx - 1] == 0.0) nx--;   /* skip zero term */
    n  =  pm_kernel_rem_pio2(tx, ty, e0, nx);
    if (hx < 0) { y[0] = -ty[0]; y[1] = -ty[1]; return -n; }
    y[0] = ty[0]; y[1] = ty[1]; return n;
}

/* ------------------------------------------------------------------------ */
/* s_sin.c, s_cos.c                                                          */
/* ------------------------------------------------------------------------ */
/* sin(x), cos(x)
 *
 * Method.
 *      Let S,C and T denote the sin, cos and tan respectively on
 *	[-PI/4, +PI/4]. Reduce the argument x to y1+y2 = x-k*pi/2
 *	in [-pi/4 , +pi/4], and let n = k mod 4.
 *	We have
 *
 *          n        sin(x)      cos(x)        tan(x)
 *     ----------------------------------------------------------
 *	    0	       S	   C		 T
 *	    1	       C	  -S		-1/T
 *	    2	      -S	  -C		 T
 *	    3	      -C	   S		-1/T
 *     ----------------------------------------------------------
 *
 * Special cases:
 *      Let trig be any of sin, cos, or tan.
 *      trig(+-INF)  is NaN, with signals;
 *      trig(NaN)    is that NaN;
 *
 * Accuracy:
 *	TRIG(x) returns trig(x) nearly rounded
 */
double pm_sin(double x)
{
    double y[2], z = 0.0;
    int32_t n, ix;

    if (pm_isnan(x)) return pm_quiet(x);
    /* High word of x. */
    ix = pm_hi(x);

    /* |x| ~< pi/4 */
    ix &= 0x7fffffff;
    if (ix <= 0x3fe921fb) {
        if (ix < 0x3e500000)           /* |x| < 2**-26 */
            return x;                  /* fdlibm: {if((int)x==0) return x;} */
        return pm_kernel_sin(x, z, 0);
    }

    /* sin(Inf) is NaN (fdlibm: x-x) */
    else if (ix >= 0x7ff00000) return pm_default_nan();

    /* argument reduction needed */
    else {
        n = pm_rem_pio2(x, y);
        switch (n & 3) {
        case 0: return  pm_kernel_sin(y[0], y[1], 1);
        case 1: return  pm_kernel_cos(y[0], y[1]);
        case 2: return -pm_kernel_sin(y[0], y[1], 1);
        default:
                return -pm_kernel_cos(y[0], y[1]);
        }
    }
}

double pm_cos(double x)
{
    double y[2], z = 0.0;
    int32_t n, ix;

    if (pm_isnan(x)) return pm_quiet(x);
    /* High word of x. */
    ix = pm_hi(x);

    /* |x| ~< pi/4 */
    ix &= 0x7fffffff;
    if (ix <= 0x3fe921fb) {
        if (ix < 0x3e46a09e)           /* if x < 2**-27 * sqrt(2) */
            return 1.0;                /* fdlibm: if(((int)x)==0) return 1.0; */
        return pm_kernel_cos(x, z);
    }

    /* cos(Inf) is NaN (fdlibm: x-x) */
    else if (ix >= 0x7ff00000) return pm_default_nan();

    /* argument reduction needed */
    else {
        n = pm_rem_pio2(x, y);
        switch (n & 3) {
        case 0: return  pm_kernel_cos(y[0], y[1]);
        case 1: return -pm_kernel_sin(y[0], y[1], 1);
        case 2: return -pm_kernel_cos(y[0], y[1]);
        default:
                return  pm_kernel_sin(y[0], y[1], 1);
        }
    }
}
