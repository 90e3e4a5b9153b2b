/* fdlibm's exp and expm1, in portable C (see pmath_internal.h for the notice and the method). */
#include "pmath_internal.h"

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
ln2_hi  =  6.93147180369123816490e-01,  /* 3fe62e42 fee00000 (as in pmath_asin_log.c: e_log.c, s_expm1.c) */
ln2_lo  =  1.90821492927058770002e-10,  /* 3dea39ef 35793c76 */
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

