/* Brent's method, as scipy.optimize.brentq (scipy/optimize/Zeros/brentq.c, by Charles Harris, BSD
 * licensed) computes it: the same steps, tests and order of operations, so that a root found here is
 * the double scipy finds for the same function (vehicle_fmu/tire.py calibrates with scipy's brentq;
 * tests/test_native_model.py compares the calibrations bit for bit).  Differences from scipy's C:
 * the outcome is returned through *status, and a NaN function value stops the search as scipy's
 * Python wrapper (_wrap_nan_raise) does, with BRENTQ_NANERR.
 *
 * At the top of the loop: the root is bracketed by xcur and xblk, xcur is the latest estimate, xpre
 * the one before, |f(xcur)| <= |f(xblk)|.  A step interpolates (secant, when xpre is the bracket's
 * end) or extrapolates (inverse quadratic) if it is short enough, else bisects.
 */
#include <math.h>

#include "brentq.h"

static double min2(double a, double b)
{
    return a < b ? a : b;
}

static int is_nan_at(double fx, double x, int *status, double *x_nan)
{
    if (isnan(fx)) {
        *status = BRENTQ_NANERR;
        if (x_nan)
            *x_nan = x;
        return 1;
    }
    return 0;
}

double brentq(brentq_fn f, double xa, double xb, double xtol, double rtol, int iter, void *data, int *status,
              double *x_nan)
{
    double xpre = xa, xcur = xb;
    double xblk = 0.0, fpre, fcur, fblk = 0.0, spre = 0.0, scur = 0.0, sbis;
    double delta; /* the tolerance is 2 delta */
    double stry, dpre, dblk;

    fpre = f(xpre, data);
    if (is_nan_at(fpre, xpre, status, x_nan))
        return 0.0;
    fcur = f(xcur, data);
    if (is_nan_at(fcur, xcur, status, x_nan))
        return 0.0;
    if (fpre == 0) {
        *status = BRENTQ_CONVERGED;
        return xpre;
    }
    if (fcur == 0) {
        *status = BRENTQ_CONVERGED;
        return xcur;
    }
    if (signbit(fpre) == signbit(fcur)) {
        *status = BRENTQ_SIGNERR;
        return 0.0;
    }
    for (int i = 0; i < iter; i++) {
        if (fpre != 0 && fcur != 0 && (signbit(fpre) != signbit(fcur))) {
            xblk = xpre;
            fblk = fpre;
            spre = scur = xcur - xpre;
        }
        if (fabs(fblk) < fabs(fcur)) {
            xpre = xcur;
            xcur = xblk;
            xblk = xpre;

            fpre = fcur;
            fcur = fblk;
            fblk = fpre;
        }

        delta = (xtol + rtol * fabs(xcur)) / 2;
        sbis = (xblk - xcur) / 2;
        if (fcur == 0 || fabs(sbis) < delta) {
            *status = BRENTQ_CONVERGED;
            return xcur;
        }

        if (fabs(spre) > delta && fabs(fcur) < fabs(fpre)) {
            if (xpre == xblk) {
                /* interpolate */
                stry = -fcur * (xcur - xpre) / (fcur - fpre);
            } else {
                /* extrapolate */
                dpre = (fpre - fcur) / (xpre - xcur);
                dblk = (fblk - fcur) / (xblk - xcur);
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre));
            }
            if (2 * fabs(stry) < min2(fabs(spre), 3 * fabs(sbis) - delta)) {
                /* good short step */
                spre = scur;
                scur = stry;
            } else {
                /* bisect */
                spre = sbis;
                scur = sbis;
            }
        } else {
            /* bisect */
            spre = sbis;
            scur = sbis;
        }

        xpre = xcur;
        fpre = fcur;
        if (fabs(scur) > delta)
            xcur += scur;
        else
            xcur += (sbis > 0 ? delta : -delta);

        fcur = f(xcur, data);
        if (is_nan_at(fcur, xcur, status, x_nan))
            return 0.0;
    }
    *status = BRENTQ_CONVERR;
    return xcur;
}
