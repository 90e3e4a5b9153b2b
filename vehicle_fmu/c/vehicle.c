/* The 7-DOF vehicle at run time: the contact of the four tires (PythonBackend.contact, tire, surface),
 * the accelerations and Zhai steps of any length (PythonBackend.advance, advance_span; cosim_common/zhai.py,
 * clock.py), in C, operation for operation (see vehicle.h; the setup is setup.c).  The one exception
 * to bit-identity with the Python reference: the 7 x 7 products of the accelerations, which numpy
 * hands to BLAS (its own summation order): round-off, ~1e-16 relative.  One shortcut the reference does
 * not take, with the same bits: a right tire whose inputs are its left one's takes that one's contact
 * (same_as_left: a symmetric vehicle on one profile, before its axle reaches the joint). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tire.h"
#include "vehicle.h"
#include "clock.h" /* clock_add: cosim_common/clock.py in C */
#include "road_deck.h" /* the road under the decks */

#define PSI 0.5 /* Zhai parameters after the first step (cosim_common/zhai.py) */
#define PHI 0.5

static const char *const WHEEL_NAMES[4] = VEHICLE_WHEELS;

/* ---------------------------------------------------------------------------- model.py */
void vehicle_surface(const double *V, const VehicleRoad *road, int w, double zk, const double *by, const double *bv,
                     double tau, double c, int *nseg, double *segs, int *tags, int *ngap, double *gaps, int *gtags,
                     int *nramp, double *ramps)
{
    double r0 = V[V_R0];
    int ns = (int)V[V_NSEG];
    const double *sd = V + V_SEGS;
    int v = road != NULL, t = w & 1;
    int n = 0, nr = 0;
    for (int s = 0; s < ns; s++) {
        double lo = sd[4 * s], hi = sd[4 * s + 1], dh = sd[4 * s + 3];
        int i = (int)sd[4 * s + 2];
        double lo_k = lo - zk, hi_k = hi - zk;
        if (hi_k <= -r0 || lo_k >= r0)
            continue;
        lo_k = lo_k < -r0 ? -r0 : lo_k;
        hi_k = hi_k > r0 ? r0 : hi_k;
        if (i < 0 && v) {
            double w_level, top;
            if (road_level(road, t, zk, lo_k, hi_k, &w_level, &top)) {
                dh = dh + w_level; /* the profile is level on this deck part: one flat segment */
            } else {
                double rho = r0;
                if (!isnan(c)) {
                    double e = c + (dh + top);
                    if (e <= 0.0)
                        continue;
                    rho = e < r0 ? sqrt(e * (2.0 * r0 - e)) : r0;
                }
                road_pieces(road, t, zk, lo_k, hi_k, dh, rho, ramps, &nr);
                continue;
            }
        }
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
    *nramp = nr;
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
                if (v) /* the deck's edge on the road */
                    dh = dh + road_at(road, t, zk, e ? zb : za);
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

/* PythonBackend.tire: res = (F, f_b, a); row (5) receives the force on each centre beam */
int vehicle_tire(double *V, const VehicleRoad *road, int w, double zk, double y_w, double ydot_w, const double *by,
                        const double *bv, double tau, double f_b_guess, double res[3], double *row)
{
    double segs[4 * NSEG_MAX], gaps[8 * NGAP_MAX], out[NSEG_MAX], gout[2 * NGAP_MAX], ramps[4 * NRAMP_MAX];
    int tags[NSEG_MAX], gtags[2 * NGAP_MAX], nseg, ngap, nramp;
    const double *tire = V + V_TIRES + TIRE_N * w;
    vehicle_surface(V, road, w, zk, by, bv, tau, tire[T_YTS] - y_w, &nseg, segs, tags, &ngap, gaps, gtags, &nramp,
                    ramps);
    int rc = tire_contact(tire, y_w, ydot_w, nseg, segs, ngap, gaps, nramp, ramps, f_b_guess, res,
                          out, gout);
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

/* PythonBackend._belt_guess: the start values of the belt roots, the last roots or, on a rough road at the
 * first evaluation after a step, once three steps are known, their quadratic extrapolation 3 f1 - 3 f2 + f3 */
static void belt_guess(const double *V, const VehicleRoad *road, double guess[4])
{
    const double *h = V + V_FBH;
    int extrapolate = road != NULL && road->rough && V[V_FBNOW] == 0.0 && V[V_NFBH] >= 3.0;
    for (int w = 0; w < 4; w++)
        guess[w] = extrapolate ? 3.0 * h[3 * w] - 3.0 * h[3 * w + 1] + h[3 * w + 2] : V[V_FB + w];
}

/* VehicleState.step_taken: the roots at the start of the step taken join the last steps' */
static void roots_step(double *V)
{
    double *h = V + V_FBH;
    for (int w = 0; w < 4; w++) {
        h[3 * w + 2] = h[3 * w + 1];
        h[3 * w + 1] = h[3 * w];
        h[3 * w] = V[V_FB + w];
    }
    if (V[V_NFBH] < 3.0)
        V[V_NFBH] += 1.0;
    V[V_FBNOW] = 0.0;
}

/* whether tire w (FR or RR) has all the inputs of the tire before it on its axle (FL, RL), bit for bit: its
 * parameters, wheel displacement and velocity, belt start, the centre beams' displacements and velocities
 * under it, and (on a road) the same track values.  A symmetric vehicle on one profile for both tracks has so
 * until its axle reaches the joint (the wheel paths then cross the beams at other points): its contact is then
 * the other's, bit for bit (the same computation), and is not done twice. */
static int same_as_left(const double *V, const VehicleRoad *road, int w, const double *guess)
{
    if (road != NULL && !road->same_tracks)
        return 0;
    const double *X = V + V_X, *Vel = V + V_VEL;
    return memcmp(X + 3 + w, X + 2 + w, sizeof(double)) == 0 && memcmp(Vel + 3 + w, Vel + 2 + w, sizeof(double)) == 0
        && memcmp(guess + w, guess + w - 1, sizeof(double)) == 0
        && memcmp(V + V_BY + N_CB * w, V + V_BY + N_CB * (w - 1), N_CB * sizeof(double)) == 0
        && memcmp(V + V_BV + N_CB * w, V + V_BV + N_CB * (w - 1), N_CB * sizeof(double)) == 0
        && memcmp(V + V_TIRES + TIRE_N * w, V + V_TIRES + TIRE_N * (w - 1), TIRE_N * sizeof(double)) == 0;
}

/* PythonBackend.contact(t): contact of the four tires and the accelerations (a right tire whose inputs are
 * its left one's, bit for bit, takes that one's answer: same_as_left) */
int vehicle_contact(double *V, const VehicleRoad *road, double t)
{
    double zf = V[V_ZSTART] + V[V_SPEED] * t;
    double zr = zf - V[V_WHEELBASE];
    double tau = t - V[V_TSET];
    double F_beam[4 * N_CB], F_tire[4], a_patch[4], res[3], guess[4];
    double *X = V + V_X, *Vel = V + V_VEL;
    belt_guess(V, road, guess);
    for (int w = 0; w < 4; w++) {
        double zk = w < 2 ? zf : zr;
        if ((w & 1) && same_as_left(V, road, w, guess)) { /* res holds the left tire's answer */
            memcpy(F_beam + N_CB * w, F_beam + N_CB * (w - 1), N_CB * sizeof(double));
            V[V_FB + w] = res[1];
            F_tire[w] = res[0];
            a_patch[w] = res[2];
            continue;
        }
        int rc = vehicle_tire(V, road, w, zk, X[3 + w], Vel[3 + w], V + V_BY + N_CB * w, V + V_BV + N_CB * w, tau,
                              guess[w], res, F_beam + N_CB * w);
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
    V[V_FBNOW] = 1.0;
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

int vehicle_state_check(const double *V, char *msg, size_t n)
{
    double ns = V[V_NSEG];
    if (!(ns >= 0.0 && ns <= NSEG_MAX && ns == floor(ns))) {
        snprintf(msg, n, "its surface has %g segments (this model: 0 to %d)", ns, NSEG_MAX);
        return 1;
    }
    for (int s = 0; s < (int)ns; s++) {
        double i = V[V_SEGS + 4 * s + 2];
        if (!(i >= -1.0 && i < N_CB && i == floor(i))) {
            snprintf(msg, n, "its segment %d lies on beam %g (this model: -1 for a deck, 0 to %d)", s, i, N_CB - 1);
            return 1;
        }
    }
    if (!(V[V_DT] > 0.0 && isfinite(V[V_DT]))) {
        snprintf(msg, n, "its internal step is %g s", V[V_DT]);
        return 1;
    }
    return 0;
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

int vehicle_evaluate(double *V, const VehicleRoad *road, char *msg, size_t n)
{
    if (V[V_STALE] != 0.0) {
        int rc = vehicle_contact(V, road, vehicle_time(V));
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

int vehicle_reset(double *V, const VehicleRoad *road, char *msg, size_t n)
{
    for (int k = V_NSTEPS; k < V_SIZE; k++)
        V[k] = 0.0;
    V[V_FIRST] = 1.0;
    for (int w = 0; w < 4; w++)
        V[V_FB + w] = V[V_TIRES + TIRE_N * w + T_FBS];
    V[V_STALE] = 1.0;
    return vehicle_evaluate(V, road, msg, n);
}

/* PythonBackend.advance(n): evaluate, Zhai step (cosim_common/zhai.py zhai_update), n times */
int vehicle_advance(double *V, const VehicleRoad *road, long n, char *msg, size_t len)
{
    double dt = V[V_DT];
    double *X = V + V_X, *Vel = V + V_VEL, *A = V + V_ACC, *Ap = V + V_APREV;
    for (long s = 0; s < n; s++) {
        int rc = vehicle_evaluate(V, road, msg, len);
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
        roots_step(V);
    }
    return 0;
}

/* PythonBackend._step_of: one Zhai step of length h (0 < h <= dt) with the ratio to the step before
 * (cosim_common/zhai.py zhai_update_ratio) */
static int step_of(double *V, const VehicleRoad *road, double h, char *msg, size_t len)
{
    double dt = V[V_DT];
    double *X = V + V_X, *Vel = V + V_VEL, *A = V + V_ACC, *Ap = V + V_APREV;
    int rc = vehicle_evaluate(V, road, msg, len);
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
    roots_step(V);
    return 0;
}

int vehicle_advance_span(double *V, const VehicleRoad *road, long n, double last, char *msg, size_t len)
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
        if ((rc = step_of(V, road, dt, msg, len)))
            return rc;
        n -= 1;
    }
    if (n && (rc = vehicle_advance(V, road, n, msg, len)))
        return rc;
    if (last > 0.0 && (rc = step_of(V, road, last, msg, len)))
        return rc;
    return 0;
}
