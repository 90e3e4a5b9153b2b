/* Compiled kernel of the vehicle physics: the flexible-roller tire contact of vehicle_fmu/tire.py
 * and the 7-DOF Zhai step of vehicle_fmu/model.py, line for line (docs/model.md §3, §5).
 *
 * The Python modules are the reference and the readable form; this file repeats their arithmetic
 * in the same order (same operations, same comparisons, same branch structure), so that with
 * IEEE double arithmetic and no contraction into fused multiply-adds (-ffp-contract=off, see
 * vehicle_fmu/kernel_build.py) every contact quantity comes out bit-identical to the Python
 * code.  The one exception is the 7 x 7 matrix-vector products of the accelerations, which numpy
 * hands to BLAS (its own summation order); they differ by round-off (~1e-16 relative).
 *
 * No Python API is used: the library is loaded with ctypes (vehicle_fmu/kernel.py), so one
 * build serves every Python version of a host.  All state lives in one array of doubles owned by
 * the Python side (layout: mbej_layout()); the functions return 0 or an error code:
 *   1  non-finite contact force (tire index in ERR_TIRE),
 *   2  belt Newton did not converge (bracket in ERR_LO, ERR_HI, tire in ERR_TIRE).
 */
#include <math.h>
#include <stdio.h>

#define EXPORT __attribute__((visibility("default")))

#define LAYOUT_VERSION 1
#define N_DOF 7
#define N_CB 5
#define NSEG_MAX 7            /* approach deck, 5 centre-beam tops, exit deck */
#define NGAP_MAX (NSEG_MAX - 1)
#define ACCEPT 1e-8           /* belt Newton step [m] accepted without re-evaluation (tire.py _ACCEPT) */
#define PSI 0.5               /* Zhai parameters after the first step (mbej_common/zhai.py) */
#define PHI 0.5

/* one tire: its calibrated constants (FlexibleRollerTire) */
enum { T_R0, T_KTR, T_CT, T_KB, T_BW, T_AST, T_YTS, T_BELT, T_PV, T_SUP, TIRE_N };

/* the vehicle array */
enum {
    V_VERSION = 0, V_DT, V_ZSTART, V_SPEED, V_WHEELBASE, V_R0, V_NSEG, V_USE_GAPS,
    V_TIRES = 8,
    V_SEGS = V_TIRES + 4 * TIRE_N,         /* NSEG_MAX x (lo, hi, beam index or -1, height offset) */
    V_FSTATIC = V_SEGS + 4 * NSEG_MAX,     /* static tire loads (4) */
    V_MINV = V_FSTATIC + 4,                /* 1 / diag(M) (7) */
    V_CMAT = V_MINV + N_DOF,               /* C, row-major 7 x 7 */
    V_KMAT = V_CMAT + N_DOF * N_DOF,       /* K, row-major 7 x 7 */
    V_NSTEPS = V_KMAT + N_DOF * N_DOF,     /* state: steps since reset */
    V_FIRST, V_STALE, V_TSET,
    V_TPART,                               /* state: total of the steps not of length dt (Vehicle.advance_span) */
    V_X, V_VEL = V_X + N_DOF, V_ACC = V_VEL + N_DOF, V_APREV = V_ACC + N_DOF,
    V_FB = V_APREV + N_DOF,                /* belt displacement of each tire (4) */
    V_BY = V_FB + 4,                       /* beam displacement under each wheel (4 x 5) */
    V_BV = V_BY + 4 * N_CB,                /* beam velocity under each wheel (4 x 5) */
    V_FBEAM = V_BV + 4 * N_CB,             /* results: force of each wheel on each beam (4 x 5) */
    V_FTIRE = V_FBEAM + 4 * N_CB,          /* total force of each tire (4) */
    V_APATCH = V_FTIRE + 4,                /* patch half-length of each tire (4) */
    V_ERR_TIRE = V_APATCH + 4, V_ERR_T, V_ERR_LO, V_ERR_HI,
    V_SIZE
};

#ifndef MBEJ_KERNEL_HASH
#define MBEJ_KERNEL_HASH "" /* set by the build: hash of this file (vehicle_fmu/kernel.py source_hash) */
#endif

#ifndef MBEJ_KERNEL_FLAGS
#define MBEJ_KERNEL_FLAGS "" /* set by the build: the compiler flags (vehicle_fmu/kernel_build.py flags_text) */
#endif

EXPORT const char *mbej_source_hash(void)
{
    return MBEJ_KERNEL_HASH;
}

EXPORT const char *mbej_build_flags(void)
{
    return MBEJ_KERNEL_FLAGS;
}

EXPORT const char *mbej_layout(void)
{
    static char text[1024];
    snprintf(text, sizeof text,
             "version=%d size=%d tire_n=%d nseg_max=%d n_cb=%d "
             "T_R0=%d T_KTR=%d T_CT=%d T_KB=%d T_BW=%d T_AST=%d T_YTS=%d T_BELT=%d T_PV=%d T_SUP=%d "
             "DT=%d ZSTART=%d SPEED=%d WHEELBASE=%d R0=%d NSEG=%d USE_GAPS=%d TIRES=%d SEGS=%d "
             "FSTATIC=%d MINV=%d CMAT=%d KMAT=%d NSTEPS=%d FIRST=%d STALE=%d TSET=%d TPART=%d X=%d VEL=%d "
             "ACC=%d APREV=%d FB=%d BY=%d BV=%d FBEAM=%d FTIRE=%d APATCH=%d ERR_TIRE=%d ERR_T=%d "
             "ERR_LO=%d ERR_HI=%d",
             LAYOUT_VERSION, V_SIZE, TIRE_N, NSEG_MAX, N_CB,
             T_R0, T_KTR, T_CT, T_KB, T_BW, T_AST, T_YTS, T_BELT, T_PV, T_SUP,
             V_DT, V_ZSTART, V_SPEED, V_WHEELBASE, V_R0, V_NSEG, V_USE_GAPS, V_TIRES, V_SEGS,
             V_FSTATIC, V_MINV, V_CMAT, V_KMAT, V_NSTEPS, V_FIRST, V_STALE, V_TSET, V_TPART, V_X, V_VEL,
             V_ACC, V_APREV, V_FB, V_BY, V_BV, V_FBEAM, V_FTIRE, V_APATCH, V_ERR_TIRE, V_ERR_T,
             V_ERR_LO, V_ERR_HI);
    return text;
}

/* ---------------------------------------------------------------------------- tire.py */
/* _line_interval: where the line A + g xi lies above the cap h(xi); returns 0 for None */
static int line_interval(double r0, double A, double g, double iv[4])
{
    double m = r0 - A;
    double D = g * g * r0 * r0 + A * (2.0 * r0 - A);
    if (D <= 0.0) {
        if (A >= r0) {
            iv[0] = -r0; iv[1] = r0; iv[2] = 0.0; iv[3] = 0.0;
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
        iv[0] = -r0; iv[1] = r0; iv[2] = 0.0; iv[3] = 0.0;
        return 1;
    }
    if (-r0 > lo)
        lo = -r0;
    if (r0 < hi)
        hi = r0;
    if (hi <= lo)
        return 0;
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

static double S_int(double r2, double r0, double x)
{
    return 0.5 * (x * sqrt(r2 - x * x) + r2 * asin(x / r0));
}

static double T_int(double r2, double x)
{
    double u = r2 - x * x;
    return -u * sqrt(u) / 3.0;
}

/* _bridge: one bridged gap; res = (q, dq, Pa, Pb, dPa, dPb) */
static void bridge(const double *tire, double c, double ydot_w, const double *gap, double res[6])
{
    double lo = gap[0], hi = gap[1], za = gap[2], zb = gap[3], wa = gap[4], va = gap[5], wb = gap[6],
           vb = gap[7];
    double r0 = tire[T_R0];
    double r2 = r0 * r0;
    double Ktr = tire[T_KTR];
    double CT = tire[T_CT];
    double ratio = CT / Ktr;
    double Lg = zb - za;
    double g = (wb - wa) / Lg;
    double p = (vb - va) / Lg;
    double A = c + wa - g * za;
    double e0 = (va - ydot_w) - p * za;
    double I1[4], I2[4];
    for (int k = 0; k < 6; k++)
        res[k] = 0.0;
    if (!line_interval(r0, A, g, I1))
        return;
    if (!line_interval(r0, A + ratio * e0, g + ratio * p, I2))
        return;
    double alpha = lo, beta = hi, da = 0.0, db = 0.0;
    if (I2[0] > alpha)
        alpha = I2[0];
    if (I1[0] > alpha) {
        alpha = I1[0];
        da = I1[2];
    }
    if (I2[1] < beta)
        beta = I2[1];
    if (I1[1] < beta) {
        beta = I1[1];
        db = I1[3];
    }
    if (beta <= alpha)
        return;
    double L = beta - alpha;
    double X1 = 0.5 * L * (alpha + beta);
    double X2 = L * (alpha * alpha + alpha * beta + beta * beta) / 3.0;
    double S = S_int(r2, r0, beta) - S_int(r2, r0, alpha);
    double T = T_int(r2, beta) - T_int(r2, alpha);
    double q = Ktr * ((A - r0) * L + g * X1 + S) + CT * (e0 * L + p * X1);
    double mom = Ktr * ((A - r0) * X1 + g * X2 + T) + CT * (e0 * X1 + p * X2);
    double dq = Ktr * L;
    double dm = Ktr * X1;
    if (db != 0.0) {
        double jb = CT * (e0 + p * beta);
        dq += jb * db;
        dm += jb * beta * db;
    }
    if (da != 0.0) {
        double ja = CT * (e0 + p * alpha);
        dq -= ja * da;
        dm -= ja * alpha * da;
    }
    if (q < 0.0)
        q = 0.0;
    double bw = tire[T_BW];
    res[0] = bw * q;
    res[1] = bw * dq;
    res[2] = bw * (zb * q - mom) / Lg;
    res[3] = bw * (mom - za * q) / Lg;
    res[4] = bw * (zb * dq - dm) / Lg;
    res[5] = bw * (dm - za * dq) / Lg;
}

/* _supported_length: res = (L, dL) */
static void supported_length(const double *tire, double c, int nseg, const double *segs, int ngap,
                             const double *gaps, double a, double res[2])
{
    double r0 = tire[T_R0];
    double bw = tire[T_BW];
    if (tire[T_PV] == 0.0) {
        double L = 2.0 * a;
        for (int k = 0; k < ngap; k++) {
            const double *gp = gaps + 8 * k;
            double lo = gp[0], hi = gp[1];
            double x0 = lo > -a ? lo : -a;
            double x1 = hi < a ? hi : a;
            if (x1 > x0)
                L -= (1.0 - bw) * (x1 - x0);
        }
        res[0] = L;
        res[1] = 0.0;
        return;
    }
    double L = 0.0, dL = 0.0;
    for (int k = 0; k < nseg; k++) {
        const double *s = segs + 4 * k;
        double lo = s[0], hi = s[1], w = s[2];
        double d = c + w;
        if (d <= 0.0)
            continue;
        double rho = d < r0 ? sqrt(d * (2.0 * r0 - d)) : r0;
        double alpha = lo > -rho ? lo : -rho;
        double beta = hi < rho ? hi : rho;
        if (beta <= alpha)
            continue;
        L += beta - alpha;
        if (rho < r0) {
            double slope = (r0 - d) / rho;
            if (beta == rho)
                dL += slope;
            if (alpha == -rho)
                dL += slope;
        }
    }
    if (bw > 0.0) {
        for (int k = 0; k < ngap; k++) {
            const double *gp = gaps + 8 * k;
            double lo = gp[0], hi = gp[1], za = gp[2], zb = gp[3], wa = gp[4], wb = gp[6];
            double g = (wb - wa) / (zb - za);
            double I1[4];
            if (!line_interval(r0, c + wa - g * za, g, I1))
                continue;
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
                L += bw * (beta - alpha);
                dL += bw * (dbeta - dalpha);
            }
        }
    }
    res[0] = L;
    res[1] = dL;
}

/* _tread_force: res = (F, dF_dd, f, a, df_dd, da_dd); out/dout (nseg), gout/dgout (2 ngap) */
static void tread_force(const double *tire, double c, double ydot_w, int nseg, const double *segs, int ngap,
                        const double *gaps, double res[6], double *out, double *dout, double *gout, double *dgout)
{
    double r0 = tire[T_R0];
    double f = 0.0;
    for (int k = 0; k < nseg; k++) {
        const double *s = segs + 4 * k;
        double lo = s[0], hi = s[1], w = s[2];
        double xi = (lo <= 0.0 && 0.0 <= hi) ? 0.0 : (lo > 0.0 ? lo : hi);
        double df = c + w - (r0 - sqrt(r0 * r0 - xi * xi));
        if (df > f)
            f = df;
    }
    double bw = tire[T_BW];
    int sup = tire[T_SUP] != 0.0;
    int use_gaps = ngap > 0 && (bw > 0.0 || sup);
    double dfdd = 1.0;
    if (use_gaps && bw > 0.0) {
        double fv = -INFINITY;
        for (int k = 0; k < ngap; k++) {
            const double *gp = gaps + 8 * k;
            double lo = gp[0], hi = gp[1], za = gp[2], zb = gp[3], wa = gp[4], wb = gp[6];
            double g = (wb - wa) / (zb - za);
            double xs = g * r0 / sqrt(1.0 + g * g);
            xs = xs < lo ? lo : (xs > hi ? hi : xs);
            double dv = c + wa + g * (xs - za) - (r0 - sqrt(r0 * r0 - xs * xs));
            if (dv > fv)
                fv = dv;
        }
        if (fv > f) {
            dfdd = f > 0.0 ? 1.0 : bw;
            f = f + bw * (fv - f);
        }
    }
    for (int k = 0; k < nseg; k++)
        out[k] = dout[k] = 0.0;
    for (int k = 0; k < 2 * ngap; k++)
        gout[k] = dgout[k] = 0.0;
    res[4] = 1.0;
    res[5] = 0.0;
    if (f <= 0.0) {
        res[0] = res[1] = res[2] = res[3] = 0.0;
        return;
    }
    double a = tire[T_PV] != 0.0 ? sqrt(f * (2.0 * r0 - f)) : tire[T_AST];
    double Ktr = tire[T_KTR];
    double CT = tire[T_CT];
    double ratio = CT / Ktr;
    double r2 = r0 * r0;
    double Q = 0.0, dQ = 0.0;
    for (int k = 0; k < nseg; k++) {
        const double *s = segs + 4 * k;
        double lo = s[0], hi = s[1], w = s[2], wdot = s[3];
        double d = c + w;
        double dd = wdot - ydot_w;
        double dmin = dd < 0.0 ? -ratio * dd : 0.0;
        double e = d - dmin;
        if (e <= 0.0)
            continue;
        double rho = e < r0 ? sqrt(e * (2.0 * r0 - e)) : r0;
        double alpha = lo > -rho ? lo : -rho;
        double beta = hi < rho ? hi : rho;
        if (beta <= alpha)
            continue;
        double L = beta - alpha;
        double Sb = 0.5 * (beta * sqrt(r2 - beta * beta) + r2 * asin(beta / r0));
        double Sa = 0.5 * (alpha * sqrt(r2 - alpha * alpha) + r2 * asin(alpha / r0));
        double q = Ktr * ((d - r0) * L + Sb - Sa) + CT * dd * L;
        if (q < 0.0)
            q = 0.0;
        Q += q;
        double dq = Ktr * L;
        if (dd > 0.0 && rho < r0) {
            double edge = CT * dd * (r0 - e) / rho;
            if (beta == rho)
                dq += edge;
            if (alpha == -rho)
                dq += edge;
        }
        dQ += dq;
        out[k] = q;
        dout[k] = dq;
    }
    if (use_gaps && bw > 0.0) {
        double b[6];
        for (int k = 0; k < ngap; k++) {
            bridge(tire, c, ydot_w, gaps + 8 * k, b);
            Q += b[0];
            dQ += b[1];
            gout[2 * k] = b[2];
            gout[2 * k + 1] = b[3];
            dgout[2 * k] = b[4];
            dgout[2 * k + 1] = b[5];
        }
    }
    res[4] = dfdd;
    double inv2a, shrink;
    if (sup) {
        double Ls[2];
        supported_length(tire, c, nseg, segs, use_gaps ? ngap : 0, gaps, a, Ls);
        double L = Ls[0], dL = Ls[1];
        if (!(L > 0.0)) {
            for (int k = 0; k < nseg; k++)
                out[k] = dout[k] = 0.0;
            for (int k = 0; k < 2 * ngap; k++)
                gout[k] = dgout[k] = 0.0;
            res[0] = res[1] = res[2] = res[3] = 0.0;
            return;
        }
        a = 0.5 * L;
        res[5] = 0.5 * dL;
        inv2a = 1.0 / L;
        shrink = dL / L;
    } else {
        inv2a = 0.5 / a;
        shrink = tire[T_PV] != 0.0 ? (r0 - f) / (a * a) : 0.0;
        if (dfdd != 1.0)
            shrink *= dfdd;
    }
    double F = Q * inv2a;
    double dF = dQ * inv2a - F * shrink;
    for (int k = 0; k < nseg; k++) {
        out[k] *= inv2a;
        dout[k] = dout[k] * inv2a - out[k] * shrink;
    }
    if (use_gaps && bw > 0.0) {
        for (int k = 0; k < 2 * ngap; k++) {
            gout[k] *= inv2a;
            dgout[k] = dgout[k] * inv2a - gout[k] * shrink;
        }
    }
    res[0] = F;
    res[1] = dF;
    res[2] = f;
    res[3] = a;
}

/* FlexibleRollerTire.contact: res = (F, f_b, a), or on failure (code 2) res = (lo, hi, x) */
static int contact(const double *tire, double y_w, double ydot_w, int nseg, const double *segs, int ngap,
                   const double *gaps, double f_b_guess, double res[3], double *out, double *gout)
{
    double dout[NSEG_MAX], dgout[2 * NGAP_MAX], tr[6];
    double c = tire[T_YTS] - y_w;
    if (tire[T_BELT] == 0.0) {
        tread_force(tire, c, ydot_w, nseg, segs, ngap, gaps, tr, out, dout, gout, dgout);
        res[0] = tr[0];
        res[1] = 0.0;
        res[2] = tr[0] > 0.0 ? tr[3] : 0.0;
        return 0;
    }
    double kb = tire[T_KB];
    double lo = 0.0;
    double top = segs[2];
    for (int k = 1; k < nseg; k++)
        if (segs[4 * k + 2] > top)
            top = segs[4 * k + 2];
    for (int k = 0; k < ngap; k++) {
        if (gaps[8 * k + 4] > top)
            top = gaps[8 * k + 4];
        if (gaps[8 * k + 6] > top)
            top = gaps[8 * k + 6];
    }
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
        tread_force(tire, c - x, ydot_w, nseg, segs, ngap, gaps, tr, out, dout, gout, dgout);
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
    return 2;
}

/* one tire's contact on raw segment and gap lists (tests; the layout of FlexibleRollerTire's
 * arguments: segs nseg x (lo, hi, w, wdot), gaps ngap x (lo, hi, za, zb, wa, va, wb, vb)) */
EXPORT long mbej_tread_force(const double *tire, double c, double ydot_w, long nseg, const double *segs,
                             long ngap, const double *gaps, double *res, double *out, double *dout,
                             double *gout, double *dgout)
{
    if (nseg > NSEG_MAX || ngap > NGAP_MAX || nseg < 0 || ngap < 0)
        return -1;
    tread_force(tire, c, ydot_w, (int)nseg, segs, (int)ngap, gaps, res, out, dout, gout, dgout);
    return 0;
}

EXPORT long mbej_contact(const double *tire, double y_w, double ydot_w, long nseg, const double *segs,
                         long ngap, const double *gaps, double f_b_guess, double *res, double *out, double *gout)
{
    if (nseg > NSEG_MAX || ngap > NGAP_MAX || nseg < 1 || ngap < 0)
        return -1;
    return contact(tire, y_w, ydot_w, (int)nseg, segs, (int)ngap, gaps, f_b_guess, res, out, gout);
}

/* ---------------------------------------------------------------------------- model.py */
/* Vehicle.surface and Vehicle._gaps: the segments and gaps under a tire at zk */
static void surface(const double *V, double zk, const double *by, const double *bv, double tau, int *nseg,
                    double *segs, int *tags, int *ngap, double *gaps, int *gtags)
{
    double r0 = V[V_R0];
    int ns = (int)V[V_NSEG];
    const double *sd = V + V_SEGS;
    int n = 0;
    for (int s = 0; s < ns; s++) {
        double lo = sd[4 * s], hi = sd[4 * s + 1], dh = sd[4 * s + 3];
        int i = (int)sd[4 * s + 2];
        double lo_k = lo - zk, hi_k = hi - zk;
        if (hi_k <= -r0 || lo_k >= r0)
            continue;
        lo_k = lo_k < -r0 ? -r0 : lo_k;
        hi_k = hi_k > r0 ? r0 : hi_k;
        double *o = segs + 4 * n;
        o[0] = lo_k;
        o[1] = hi_k;
        if (i < 0) {
            o[2] = dh;
            o[3] = 0.0;
        } else {
            double y = by[i] + bv[i] * tau;
            if (dh != 0.0)
                y += dh;
            o[2] = y;
            o[3] = bv[i];
        }
        tags[n++] = i;
    }
    *nseg = n;
    *ngap = 0;
    if (V[V_USE_GAPS] == 0.0)
        return;
    int m = 0;
    for (int s = 0; s + 1 < ns; s++) {
        double za = sd[4 * s + 1] - zk;
        double zb = sd[4 * (s + 1)] - zk;
        if (zb <= -r0 || za >= r0)
            continue;
        double *o = gaps + 8 * m;
        for (int e = 0; e < 2; e++) {
            const double *sg = sd + 4 * (s + e);
            int i = (int)sg[2];
            double dh = sg[3];
            if (i < 0) {
                o[4 + 2 * e] = dh;
                o[5 + 2 * e] = 0.0;
            } else {
                double y = by[i] + bv[i] * tau;
                if (dh != 0.0)
                    y += dh;
                o[4 + 2 * e] = y;
                o[5 + 2 * e] = bv[i];
            }
        }
        o[0] = -r0 > za ? -r0 : za;
        o[1] = r0 < zb ? r0 : zb;
        o[2] = za;
        o[3] = zb;
        gtags[2 * m] = (int)sd[4 * s + 2];
        gtags[2 * m + 1] = (int)sd[4 * (s + 1) + 2];
        m++;
    }
    *ngap = m;
}

/* Vehicle._tire: res = (F, f_b, a); row (5) receives the force on each centre beam */
static int vehicle_tire(double *V, int w, double zk, double y_w, double ydot_w, const double *by,
                        const double *bv, double tau, double f_b_guess, double res[3], double *row)
{
    double segs[4 * NSEG_MAX], gaps[8 * NGAP_MAX], out[NSEG_MAX], gout[2 * NGAP_MAX];
    int tags[NSEG_MAX], gtags[2 * NGAP_MAX], nseg, ngap;
    surface(V, zk, by, bv, tau, &nseg, segs, tags, &ngap, gaps, gtags);
    int rc = contact(V + V_TIRES + TIRE_N * w, y_w, ydot_w, nseg, segs, ngap, gaps, f_b_guess, res, out, gout);
    if (rc)
        return rc;
    for (int i = 0; i < N_CB; i++)
        row[i] = 0.0;
    for (int k = 0; k < nseg; k++)
        if (tags[k] >= 0)
            row[tags[k]] = out[k];
    for (int k = 0; k < ngap; k++) {
        if (gtags[2 * k] >= 0)
            row[gtags[2 * k]] += gout[2 * k];
        if (gtags[2 * k + 1] >= 0)
            row[gtags[2 * k + 1]] += gout[2 * k + 1];
    }
    return 0;
}

/* Vehicle._contact(t): contact of the four tires and the accelerations */
static int vehicle_contact(double *V, double t)
{
    double zf = V[V_ZSTART] + V[V_SPEED] * t;
    double zr = zf - V[V_WHEELBASE];
    double tau = t - V[V_TSET];
    double F_beam[4 * N_CB], F_tire[4], a_patch[4], res[3];
    double *X = V + V_X, *Vel = V + V_VEL;
    for (int w = 0; w < 4; w++) {
        double zk = w < 2 ? zf : zr;
        int rc = vehicle_tire(V, w, zk, X[3 + w], Vel[3 + w], V + V_BY + N_CB * w, V + V_BV + N_CB * w, tau,
                              V[V_FB + w], res, F_beam + N_CB * w);
        if (rc) {
            V[V_ERR_TIRE] = w;
            V[V_ERR_T] = t;
            V[V_ERR_LO] = res[0];
            V[V_ERR_HI] = res[1];
            return rc;
        }
        if (!isfinite(res[0])) {
            V[V_ERR_TIRE] = w;
            V[V_ERR_T] = t;
            return 1;
        }
        V[V_FB + w] = res[1];
        F_tire[w] = res[0];
        a_patch[w] = res[2];
    }
    for (int k = 0; k < 4 * N_CB; k++)
        V[V_FBEAM + k] = F_beam[k];
    for (int w = 0; w < 4; w++) {
        V[V_FTIRE + w] = F_tire[w];
        V[V_APATCH + w] = a_patch[w];
    }
    double R[N_DOF] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    for (int w = 0; w < 4; w++)
        R[3 + w] = F_tire[w] - V[V_FSTATIC + w];
    const double *Cm = V + V_CMAT, *Km = V + V_KMAT, *Minv = V + V_MINV;
    double *A = V + V_ACC;
    for (int i = 0; i < N_DOF; i++) {
        double cv = 0.0, kx = 0.0;
        for (int j = 0; j < N_DOF; j++) {
            cv += Cm[N_DOF * i + j] * Vel[j];
            kx += Km[N_DOF * i + j] * X[j];
        }
        A[i] = Minv[i] * (R[i] - cv - kx);
    }
    return 0;
}

EXPORT long mbej_vehicle_contact(double *V, double t)
{
    return vehicle_contact(V, t);
}

/* Vehicle.evaluate */
EXPORT long mbej_vehicle_evaluate(double *V)
{
    if (V[V_STALE] != 0.0) {
        int rc = vehicle_contact(V, V[V_NSTEPS] * V[V_DT] + V[V_TPART]);  /* Vehicle.t */
        if (rc)
            return rc;
        V[V_STALE] = 0.0;
    }
    return 0;
}

/* Vehicle.advance(n): evaluate, Zhai step (mbej_common/zhai.py zhai_update), n times */
EXPORT long mbej_vehicle_advance(double *V, long n)
{
    double dt = V[V_DT];
    double *X = V + V_X, *Vel = V + V_VEL, *A = V + V_ACC, *Ap = V + V_APREV;
    for (long s = 0; s < n; s++) {
        int rc = mbej_vehicle_evaluate(V);
        if (rc)
            return rc;
        if (V[V_FIRST] != 0.0) {
            for (int i = 0; i < N_DOF; i++) {
                double x = X[i] + Vel[i] * dt + 0.5 * A[i] * dt * dt;
                Vel[i] = Vel[i] + A[i] * dt;
                X[i] = x;
            }
        } else {
            for (int i = 0; i < N_DOF; i++) {
                double x = X[i] + Vel[i] * dt + (0.5 + PSI) * A[i] * dt * dt - PSI * Ap[i] * dt * dt;
                Vel[i] = Vel[i] + (1.0 + PHI) * A[i] * dt - PHI * Ap[i] * dt;
                X[i] = x;
            }
        }
        V[V_FIRST] = 0.0;
        for (int i = 0; i < N_DOF; i++)
            Ap[i] = A[i];
        V[V_NSTEPS] += 1.0;
        V[V_STALE] = 1.0;
    }
    return 0;
}

/* Vehicle.tire_contact / Vehicle._tire for one tire: res = (F, f_b, a), row (5) */
EXPORT long mbej_vehicle_tire(double *V, long w, double zk, double y_w, double ydot_w, const double *by,
                              const double *bv, double tau, double f_b_guess, double *res, double *row)
{
    if (w < 0 || w > 3)
        return -1;
    return vehicle_tire(V, (int)w, zk, y_w, ydot_w, by, bv, tau, f_b_guess, res, row);
}
