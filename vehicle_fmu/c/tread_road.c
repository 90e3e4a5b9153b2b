/* The tread on the road's pieces under a deck (issue 28): vehicle_fmu/tread_road.py in C, operation for
 * operation (see tire.h: ramp_prep once per contact, the pieces' loads per belt iteration). */
#include <math.h>

#include "pmath.h"

#include "chord.h"
#include "tire.h"

/* a piece's row of the prep (TIRE_PREP_N doubles): tread_road.py's rows and its S at the two ends */
enum { P_L, P_W, P_UL, P_UR, P_M, P_INNER, P_SL, P_SR, P_S };

/* ramp_prep: rows (L, W, ul, ur, m, inner, sl, sr, S(lo), S(hi)) per piece (S NaN until piece_S),
 * M (the largest m) and top (the highest end) after them */
void tire_ramp_prep(double r0, int nramp, const double *ramps, double *prep)
{
    double M = -INFINITY, top = -INFINITY;
    double r2 = r0 * r0;
    double prev = NAN, sr = 0.0;
    for (int k = 0; k < nramp; k++) {
        const double *rp = ramps + 4 * k;
        double lo = rp[0], hi = rp[1], wa = rp[2], g = rp[3];
        double L = hi - lo;
        double wb = wa + g * L;
        double sl = lo == prev ? sr : sqrt(r2 - lo * lo); /* consecutive pieces share their end */
        sr = sqrt(r2 - hi * hi);
        prev = hi;
        double ul = wa - (r0 - sl);
        double ur = wb - (r0 - sr);
        int inner = g * sl > lo && g * sr < hi;
        double m = inner ? chord_line_cap_max(r0, wa, g, lo, lo, hi) : (ul > ur ? ul : ur);
        double *p = prep + TIRE_PREP_N * k;
        p[P_L] = L;
        p[P_W] = 0.5 * L * (wa + wb);
        p[P_UL] = ul;
        p[P_UR] = ur;
        p[P_M] = m;
        p[P_INNER] = inner ? 1.0 : 0.0;
        p[P_SL] = sl;
        p[P_SR] = sr;
        p[P_S] = p[P_S + 1] = NAN;
        if (m > M)
            M = m;
        if (wa > top) /* a piece's highest point is one of its ends */
            top = wa;
        if (wb > top)
            top = wb;
    }
    prep[TIRE_PREP_N * nramp] = M;
    prep[TIRE_PREP_N * nramp + 1] = top;
}

/* piece_S: chord_S at end e (0: lo, 1: hi) of piece k, once per contact, shared with the neighbour */
static double piece_S(double r2, double r0, int nramp, const double *ramps, double *prep, int k, int e)
{
    double *slot = prep + TIRE_PREP_N * k + P_S + e;
    if (isnan(*slot)) {
        double x = ramps[4 * k + e];
        double v = chord_S_of(r2, r0, x, prep[TIRE_PREP_N * k + P_SL + e]);
        *slot = v;
        if (e) {
            if (k + 1 < nramp && ramps[4 * (k + 1)] == x)
                prep[TIRE_PREP_N * (k + 1) + P_S] = v;
        } else if (k > 0 && ramps[4 * (k - 1) + 1] == x) {
            prep[TIRE_PREP_N * (k - 1) + P_S + 1] = v;
        }
    }
    return *slot;
}

/* piece_load: line_load (tread.c) of road piece k, p = 0, loaded where Delta > emin; res = (q, dq) */
static int piece_load(const double *tire, double A, double g, double e0, double lo, double hi, double emin,
                      int nramp, const double *ramps, double *prep, int k, double res[2])
{
    double r0 = tire[T_R0];
    double r2 = r0 * r0;
    double Ktr = tire[T_KTR];
    double CT = tire[T_CT];
    double span[2];
    if (!chord_line_span(r0, A - emin, g, span))
        return 0;
    double alpha = lo, beta = hi;
    int ia = span[0] > alpha;
    int ib = span[1] < beta;
    if (ia)
        alpha = span[0];
    if (ib)
        beta = span[1];
    if (beta <= alpha)
        return 0;
    double L = beta - alpha;
    double X1 = 0.5 * L * (alpha + beta);
    double sa = 0.0, sb = 0.0, Sa, Sb;
    if (ib) {
        sb = sqrt(r2 - beta * beta);
        Sb = chord_S_of(r2, r0, beta, sb);
    } else {
        Sb = piece_S(r2, r0, nramp, ramps, prep, k, 1);
    }
    if (ia) {
        sa = sqrt(r2 - alpha * alpha);
        Sa = chord_S_of(r2, r0, alpha, sa);
    } else {
        Sa = piece_S(r2, r0, nramp, ramps, prep, k, 0);
    }
    double q = Ktr * ((A - r0) * L + g * X1 + (Sb - Sa)) + CT * (e0 * L + 0.0 * X1);
    double dq = Ktr * L;
    if (e0 > 0.0) { /* an end where Delta = 0 moves with d, and the integrand jumps there by C e0 */
        if (ib && beta < r0) {
            double db = -1.0 / (g - beta / sb);
            if (db != 0.0)
                dq += CT * (e0 + 0.0 * beta) * db;
        }
        if (ia && -r0 < alpha) {
            double da = -1.0 / (g - alpha / sa);
            if (da != 0.0)
                dq -= CT * (e0 + 0.0 * alpha) * da;
        }
    }
    if (q < 0.0)
        q = 0.0;
    res[0] = q;
    res[1] = dq;
    return 1;
}

/* road_load: *Q, *dQ with the road pieces' loads added (d = c - f_b, the deck at rest, dDelta/dt = e0,
 * loaded where Delta > emin): runs of consecutive pieces loaded all along (a run ends where the next piece
 * does not start at its end: the other deck), pieces loaded in part, the others skipped */
void tire_road_load(const double *tire, double d, double e0, double emin, int nramp, const double *ramps,
                    double *prep, double *Q, double *dQ)
{
    double r0 = tire[T_R0];
    double r2 = r0 * r0;
    double Ktr = tire[T_KTR];
    double CT = tire[T_CT];
    double q_sum = *Q, dq_sum = *dQ, r[2];
    int run = 0, k0 = 0, k1 = 0;
    double run_L = 0.0, run_W = 0.0;
    for (int k = 0; k < nramp; k++) {
        const double *rp = ramps + 4 * k, *p = prep + TIRE_PREP_N * k;
        double ul = p[P_UL], ur = p[P_UR];
        if (run && rp[0] != rp[-3]) { /* not where the run ends (the other deck): the run ends there */
            run = 0;
            double q = Ktr * ((d - r0) * run_L + run_W + piece_S(r2, r0, nramp, ramps, prep, k1, 1)
                              - piece_S(r2, r0, nramp, ramps, prep, k0, 0)) + CT * e0 * run_L;
            q_sum += q > 0.0 ? q : 0.0;
            dq_sum += Ktr * run_L;
        }
        if (d + ul > emin && d + ur > emin) {
            if (!run) {
                run = 1;
                k0 = k;
                run_L = 0.0;
                run_W = 0.0;
            }
            run_L += p[P_L];
            run_W += p[P_W];
            k1 = k;
            continue;
        }
        if (run) {
            run = 0;
            double q = Ktr * ((d - r0) * run_L + run_W + piece_S(r2, r0, nramp, ramps, prep, k1, 1)
                              - piece_S(r2, r0, nramp, ramps, prep, k0, 0)) + CT * e0 * run_L;
            q_sum += q > 0.0 ? q : 0.0;
            dq_sum += Ktr * run_L;
        }
        if (d + ul > emin || d + ur > emin || (p[P_INNER] != 0.0 && d + p[P_M] > emin)) {
            double lo = rp[0], hi = rp[1], wa = rp[2], g = rp[3];
            if (piece_load(tire, d + wa - g * lo, g, e0, lo, hi, emin, nramp, ramps, prep, k, r)) {
                q_sum += r[0];
                dq_sum += r[1];
            }
        }
    }
    if (run) {
        double q = Ktr * ((d - r0) * run_L + run_W + piece_S(r2, r0, nramp, ramps, prep, k1, 1)
                          - piece_S(r2, r0, nramp, ramps, prep, k0, 0)) + CT * e0 * run_L;
        q_sum += q > 0.0 ? q : 0.0;
        dq_sum += Ktr * run_L;
    }
    *Q = q_sum;
    *dQ = dq_sum;
}
