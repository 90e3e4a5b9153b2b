/* The vehicle's setup from its parameter vector: the parameter checks of vehicle_fmu/params.py (each
 * field's range from the generated table, then the cross-field conditions, in Python's order and with
 * its messages) and the constants of vehicle_fmu/assembly.py (static loads, matrices, tires, wheel
 * paths, segments), in C, operation for operation (see vehicle.h).  C and K are the one exception to
 * bit-identity: numpy hands their 4-term sums to BLAS (its own order, fused multiply-adds), which
 * leaves round-off (~1e-12) where the exact value is 0 by the left/right symmetry; here they are 0. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define VEHICLE_PARAM_TABLE
#include "road.h"
#include "tire.h"
#include "vehicle.h"

static const char *const WHEEL_NAMES[4] = VEHICLE_WHEELS;

void vehicle_road_spec(const double *P, road_spec *s); /* road_params.c: the road.c spec of the parameters */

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

/* "parameter <name> = <value> is out of range: it must be <rule>" (cosim_common.parameters.ParameterError) */
static int param_error(const double *V, int k, const char *rule, int *bad, char *msg, size_t n)
{
    char value[64];
    double x = V[V_PARAMS + k];
    if (PARAM_INFO[k].boolean)
        snprintf(value, sizeof value, "%s", x != 0.0 ? "True" : "False");
    else if (PARAM_INFO[k].integer && isfinite(x) && x == floor(x) && fabs(x) < 1e18)
        snprintf(value, sizeof value, "%.0f", x); /* a whole number, as Python shows an int */
    else {
        vehicle_repr(V[V_PARAMS + k], value, sizeof value);
        if (strlen(value) > 12) /* cosim_common.parameters._shown: 12 digits, no float noise */
            snprintf(value, sizeof value, "%.12g", V[V_PARAMS + k]);
    }
    snprintf(msg, n, "parameter %s = %s is out of range: it must be %s", PARAM_INFO[k].name, value, rule);
    if (bad)
        *bad = k;
    return VEHICLE_EPARAM;
}

/* a rule with a value in it, and the unit (cosim_common.parameters._with_unit) */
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
        int ok = isfinite(v) && (p->lo_open ? v > p->lo : v >= p->lo) && (p->hi_open ? v < p->hi : v <= p->hi) &&
                 (!p->integer || v == floor(v));
        if (!ok)
            return param_error(V, k, p->rule, bad, msg, n);
    }
    return 0;
}

/* a rough road with the vehicle (vehicle_fmu.params.check_road_fits): the front axle starts before the
 * rough stretch, and the grid is no finer than a tire's patch can hold */
static int road_fits(const double *V, int *bad, char *msg, size_t n)
{
    const double *P = V + V_PARAMS;
    char rule[320], r[64], r2[64];
    if (!vehicle_road_rough(P))
        return 0;
    if (!(P[P_road_length_before] <= -P[P_z_start])) {
        vehicle_repr(-P[P_z_start], r, sizeof r);
        snprintf(rule, sizeof rule, "<= -z_start = %s m on a rough road (the front axle starts before the rough "
                 "stretch, in static equilibrium on flat ground)", r);
        return param_error(V, P_road_length_before, rule, bad, msg, n);
    }
    road_spec spec;
    road_grid grid;
    vehicle_road_spec(P, &spec);
    double dx_min = 2.0 * P[P_r0] / (NRAMP_MAX - 4);
    /* the spacing asked for first (a fine one would make a grid too large to make), then the grid's */
    double dx = spec.dx != 0.0 ? spec.dx : (0.25 / spec.n_max < ROAD_DX_MAX ? 0.25 / spec.n_max : ROAD_DX_MAX);
    int ok = dx >= dx_min;
    if (ok) {
        double W = (N_CB + 1) * P[P_B] + N_CB * P[P_BZ];
        if (road_make_grid(&spec, W, &grid) != ROAD_OK) {
            snprintf(rule, sizeof rule, "large enough for at most %d grid nodes over the rough stretches and the "
                     "joint", ROAD_MAX_NODES);
            return param_error(V, P_road_dx, rule, bad, msg, n);
        }
        ok = grid.dx >= dx_min;
        dx = grid.dx;
    }
    if (!ok) {
        vehicle_repr(dx, r, sizeof r);
        vehicle_repr(dx_min, r2, sizeof r2);
        snprintf(rule, sizeof rule, "such that the profile's grid spacing (%s m) is >= 2 r0 / %d = %s m (at most %d "
                 "road pieces under a tire)", r, NRAMP_MAX - 4, r2, NRAMP_MAX);
        return param_error(V, P_road_dx, rule, bad, msg, n);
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
    if ((rc = check_ranges(V, 2, bad, msg, n)))
        return rc;
    if ((rc = check_ranges(V, 3, bad, msg, n)))
        return rc;
    /* RoadParams.__post_init__ */
    if (!(P[P_road_class] == 6.0 || P[P_road_Gd_n0] == 0.0))
        return param_error(V, P_road_Gd_n0, "0 unless road_class = 6 (custom; classes 1..5 have their own)", bad, msg, n);
    if (!(P[P_road_n_min] < P[P_road_n_max]))
        return param_error(V, P_road_n_min, rule_with(rule, sizeof rule, "< road_n_max = ", P[P_road_n_max], "1/m"),
                           bad, msg, n);
    double quarter = 0.25 / P[P_road_n_max];
    if (!(P[P_road_dx] <= quarter)) {
        char r[64];
        vehicle_repr(quarter, r, sizeof r);
        snprintf(rule, sizeof rule, "<= 1/(4 road_n_max) = %s m (four grid points per shortest wavelength; 0: the "
                 "default)", r);
        return param_error(V, P_road_dx, rule, bad, msg, n);
    }
    return road_fits(V, bad, msg, n);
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
    double F1 = P[P_m_C] * VEHICLE_G * P[P_l2] / (2 * L) + P[P_m_w1] * VEHICLE_G;
    double F2 = P[P_m_C] * VEHICLE_G * P[P_l1] / (2 * L) + P[P_m_w2] * VEHICLE_G;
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
