/* fdlibm's scalbn and floor, in portable C (see pmath_internal.h for the notice). */
#include "pmath_internal.h"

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

double pm_scalbn(double x, int n)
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

double pm_floor(double x)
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

