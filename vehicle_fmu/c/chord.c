/* Circle geometry of the tread: vehicle_fmu/chord.py in C, operation for operation (see chord.h). */
#include <math.h>

#include "pmath.h"

#include "chord.h"

/* _line_interval: line_span and the derivatives of its ends by A (0 at the rim); returns 0 for None */
int chord_line_interval(double r0, double A, double g, double iv[4])
{
    if (!chord_line_span(r0, A, g, iv))
        return 0;
    double lo = iv[0], hi = iv[1];
    double dlo = 0.0, dhi = 0.0;
    if (-r0 < lo) {
        double sq = sqrt(r0 * r0 - lo * lo);
        dlo = -1.0 / (g - lo / sq);
    }
    if (hi < r0) {
        double sq = sqrt(r0 * r0 - hi * hi);
        dhi = -1.0 / (g - hi / sq);
    }
    iv[0] = lo; iv[1] = hi; iv[2] = dlo; iv[3] = dhi;
    return 1;
}

/* line_cap_max: the largest value on [lo, hi] of base + g (xi - origin) - h(xi) */
double chord_line_cap_max(double r0, double base, double g, double origin, double lo, double hi)
{
    double xs = g * r0 / sqrt(1.0 + g * g);
    xs = xs < lo ? lo : (xs > hi ? hi : xs);
    return base + g * (xs - origin) - (r0 - sqrt(r0 * r0 - xs * xs));
}

/* line_contact: length of {xi in [lo, hi]: A + g xi > h(xi)} and its derivative by A; 0 if empty */
int chord_line_contact(double r0, double A, double g, double lo, double hi, double res[2])
{
    double I1[4];
    if (!chord_line_interval(r0, A, g, I1))
        return 0;
    double alpha = I1[0], beta = I1[1], dalpha = I1[2], dbeta = I1[3];
    if (lo >= alpha) {
        alpha = lo;
        dalpha = 0.0;
    }
    if (hi <= beta) {
        beta = hi;
        dbeta = 0.0;
    }
    if (beta > alpha) {
        res[0] = beta - alpha;
        res[1] = dbeta - dalpha;
        return 1;
    }
    return 0;
}

double chord_S(double r2, double r0, double x)
{
    return 0.5 * (x * sqrt(r2 - x * x) + r2 * pm_asin(x / r0));
}

double chord_T(double r2, double x)
{
    double u = r2 - x * x;
    return -u * sqrt(u) / 3.0;
}

double chord_half(double r0, double e)
{
    if (e <= 0.0)
        return 0.0;
    if (e >= r0)
        return r0;
    return sqrt(e * (2.0 * r0 - e));
}

void chord_flat_tread(double r0, double f, double *F, double *dF)
{
    double a = chord_half(r0, f);
    if (a <= 0.0) {
        *F = 0.0;
        *dF = 0.0;
        return;
    }
    /* integral of Delta over |xi| < a:  G = a (f - r0) + r0^2 pm_asin(a / r0) */
    double G = a * (f - r0) + r0 * r0 * pm_asin(a / r0);
    *F = G / (2.0 * a);
    *dF = 1.0 - *F * (r0 - f) / (a * a);
}
