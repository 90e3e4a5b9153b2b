/* Brent's root finder as scipy.optimize.brentq computes it (vehicle_fmu/c/brentq.c).
 * No FMI, no Python: a plain C99 function. */
#ifndef VEHICLE_BRENTQ_H
#define VEHICLE_BRENTQ_H

/* outcome of brentq (scipy's error_num): */
#define BRENTQ_CONVERGED 0
#define BRENTQ_SIGNERR -1   /* f(a) and f(b) have the same sign */
#define BRENTQ_CONVERR -2   /* no convergence in iter iterations */
#define BRENTQ_NANERR -3    /* the function returned NaN (scipy's _wrap_nan_raise) */

typedef double (*brentq_fn)(double x, void *data);

/* The root of f in [xa, xb] to xtol + rtol |x|, at most iter iterations; *status receives the outcome
 * (and *x_nan the argument where f returned NaN). */
double brentq(brentq_fn f, double xa, double xb, double xtol, double rtol, int iter, void *data, int *status,
              double *x_nan);

#endif
