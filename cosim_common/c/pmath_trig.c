/* fdlibm's sin and cos, in portable C (see pmath_internal.h for the notice and the method). */
#include "pmath_internal.h"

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
