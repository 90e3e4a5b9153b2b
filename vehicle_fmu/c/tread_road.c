/* The tread on the road's pieces under a deck (issue 28): vehicle_fmu/tread_road.py in C, operation for
 * operation (see tire.h: ramp_prep once per contact, the pieces' loads per belt iteration). */
#include <math.h>

#include "pmath.h"

#include "chord.h"
#include "tire.h"

/* a piece's row of the prep (TIRE_PREP_N doubles): tread_road.py's rows */
enum { P_L, P_W, P_UL, P_UR, P_M, P_SL, P_SR };

/* inner_max: chord_line_cap_max(r0, wa, g, lo, lo, hi) of a piece whose top lies inside it, with
 * sqrt(r0^2 - xs^2) = r0 / sqrt(1 + g^2) at the top xs = g r0 / sqrt(1 + g^2) (one square root, not two);
 * at an xs clipped to an end (round-off), that end's ul or ur (chord_line_cap_max's bits there) */
static inline double inner_max(double r0, double wa, double g, double lo, double hi, double ul, double ur)
{
    double t = sqrt(1.0 + g * g);
    double xs = g * r0 / t;
    if (xs < lo)
        return ul;
    if (xs > hi)
        return ur;
    return wa + g * (xs - lo) - (r0 - r0 / t);
}

/* ramp_prep: rows (L, W, ul, ur, m, sl, sr) per piece (ul, ur: w - h at its ends, m the largest w - h on it), M (the largest m) and top (the highest end) after them */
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
        double m = ul > ur ? ul : ur;
        if (g * sl > lo && g * sr < hi) { /* the slope of the cap h' = xi / sqrt(r0^2 - xi^2) passes g */
            double top_in = inner_max(r0, wa, g, lo, hi, ul, ur);
            if (top_in > m)
                m = top_in;
        }
        double *p = prep + TIRE_PREP_N * k;
        p[P_L] = L;
        p[P_W] = 0.5 * L * (wa + wb);
        p[P_UL] = ul;
        p[P_UR] = ur;
        p[P_M] = m;
        p[P_SL] = sl;
        p[P_SR] = sr;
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

/* line_root: chord_line_span's upper (up = 1) or lower (up = 0) end where that end is a root on the cap, the
 * same bits, in *x and 1; 0 where line_span's other branches would decide (D <= 0, the root off the cap) */
static inline int line_root(double r0, double A, double g, int up, double *x)
{
    double m = r0 - A;
    double D = g * g * r0 * r0 + A * (2.0 * r0 - A);
    if (D <= 0.0)
        return 0;
    double sD = sqrt(D);
    double mg = m * g;
    double xr;
    if (mg >= 0.0) {
        double q = mg + sD;
        xr = up ? q / (1.0 + g * g) : -A * (2.0 * r0 - A) / q;
    } else {
        double q = mg - sD;
        xr = up ? -A * (2.0 * r0 - A) / q : q / (1.0 + g * g);
    }
    if (!(m - g * xr >= 0.0))
        return 0;
    *x = xr;
    return 1;
}

/* piece_part: the part of road piece k loaded in part, line_span's interval of Delta > emin on [lo, hi]
 * (A = d + wa - g lo); side 1: lo is loaded and hi not, so the interval ends at the upper root (2: starts at
 * the lower root; 0: either, line_span): pt = (alpha, beta, sa, sb, dqe) and ends = ia + 2 ib (an end at a crossing), or -1
 * (nothing loaded).  At a crossing Delta = emin, so sqrt(r0^2 - xi^2) = (r0 - (A - emin)) - g xi there
 * (no square root); dqe: the derivative's part of the ends that move with d (e0 > 0) */
static inline int piece_part(double r0, double CT, double A, double g, double e0, double lo, double hi,
                             double emin, int side, double pt[5])
{
    double span[2], x;
    double alpha = lo, beta = hi;
    int ia = 0, ib = 0;
    if (side && line_root(r0, A - emin, g, side == 1, &x)) { /* one root: the concave Delta crosses once */
        if (side == 1) {
            ib = x < hi;
            if (ib)
                beta = x;
        } else {
            ia = x > lo;
            if (ia)
                alpha = x;
        }
    } else {
        if (!chord_line_span(r0, A - emin, g, span))
            return -1;
        ia = span[0] > alpha;
        ib = span[1] < beta;
        if (ia)
            alpha = span[0];
        if (ib)
            beta = span[1];
    }
    if (beta <= alpha)
        return -1;
    double m = r0 - (A - emin);
    double sa = ia ? m - g * alpha : 0.0, sb = ib ? m - g * beta : 0.0;
    double dqe = 0.0;
    if (e0 > 0.0) { /* an end where Delta = emin moves with d, and the integrand jumps there by C e0 */
        if (ib && beta < r0) {
            double db = -sb / (g * sb - beta); /* -1 / (g - beta / sb): one division */
            if (db != 0.0)
                dqe += CT * e0 * db;
        }
        if (ia && -r0 < alpha) {
            double da = -sa / (g * sa - alpha);
            if (da != 0.0)
                dqe -= CT * e0 * da;
        }
    }
    pt[0] = alpha;
    pt[1] = beta;
    pt[2] = sa;
    pt[3] = sb;
    pt[4] = dqe;
    return ia + 2 * ib;
}

/* S_diff: S(xb) - S(xa), the integral of sqrt(r0^2 - xi^2) from xa to xb given sa, sb, its values there:
 * one asin by asin(u) - asin(v) = asin(u sqrt(1 - v^2) - v sqrt(1 - u^2)) (u = xb / r0, v = xa / r0) where
 * u^2 + v^2 <= 1/2 (the difference at most pi/3 if of opposite signs, pi/4 if not: far from asin's
 * edge), else S at each end */
static inline double S_diff(double r2, double r0, double xa, double sa, double xb, double sb)
{
    if (xa * xa + xb * xb <= 0.5 * r2)
        return 0.5 * ((xb * sb - xa * sa) + r2 * pm_asin((xb * sa - xa * sb) / r2));
    return chord_S_of(r2, r0, xb, sb) - chord_S_of(r2, r0, xa, sa);
}

/* road_load: *Q, *dQ with the road pieces' load added (d = c - f_b, the deck at rest, dDelta/dt = e0,
 * loaded where Delta > emin), one closed form for all pieces: Ktr ((d - r0) L + W + S) + C e0 L with L the
 * loaded length, W the integral of the elevation over it and S the sum of the integrals of sqrt(r0^2 - xi^2)
 * over the loaded intervals (S_diff).  A piece loaded at both ends is loaded all along
 * (Delta is concave on it); one loaded in part takes piece_part's interval; the others add nothing.  Where
 * a loaded interval ends at a piece's end and the next piece's starts there (the pieces meet: not so
 * across the joint), the interval goes on. */
void tire_road_load(const double *tire, double d, double e0, double emin, int nramp, const double *ramps,
                    const double *prep, double *Q, double *dQ)
{
    double r0 = tire[T_R0];
    double r2 = r0 * r0;
    double Ktr = tire[T_KTR];
    double CT = tire[T_CT];
    double thr = emin - d; /* loaded where w - h > emin - d */
    double L_sum = 0.0, W_sum = 0.0, S_sum = 0.0, dqe = 0.0, pt[5], xa = 0.0, sa = 0.0;
    int pend = 0, any = 0; /* pend: the interval open at xa (sa its root) reached the previous piece's hi */
    for (int k = 0; k < nramp; k++) {
        const double *rp = ramps + 4 * k, *p = prep + TIRE_PREP_N * k;
        double lo = rp[0];
        int ends;
        double L, W;
        int l = p[P_UL] > thr, r = p[P_UR] > thr;
        if (l && r) { /* loaded at both ends */
            ends = 0;
            L = p[P_L];
            W = p[P_W];
        } else if (l || r || p[P_M] > thr) { /* loaded somewhere */
            double wa = rp[2], g = rp[3];
            ends = piece_part(r0, CT, d + wa - g * lo, g, e0, lo, rp[1], emin, l ? 1 : (r ? 2 : 0), pt);
            if (ends >= 0) {
                L = pt[1] - pt[0];
                W = L * (wa + g * (0.5 * (pt[0] + pt[1]) - lo));
                dqe += pt[4];
            }
        } else {
            ends = -1;
        }
        if (ends < 0) {
            if (pend) {
                S_sum += S_diff(r2, r0, xa, sa, rp[-3], p[P_SR - TIRE_PREP_N]);
                pend = 0;
            }
            continue;
        }
        if (!(pend && !(ends & 1) && lo == rp[-3])) { /* else the open interval goes on */
            if (pend)
                S_sum += S_diff(r2, r0, xa, sa, rp[-3], p[P_SR - TIRE_PREP_N]);
            xa = ends & 1 ? pt[0] : lo;
            sa = ends & 1 ? pt[2] : p[P_SL];
        }
        if (ends & 2) {
            S_sum += S_diff(r2, r0, xa, sa, pt[1], pt[3]);
            pend = 0;
        } else {
            pend = 1;
        }
        L_sum += L;
        W_sum += W;
        any = 1;
    }
    if (pend)
        S_sum += S_diff(r2, r0, xa, sa, ramps[4 * nramp - 3], prep[TIRE_PREP_N * (nramp - 1) + P_SR]);
    if (any) {
        double q = Ktr * ((d - r0) * L_sum + W_sum + S_sum) + CT * e0 * L_sum;
        *Q += q > 0.0 ? q : 0.0; /* q < 0: round-off only */
        *dQ += Ktr * L_sum + dqe;
    }
}
