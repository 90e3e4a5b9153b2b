/* fdlibm's asin and log, in portable C (see pmath_internal.h for the notice and the method). */
#include "pmath_internal.h"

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

