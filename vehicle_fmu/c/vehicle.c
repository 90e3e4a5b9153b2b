/* The 7-DOF vehicle: setup from the parameters (vehicle_fmu/assembly.py, the checks of
 * vehicle_fmu/params.py), the contact of the four tires (Vehicle._contact, _tire, surface) and Zhai
 * steps of any length (Vehicle.advance, advance_span; mbej_common/zhai.py, clock.py), in C, operation
 * for operation (see vehicle.h).  The one exception to bit-identity with the Python reference: the
 * 7 x 7 products of the accelerations and the 4-term sums of the matrices, which numpy hands to BLAS
 * (its own summation order and fused multiply-adds): round-off, ~1e-16 relative. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MBEJ_PARAM_TABLE
#include "tire.h"
#include "vehicle.h"

#define PSI 0.5 /* Zhai parameters after the first step (mbej_common/zhai.py) */
#define PHI 0.5

static const char *const WHEEL_NAMES[4] = MBEJ_WHEELS;

/* ---------------------------------------------------------------------------- messages */
void vehicle_repr(double x, char *out, size_t n)
{
    if (isnan(x)) {
        snprintf(out, n, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(out, n, x > 0 ? "inf" : "-inf");
        return;
    }
    if (x == 0.0) {
        snprintf(out, n, signbit(x) ? "-0.0" : "0.0");
        return;
    }
    /* the shortest digits that read back as x (Python's repr), then Python's layout of them */
    char e[64];
    int p;
    for (p = 1; p < 17; p++) {
        snprintf(e, sizeof e, "%.*e", p - 1, x);
        if (strtod(e, NULL) == x)
            break;
    }
    snprintf(e, sizeof e, "%.*e", p - 1, x);
    char digits[32];
    int nd = 0, neg = x < 0, exp10 = 0;
    const char *q = e;
    for (; *q && *q != 'e' && *q != 'E'; q++)
        if (*q >= '0' && *q <= '9' && nd < 31)
            digits[nd++] = *q;
    digits[nd] = 0;
    if (*q)
        exp10 = atoi(q + 1);
    while (nd > 1 && digits[nd - 1] == '0')
        digits[--nd] = 0;
    int decpt = exp10 + 1; /* digits d1 d2 ... = 0.d1d2... x 10^decpt */
    char buf[96];
    int k = 0;
    if (neg)
        buf[k++] = '-';
    if (-4 < decpt && decpt <= 16) {
        if (decpt <= 0) {
            buf[k++] = '0';
            buf[k++] = '.';
            for (int z = 0; z < -decpt; z++)
                buf[k++] = '0';
            for (int d = 0; d < nd; d++)
                buf[k++] = digits[d];
        } else if (decpt >= nd) {
            for (int d = 0; d < nd; d++)
                buf[k++] = digits[d];
            for (int z = nd; z < decpt; z++)
                buf[k++] = '0';
            buf[k++] = '.';
            buf[k++] = '0';
        } else {
            for (int d = 0; d < nd; d++) {
                if (d == decpt)
                    buf[k++] = '.';
                buf[k++] = digits[d];
            }
        }
        buf[k] = 0;
    } else {
        buf[k++] = digits[0];
        if (nd > 1) {
            buf[k++] = '.';
            for (int d = 1; d < nd; d++)
                buf[k++] = digits[d];
        }
        snprintf(buf + k, sizeof buf - k, "e%c%02d", decpt - 1 < 0 ? '-' : '+', abs(decpt - 1));
    }
    snprintf(out, n, "%s", buf);
}

/* "parameter <name> = <value> is out of range: it must be <rule>" (mbej_common.parameters.ParameterError) */
static int param_error(const double *V, int k, const char *rule, int *bad, char *msg, size_t n)
{
    char value[64];
    if (PARAM_INFO[k].boolean)
        snprintf(value, sizeof value, "%s", V[V_PARAMS + k] != 0.0 ? "True" : "False");
    else
        vehicle_repr(V[V_PARAMS + k], value, sizeof value);
    snprintf(msg, n, "parameter %s = %s is out of range: it must be %s", PARAM_INFO[k].name, value, rule);
    if (bad)
        *bad = k;
    return VEHICLE_EPARAM;
}

/* a rule with a value in it, and the unit (mbej_common.parameters._with_unit) */
static const char *rule_with(char *buf, size_t n, const char *text, double value, const char *unit)
{
    char r[64];
    vehicle_repr(value, r, sizeof r);
    snprintf(buf, n, "%s%s%s%s", text, r, unit[0] ? " " : "", unit);
    return buf;
}

/* the ranges of one parameter group (VehicleParams, SurfaceParams, RunParams), in field order */
static int check_ranges(const double *V, int group, int *bad, char *msg, size_t n)
{
    for (int k = 0; k < N_PARAMS; k++) {
        const ParamInfo *p = &PARAM_INFO[k];
        if (p->group != group || !p->ranged)
            continue;
        double v = V[V_PARAMS + k];
        int ok = isfinite(v) && (p->lo_open ? v > p->lo : v >= p->lo) && (p->hi_open ? v < p->hi : v <= p->hi);
        if (!ok)
            return param_error(V, k, p->rule, bad, msg, n);
    }
    return 0;
}

/* the parameter checks of vehicle_fmu/params.py in its order: each group's ranges, then its
 * cross-field conditions */
static int check_parameters(const double *V, int *bad, char *msg, size_t n)
{
    const double *P = V + V_PARAMS;
    char rule[256];
    int rc;
    if ((rc = check_ranges(V, 0, bad, msg, n)))
        return rc;
    if (!(P[P_a_s] < P[P_r0]))
        return param_error(V, P_a_s, rule_with(rule, sizeof rule, "< r0 = ", P[P_r0], "m"), bad, msg, n);
    if ((rc = check_ranges(V, 1, bad, msg, n)))
        return rc;
    static const int offsets[6] = {P_dh_1, P_dh_2, P_dh_3, P_dh_4, P_dh_5, P_exit_step};
    for (int k = 0; k < 6; k++)
        if (!(fabs(P[offsets[k]]) < P[P_HZ]))
            return param_error(V, offsets[k], rule_with(rule, sizeof rule, "of magnitude < HZ = ", P[P_HZ], "m"),
                               bad, msg, n);
    return check_ranges(V, 2, bad, msg, n);
}

/* ---------------------------------------------------------------------------- setup (assembly.py) */
void vehicle_init(double *V)
{
    for (int k = 0; k < V_SIZE; k++)
        V[k] = 0.0;
    V[V_VERSION] = LAYOUT_VERSION;
}


int vehicle_setup(double *V, int *bad, char *msg, size_t n)
{
    const double *P = V + V_PARAMS;
    int rc = check_parameters(V, bad, msg, n);
    if (rc)
        return rc;
    int bad_local = -1;
    /* static_tire_loads */
    double L = P[P_l1] + P[P_l2];
    double F1 = P[P_m_C] * MBEJ_G * P[P_l2] / (2 * L) + P[P_m_w1] * MBEJ_G;
    double F2 = P[P_m_C] * MBEJ_G * P[P_l1] / (2 * L) + P[P_m_w2] * MBEJ_G;
    double F_static[4] = {F1, F1, F2, F2};
    for (int w = 0; w < 4; w++)
        V[V_FSTATIC + w] = F_static[w];
    /* vehicle_matrices: T, C = T' diag(c_s) T, K = T' diag(k_s) T, M */
    double arms[4] = {P[P_l1], P[P_l1], -P[P_l2], -P[P_l2]};
    double sides[4] = {1.0, -1.0, 1.0, -1.0};
    double half[4] = {P[P_b1], P[P_b1], P[P_b2], P[P_b2]};
    double ks[4] = {P[P_k_s1], P[P_k_s1], P[P_k_s2], P[P_k_s2]};
    double cs[4] = {P[P_c_s1], P[P_c_s1], P[P_c_s2], P[P_c_s2]};
    double *T = V + V_TMAT;
    for (int k = 0; k < 4 * N_DOF; k++)
        T[k] = 0.0;
    for (int w = 0; w < 4; w++) {
        T[N_DOF * w + 0] = 1.0;
        T[N_DOF * w + 1] = arms[w];
        T[N_DOF * w + 2] = sides[w] * half[w];
        T[N_DOF * w + 3 + w] = -1.0;
    }
    for (int i = 0; i < N_DOF; i++)
        for (int j = 0; j < N_DOF; j++) {
            double c = 0.0, k = 0.0;
            for (int w = 0; w < 4; w++) {
                c += T[N_DOF * w + i] * cs[w] * T[N_DOF * w + j];
                k += T[N_DOF * w + i] * ks[w] * T[N_DOF * w + j];
            }
            V[V_CMAT + N_DOF * i + j] = c;
            V[V_KMAT + N_DOF * i + j] = k;
        }
    double mdiag[N_DOF] = {P[P_m_C], P[P_I_theta], P[P_I_phi], P[P_m_w1], P[P_m_w1], P[P_m_w2], P[P_m_w2]};
    for (int i = 0; i < N_DOF; i++) {
        V[V_MDIAG + i] = mdiag[i];
        V[V_MINV + i] = 1.0 / mdiag[i];
    }
    /* the tires (FlexibleRollerTire), in wheel order */
    double K_T[4] = {P[P_K_T1], P[P_K_T1], P[P_K_T2], P[P_K_T2]};
    double C_T[4] = {P[P_C_T1], P[P_C_T1], P[P_C_T2], P[P_C_T2]};
    int belt = P[P_belt] != 0.0, pv = P[P_patch_variable] != 0.0, sup = P[P_patch_supported] != 0.0;
    for (int w = 0; w < 4; w++) {
        char why[256];
        rc = tire_calibrate(V + V_TIRES + TIRE_N * w, F_static[w], K_T[w], C_T[w], P[P_r0], P[P_a_s], belt, pv,
                            P[P_bridging], sup, &bad_local, why, sizeof why);
        if (rc == TIRE_EPARAM)
            return param_error(V, bad_local, why, bad, msg, n);
        if (rc) {
            snprintf(msg, n, "tire %s cannot be calibrated for its static load %.4g N: %s", WHEEL_NAMES[w],
                     F_static[w], why);
            return VEHICLE_ECALIB;
        }
    }
    if (sup && !pv && P[P_bridging] < 1.0) {
        /* the frozen patch [-a_s, a_s] must always keep some support: it must not fit into a gap */
        if (!(P[P_B] < 2.0 * P[P_a_s])) {
            char rule[320], r[64];
            vehicle_repr(2.0 * P[P_a_s], r, sizeof r);
            snprintf(rule, sizeof rule, "< 2 a_s = %s m when the frozen patch is spread over its supported part "
                     "(patch_supported with patch_variable off and bridging < 1)", r);
            return param_error(V, P_B, rule, bad, msg, n);
        }
    }
    /* run constants, wheel paths */
    V[V_DT] = P[P_dt];
    V[V_ZSTART] = P[P_z_start];
    V[V_SPEED] = P[P_v];
    V[V_WHEELBASE] = P[P_l1] + P[P_l2];
    V[V_R0] = P[P_r0];
    double xc = P[P_x_LR] + P[P_b2];
    V[V_XWHEELS + 0] = xc - P[P_b1];
    V[V_XWHEELS + 1] = xc + P[P_b1];
    V[V_XWHEELS + 2] = xc - P[P_b2];
    V[V_XWHEELS + 3] = xc + P[P_b2];
    /* supporting segments along z: approach deck, the centre-beam tops, exit deck */
    double B = P[P_B], BZ = P[P_BZ];
    double dh[N_CB] = {P[P_dh_1], P[P_dh_2], P[P_dh_3], P[P_dh_4], P[P_dh_5]};
    double W = (N_CB + 1) * B + N_CB * BZ;
    double *S = V + V_SEGS;
    S[0] = -INFINITY, S[1] = 0.0, S[2] = -1.0, S[3] = 0.0;
    for (int i = 1; i <= N_CB; i++) {
        double *s = S + 4 * i;
        s[0] = i * B + (i - 1) * BZ;
        s[1] = i * (B + BZ);
        s[2] = i - 1;
        s[3] = dh[i - 1];
    }
    double *x = S + 4 * (N_CB + 1);
    x[0] = W, x[1] = INFINITY, x[2] = -1.0, x[3] = P[P_exit_step];
    V[V_NSEG] = N_CB + 2;
    /* the gaps between consecutive segments are needed for bridging and the supported patch */
    V[V_USE_GAPS] = (P[P_bridging] > 0.0 || sup) ? 1.0 : 0.0;
    return 0;
}

/* ---------------------------------------------------------------------------- model.py */
/* Vehicle.surface and Vehicle._gaps: the segments and gaps under a tire at zk */
void vehicle_surface(const double *V, double zk, const double *by, const double *bv, double tau, int *nseg,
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
int vehicle_tire(double *V, int w, double zk, double y_w, double ydot_w, const double *by,
                        const double *bv, double tau, double f_b_guess, double res[3], double *row)
{
    double segs[4 * NSEG_MAX], gaps[8 * NGAP_MAX], out[NSEG_MAX], gout[2 * NGAP_MAX];
    int tags[NSEG_MAX], gtags[2 * NGAP_MAX], nseg, ngap;
    vehicle_surface(V, zk, by, bv, tau, &nseg, segs, tags, &ngap, gaps, gtags);
    int rc = tire_contact(V + V_TIRES + TIRE_N * w, y_w, ydot_w, nseg, segs, ngap, gaps, f_b_guess, res, out, gout);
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
int vehicle_contact(double *V, double t)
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
    V[V_ZAXLES] = zf;
    V[V_ZAXLES + 1] = zr;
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


double vehicle_time(const double *V)
{
    return V[V_NSTEPS] * V[V_DT] + (V[V_TPART] + V[V_TPART + 1]);
}

double vehicle_step(const double *V)
{
    return V[V_DT];
}

void vehicle_error_text(const double *V, int rc, char *msg, size_t n)
{
    int w = (int)V[V_ERR_TIRE];
    char a[64], b[64];
    if (w < 0 || w > 3)
        w = 0;
    if (rc == VEHICLE_ENONFINITE) {
        vehicle_repr(V[V_ERR_T], a, sizeof a);
        snprintf(msg, n, "tire %s: non-finite contact force at t = %s s", WHEEL_NAMES[w], a);
    } else if (rc == VEHICLE_ENOROOT) {
        vehicle_repr(V[V_ERR_LO], a, sizeof a);
        vehicle_repr(V[V_ERR_HI], b, sizeof b);
        snprintf(msg, n, "belt displacement did not converge (bracket %s..%s; tire %s)", a, b, WHEEL_NAMES[w]);
    } else if (rc) {
        snprintf(msg, n, "vehicle model error %d", rc);
    }
}

static int failed(const double *V, int rc, char *msg, size_t n)
{
    if (rc && msg)
        vehicle_error_text(V, rc, msg, n);
    return rc;
}

int vehicle_evaluate(double *V, char *msg, size_t n)
{
    if (V[V_STALE] != 0.0) {
        int rc = vehicle_contact(V, vehicle_time(V));
        if (rc)
            return failed(V, rc, msg, n);
        V[V_STALE] = 0.0;
    }
    return 0;
}

void vehicle_beams_set(double *V)
{
    V[V_TSET] = vehicle_time(V);
    V[V_STALE] = 1.0;
}

int vehicle_reset(double *V, char *msg, size_t n)
{
    for (int k = V_NSTEPS; k < V_SIZE; k++)
        V[k] = 0.0;
    V[V_FIRST] = 1.0;
    for (int w = 0; w < 4; w++)
        V[V_FB + w] = V[V_TIRES + TIRE_N * w + T_FBS];
    V[V_STALE] = 1.0;
    return vehicle_evaluate(V, msg, n);
}

/* Vehicle.advance(n): evaluate, Zhai step (mbej_common/zhai.py zhai_update), n times */
int vehicle_advance(double *V, long n, char *msg, size_t len)
{
    double dt = V[V_DT];
    double *X = V + V_X, *Vel = V + V_VEL, *A = V + V_ACC, *Ap = V + V_APREV;
    for (long s = 0; s < n; s++) {
        int rc = vehicle_evaluate(V, msg, len);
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

/* mbej_common/clock.py add: the compensated pair part plus h */
static void clock_add(double *part, double h)
{
    double s = part[0], c = part[1];
    double t = s + h;
    if (fabs(s) >= fabs(h))
        c += (s - t) + h;
    else
        c += (h - t) + s;
    part[0] = t;
    part[1] = c;
}

/* Vehicle._step_of: one Zhai step of length h (0 < h <= dt) with the ratio to the step before
 * (mbej_common/zhai.py zhai_update_ratio) */
static int step_of(double *V, double h, char *msg, size_t len)
{
    double dt = V[V_DT];
    double *X = V + V_X, *Vel = V + V_VEL, *A = V + V_ACC, *Ap = V + V_APREV;
    int rc = vehicle_evaluate(V, msg, len);
    if (rc)
        return rc;
    double r = h / (V[V_HPREV] == 0.0 ? dt : V[V_HPREV]);
    if (V[V_FIRST] != 0.0) {
        for (int i = 0; i < N_DOF; i++) {
            double x = X[i] + Vel[i] * h + 0.5 * A[i] * h * h;
            Vel[i] = Vel[i] + A[i] * h;
            X[i] = x;
        }
    } else {
        double psi = PSI * r, phi = PHI * r;
        for (int i = 0; i < N_DOF; i++) {
            double x = X[i] + Vel[i] * h + (0.5 + psi) * A[i] * h * h - psi * Ap[i] * h * h;
            Vel[i] = Vel[i] + (1.0 + phi) * A[i] * h - phi * Ap[i] * h;
            X[i] = x;
        }
    }
    V[V_FIRST] = 0.0;
    for (int i = 0; i < N_DOF; i++)
        Ap[i] = A[i];
    if (h == dt) {
        V[V_NSTEPS] += 1.0;
        V[V_HPREV] = 0.0;
    } else {
        clock_add(V + V_TPART, h);
        V[V_HPREV] = h;
    }
    V[V_STALE] = 1.0;
    return 0;
}

int vehicle_advance_span(double *V, long n, double last, char *msg, size_t len)
{
    double dt = V[V_DT];
    int rc;
    if (n < 0) {
        if (msg)
            snprintf(msg, len, "argument n = %ld is out of range: it must be >= 0", n);
        return VEHICLE_EARG;
    }
    if (!(0.0 <= last && last <= dt)) {
        char a[64], b[64];
        vehicle_repr(last, a, sizeof a);
        vehicle_repr(dt, b, sizeof b);
        if (msg)
            snprintf(msg, len, "argument last = %s is out of range: it must be in [0, dt = %s] s", a, b);
        return VEHICLE_EARG;
    }
    if (n && V[V_HPREV] != 0.0) {
        if ((rc = step_of(V, dt, msg, len)))
            return rc;
        n -= 1;
    }
    if (n && (rc = vehicle_advance(V, n, msg, len)))
        return rc;
    if (last > 0.0 && (rc = step_of(V, last, msg, len)))
        return rc;
    return 0;
}
