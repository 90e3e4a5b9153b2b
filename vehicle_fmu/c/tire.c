/* The calibrated tire: belt root by a safeguarded Newton iteration and the calibration of the tread
 * and belt constants (vehicle_fmu/tire.py in C, operation for operation; see tire.h). */
#include <math.h>
#include <stdio.h>

#include "brentq.h"
#include "chord.h"
#include "tire.h"

#define ACCEPT 1e-8 /* belt Newton step [m] accepted without re-evaluation (tire.py _ACCEPT) */

/* FlexibleRollerTire.contact: res = (F, f_b, a), or on failure (code 2) res = (lo, hi, x) */
int tire_contact(const double *tire, double y_w, double ydot_w, int nseg, const double *segs, int ngap,
                   const double *gaps, int nramp, const double *ramps, double f_b_guess, double res[3], double *out,
                   double *gout)
{
    double dout[NSEG_MAX], dgout[2 * NGAP_MAX], tr[6], prep[TIRE_PREP_SIZE];
    double c = tire[T_YTS] - y_w;
    if (nramp > 0)
        tire_ramp_prep(tire[T_R0], nramp, ramps, prep);
    if (tire[T_BELT] == 0.0) {
        tire_tread_force(tire, c, ydot_w, nseg, segs, ngap, gaps, nramp, ramps, prep, tr, out, dout, gout, dgout);
        res[0] = tr[0];
        res[1] = 0.0;
        res[2] = tr[0] > 0.0 ? tr[3] : 0.0;
        return 0;
    }
    double kb = tire[T_KB];
    double lo = 0.0;
    double top = -INFINITY; /* no segment under the tire (a gap wider than it): the gap edges only */
    for (int k = 0; k < nseg; k++)
        if (segs[4 * k + 2] > top)
            top = segs[4 * k + 2];
    for (int k = 0; k < ngap; k++) {
        if (gaps[8 * k + 4] > top)
            top = gaps[8 * k + 4];
        if (gaps[8 * k + 6] > top)
            top = gaps[8 * k + 6];
    }
    if (nramp > 0 && prep[TIRE_PREP_N * nramp + 1] > top) /* the pieces' highest end (ramp_prep) */
        top = prep[TIRE_PREP_N * nramp + 1];
    double hi = c + top;
    if (hi <= 0.0) {
        for (int k = 0; k < nseg; k++)
            out[k] = 0.0;
        for (int k = 0; k < 2 * ngap; k++)
            gout[k] = 0.0;
        res[0] = res[1] = res[2] = 0.0;
        return 0;
    }
    double x = (0.0 < f_b_guess && f_b_guess < hi) ? f_b_guess : 0.5 * hi;
    for (int it = 0; it < 100; it++) {
        tire_tread_force(tire, c - x, ydot_w, nseg, segs, ngap, gaps, nramp, ramps, prep, tr, out, dout, gout, dgout);
        double F = tr[0], dF = tr[1], f = tr[2], a = tr[3];
        double R = F - kb * x;
        if (R > 0.0)
            lo = x;
        else
            hi = x;
        double dR = -dF - kb;
        double step = -R / dR;
        double x_new = x + step;
        if (!(lo < x_new && x_new < hi)) {
            x_new = 0.5 * (lo + hi);
            step = x_new - x;
            if (fabs(step) <= 1e-14 + 1e-12 * x) {
                res[0] = F;
                res[1] = x;
                res[2] = F > 0.0 ? a : 0.0;
                return 0;
            }
        } else if (fabs(step) <= ACCEPT) {
            if (F <= 0.0) {
                res[0] = 0.0;
                res[1] = x_new;
                res[2] = 0.0;
                return 0;
            }
            for (int k = 0; k < nseg; k++)
                out[k] -= dout[k] * step;
            for (int k = 0; k < 2 * ngap; k++)
                gout[k] -= dgout[k] * step;
            double a_new;
            if (tire[T_SUP] != 0.0) {
                a_new = a - tr[5] * step;
            } else if (tire[T_PV] != 0.0) {
                double f_new = f - tr[4] * step;
                a_new = sqrt(f_new * (2.0 * tire[T_R0] - f_new));
            } else {
                a_new = a;
            }
            res[0] = F - dF * step;
            res[1] = x_new;
            res[2] = a_new;
            return 0;
        }
        x = x_new;
    }
    res[0] = lo;
    res[1] = hi;
    res[2] = x;
    return TIRE_ENOROOT;
}

/* ---------------------------------------------------------------------------- calibration */
typedef struct {
    double r0, F_static, K_T;
    const double *tire;
} Calib;

/* belt off: F(f0) / F'(f0) - F_static / K_T, the function tire.py's ratio() hands to brentq */
static double ratio_fn(double f, void *data)
{
    const Calib *c = data;
    double Fh, dFh;
    chord_flat_tread(c->r0, f, &Fh, &dFh);
    return Fh / dFh - c->F_static / c->K_T;
}

/* the discrete static tread force on flat ground minus F_static (tire.py's lambda) */
static double static_fn(double f, void *data)
{
    const Calib *c = data;
    static const double flat[4] = {-INFINITY, INFINITY, 0.0, 0.0};
    double res[6], out[1], dout[1];
    tire_tread_force(c->tire, f, 0.0, 1, flat, 0, NULL, 0, NULL, NULL, res, out, dout, NULL, NULL);
    return res[0] - c->F_static;
}

/* scipy.optimize.brentq's errors as scipy words them */
static int root_error(int status, double x, int iter, const char *what, char *msg, size_t n)
{
    if (status == BRENTQ_SIGNERR)
        snprintf(msg, n, "%s: f(a) and f(b) must have different signs", what);
    else if (status == BRENTQ_NANERR)
        snprintf(msg, n, "%s: The function value at x=%.6g is NaN; solver cannot continue.", what, x);
    else
        snprintf(msg, n, "%s: Failed to converge after %d iterations, value is %.17g", what, iter, x);
    return TIRE_ECALIB;
}

int tire_calibrate(double *tire, double F_static, double K_T, double C_T, double r0, double a_s, int belt,
                   int patch_variable, double bridging, int patch_supported, int *bad_param, char *msg, size_t n)
{
    double f_s, Fh, dFh, K_tr, k_b, f_b_static;
    int status;
    double x_bad = 0.0;
    Calib c = {r0, F_static, K_T, tire};
    for (int k = 0; k < TIRE_N; k++)
        tire[k] = 0.0;
    if (belt) {
        f_s = r0 - sqrt(r0 * r0 - a_s * a_s); /* static tread deflection [m] */
        chord_flat_tread(r0, f_s, &Fh, &dFh);
        K_tr = F_static / Fh;
        double K_tread = K_tr * dFh; /* tangent tread stiffness at static [N/m] */
        if (!(K_tread > K_T)) {
            *bad_param = P_a_s;
            snprintf(msg, n, "such that the tread alone is stiffer than K_T (tread %.4g N/m <= K_T %.4g N/m); "
                             "lower a_s or K_T", K_tread, K_T);
            return TIRE_EPARAM;
        }
        k_b = 1.0 / (1.0 / K_T - 1.0 / K_tread);
        f_b_static = F_static / k_b;
    } else {
        /* tread alone: F(f0) = F_static and K_tr F'(f0) = K_T */
        f_s = brentq(ratio_fn, 1e-9 * r0, 0.5 * r0, 1e-16, 8.9e-16, 200, &c, &status, &x_bad);
        if (status != BRENTQ_CONVERGED)
            return root_error(status, status == BRENTQ_NANERR ? x_bad : f_s, 200,
                              "the static tread deflection (belt off)", msg, n);
        chord_flat_tread(r0, f_s, &Fh, &dFh);
        K_tr = K_T / dFh;
        k_b = INFINITY;
        f_b_static = 0.0;
    }
    tire[T_R0] = r0;
    tire[T_KTR] = K_tr;
    tire[T_CT] = C_T;
    tire[T_KB] = k_b;
    tire[T_BW] = bridging;
    tire[T_BELT] = belt ? 1.0 : 0.0;
    tire[T_PV] = patch_variable ? 1.0 : 0.0;
    tire[T_SUP] = 0.0; /* the calibration is that of the geometric patch (identical on flat ground) */
    tire[T_FS] = F_static;
    tire[T_KT] = K_T;
    tire[T_FBS] = f_b_static;
    /* static deflection solved on the contact law itself, so that F(f_s) = F_Ts to round-off */
    tire[T_AST] = chord_half(r0, f_s); /* used by the frozen patch [m] */
    double f_static = brentq(static_fn, 0.5 * f_s, 1.5 * f_s, 1e-17, 8.9e-16, 200, &c, &status, &x_bad);
    if (status != BRENTQ_CONVERGED)
        return root_error(status, status == BRENTQ_NANERR ? x_bad : f_static, 200,
                          "the static deflection on flat ground", msg, n);
    tire[T_FST] = f_static;
    tire[T_AST] = chord_half(r0, f_static);
    tire[T_YTS] = f_static + f_b_static; /* total static compression [m] */
    tire[T_SUP] = patch_supported ? 1.0 : 0.0;
    return 0;
}
