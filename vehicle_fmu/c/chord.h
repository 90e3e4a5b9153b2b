/* Circle geometry of the tread (vehicle_fmu/chord.py): where a line lies above the circle cap, the
 * elementary integrals over it, the flat-ground tread force.  No FMI here. */
#ifndef VEHICLE_CHORD_H
#define VEHICLE_CHORD_H

#include <math.h>

#include "pmath.h"

/* _line_interval: where the line A + g xi lies above h(xi) = r0 - sqrt(r0^2 - xi^2), |xi| <= r0:
 * iv = (lo, hi, dlo/dA, dhi/dA) and 1, or 0 (None) */
int chord_line_interval(double r0, double A, double g, double iv[4]);
/* line_cap_max: the largest value on [lo, hi] of the line base + g (xi - origin) minus the cap */
double chord_line_cap_max(double r0, double base, double g, double origin, double lo, double hi);
/* line_contact: res = (length of {xi in [lo, hi]: A + g xi > h(xi)}, its derivative by A) and 1, or 0 */
int chord_line_contact(double r0, double A, double g, double lo, double hi, double res[2]);
/* _S: integral of sqrt(r0^2 - xi^2) from 0 to x (r2 = r0^2) */
double chord_S(double r2, double r0, double x);
/* _T: integral of xi sqrt(r0^2 - xi^2) from 0 to x, minus its value at 0 */
double chord_T(double r2, double x);
/* half_chord */
double chord_half(double r0, double e);
/* _flat_tread: flat-ground tread force per unit K_tr, F(f) / K_tr, and dF/df / K_tr (variable patch) */
void chord_flat_tread(double r0, double f, double *F, double *dF);

/* line_span: where the line A + g xi lies above h(xi) = r0 - sqrt(r0^2 - xi^2), |xi| <= r0: iv = (lo, hi)
 * and 1, or 0 (None).  Here, not in chord.c, so that the road pieces' tread (tread_road.c) has it inline. */
static inline int chord_line_span(double r0, double A, double g, double iv[2])
{
    double m = r0 - A;
    double D = g * g * r0 * r0 + A * (2.0 * r0 - A);
    if (D <= 0.0) {
        if (A >= r0) {
            iv[0] = -r0; iv[1] = r0;
            return 1;
        }
        return 0;
    }
    double sD = sqrt(D);
    double mg = m * g;
    double den = 1.0 + g * g;
    double prod = -A * (2.0 * r0 - A);
    double q, x_hi, x_lo;
    if (mg >= 0.0) {
        q = mg + sD;
        x_hi = q / den;
        x_lo = prod / q;
    } else {
        q = mg - sD;
        x_lo = q / den;
        x_hi = prod / q;
    }
    int lo_cap = m - g * x_lo >= 0.0;
    int hi_cap = m - g * x_hi >= 0.0;
    double lo, hi;
    if (lo_cap && hi_cap) {
        lo = x_lo;
        hi = x_hi;
    } else if (hi_cap || lo_cap) {
        double x = hi_cap ? x_hi : x_lo;
        double u = r0 * r0 - x * x;
        double slope = g - x / sqrt(0.0 > u ? 0.0 : u);
        if (slope < 0.0) {
            lo = -r0;
            hi = x;
        } else {
            lo = x;
            hi = r0;
        }
    } else {
        iv[0] = -r0; iv[1] = r0;
        return 1;
    }
    if (-r0 > lo)
        lo = -r0;
    if (r0 < hi)
        hi = r0;
    if (hi <= lo)
        return 0;
    iv[0] = lo; iv[1] = hi;
    return 1;
}

/* S_of: chord_S with sq = sqrt(r2 - x^2) known (the same bits); inline, as line_span */
static inline double chord_S_of(double r2, double r0, double x, double sq)
{
    return 0.5 * (x * sq + r2 * pm_asin(x / r0));
}

#endif
