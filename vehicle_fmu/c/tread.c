/* The tread force on the supporting segments and bridged gaps: vehicle_fmu/tread.py in C, operation
 * for operation (same operations, comparisons and branches; see tire.h). */
#include <math.h>

#include "pmath.h"

#include "chord.h"
#include "tire.h"

/* line_load: the tread load over [lo, hi] on Delta = A + g xi - h(xi), dDelta/dt = e0 + p xi, per
 * unit 1/(2a); res = (q, dq, m, dm) and 1 (m, dm 0.0 unless moment), or 0 if nothing is loaded (a road
 * piece, a surface at rest: tread_road.c's road_load, rearranged) */
static int line_load(const double *tire, double A, double g, double e0, double p, double lo, double hi,
                     int moment, double res[4])
{
    double r0 = tire[T_R0];
    double r2 = r0 * r0;
    double Ktr = tire[T_KTR];
    double CT = tire[T_CT];
    double I1[4], I2[4];
    double alpha = lo, beta = hi, da = 0.0, db = 0.0;
    double ratio = CT / Ktr;
    if (!chord_line_interval(r0, A, g, I1))
        return 0;
    if (!chord_line_interval(r0, A + ratio * e0, g + ratio * p, I2))
        return 0;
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
        return 0;
    double L = beta - alpha;
    double X1 = 0.5 * L * (alpha + beta);
    double S = chord_S(r2, r0, beta) - chord_S(r2, r0, alpha);
    double q = Ktr * ((A - r0) * L + g * X1 + S) + CT * (e0 * L + p * X1);
    double dq = Ktr * L;
    double mom = 0.0, dm = 0.0;
    if (moment) {
        double X2 = L * (alpha * alpha + alpha * beta + beta * beta) / 3.0;
        double T = chord_T(r2, beta) - chord_T(r2, alpha);
        mom = Ktr * ((A - r0) * X1 + g * X2 + T) + CT * (e0 * X1 + p * X2);
        dm = Ktr * X1;
    }
    if (db != 0.0) {
        double jb = CT * (e0 + p * beta);
        dq += jb * db;
        if (moment)
            dm += jb * beta * db;
    }
    if (da != 0.0) {
        double ja = CT * (e0 + p * alpha);
        dq -= ja * da;
        if (moment)
            dm -= ja * alpha * da;
    }
    if (q < 0.0)
        q = 0.0;
    res[0] = q;
    res[1] = dq;
    res[2] = mom;
    res[3] = dm;
    return 1;
}

/* _bridge: one bridged gap; res = (q, dq, Pa, Pb, dPa, dPb) */
static void bridge(const double *tire, double c, double ydot_w, const double *gap, double res[6])
{
    double lo = gap[0], hi = gap[1], za = gap[2], zb = gap[3], wa = gap[4], va = gap[5], wb = gap[6],
           vb = gap[7];
    double Lg = zb - za;
    double g = (wb - wa) / Lg;
    double p = (vb - va) / Lg;
    double A = c + wa - g * za;
    double e0 = (va - ydot_w) - p * za;
    double r[4];
    for (int k = 0; k < 6; k++)
        res[k] = 0.0;
    if (!line_load(tire, A, g, e0, p, lo, hi, 1, r))
        return;
    double q = r[0], dq = r[1], mom = r[2], dm = r[3];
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
                             const double *gaps, double a, int nramp, const double *ramps, double res[2])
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
    double lc[2];
    for (int k = 0; k < nramp; k++) { /* sloped road pieces: real supports */
        const double *rp = ramps + 4 * k;
        double lo = rp[0], hi = rp[1], wa = rp[2], g = rp[3];
        if (chord_line_contact(r0, c + wa - g * lo, g, lo, hi, lc)) {
            L += lc[0];
            dL += lc[1];
        }
    }
    if (bw > 0.0) {
        for (int k = 0; k < ngap; k++) {
            const double *gp = gaps + 8 * k;
            double lo = gp[0], hi = gp[1], za = gp[2], zb = gp[3], wa = gp[4], wb = gp[6];
            double g = (wb - wa) / (zb - za);
            if (chord_line_contact(r0, c + wa - g * za, g, lo, hi, lc)) {
                L += bw * lc[0];
                dL += bw * lc[1];
            }
        }
    }
    res[0] = L;
    res[1] = dL;
}

/* _tread_force: res = (F, dF_dd, f, a, df_dd, da_dd); out/dout (nseg), gout/dgout (2 ngap) */
void tire_tread_force(const double *tire, double c, double ydot_w, int nseg, const double *segs, int ngap,
                        const double *gaps, int nramp, const double *ramps, double *prep, double res[6], double *out,
                        double *dout, double *gout, double *dgout)
{
    double r0 = tire[T_R0];
    double local[TIRE_PREP_SIZE];
    if (nramp > 0 && !prep) {
        tire_ramp_prep(r0, nramp, ramps, local);
        prep = local;
    }
    double f = 0.0;
    for (int k = 0; k < nseg; k++) {
        const double *s = segs + 4 * k;
        double lo = s[0], hi = s[1], w = s[2];
        double xi = (lo <= 0.0 && 0.0 <= hi) ? 0.0 : (lo > 0.0 ? lo : hi);
        double df = c + w - (r0 - sqrt(r0 * r0 - xi * xi));
        if (df > f)
            f = df;
    }
    if (nramp > 0) {
        double df = c + prep[TIRE_PREP_N * nramp]; /* the largest deflection on the road pieces */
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
            double dv = chord_line_cap_max(r0, c + wa, g, za, lo, hi);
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
        double Sb = 0.5 * (beta * sqrt(r2 - beta * beta) + r2 * pm_asin(beta / r0));
        double Sa = 0.5 * (alpha * sqrt(r2 - alpha * alpha) + r2 * pm_asin(alpha / r0));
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
    if (nramp > 0) {
        /* sloped road pieces, the deck at rest: runs of pieces loaded all along, pieces loaded in part,
         * the others skipped (tread_road.c) */
        double e0 = -ydot_w;
        double emin = e0 < 0.0 ? -ratio * e0 : 0.0;
        tire_road_load(tire, c, e0, emin, nramp, ramps, prep, &Q, &dQ);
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
        supported_length(tire, c, nseg, segs, use_gaps ? ngap : 0, gaps, a, nramp, ramps, Ls);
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
