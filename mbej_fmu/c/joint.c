/* The joint's reduced modal model for the native FMU: mbej_fmu/stepper.py's ModalStepper in C, on the
 * basis one joint design ships in the FMU (joint.h; the file: mbej_fmu/basis_file.py).
 *
 * What the Python stepper computes with numpy when its wheel paths are set (set_wheel_paths), this file
 * computes from the basis arrays in plain loops: the rows of the CB deflection at each wheel path and at
 * the monitor point on the modes (Hermite shape functions, hermite.py shape_rows), the output rows
 * Re(C eta) of y, ydot and the monitor displacement, the eta load G0 of a unit wheel force, the static
 * share of the truncated modes and the fixed-end moments of the weld outputs (_set_weld_rows,
 * welds.moment_load_matrix).  The steps and the output products are the compiled kernel's
 * (mbej_fmu/c/kernel.c, included below): the same code the PythonFMU joint runs where its kernel loads.
 * The order of the sums that make the rows is this file's, so the outputs agree with the Python
 * stepper's to round-off (tests/test_native_joint.py), not to the bit. */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "joint_internal.h"
#include "clock.h"       /* clock_add: cosim_common/clock.py in C */

#define EXPORT /* the kernel's functions stay inside this library (hidden, as every other symbol) */
#include "kernel.c"

typedef char joint_plan_size_matches_the_kernel[(JOINT_PLAN_SIZE == P_SIZE) ? 1 : -1];

/* the kernel's plan of the instance's arrays (mbej_fmu/c/kernel.c P_*) */
void jt_set_plan(Joint *J)
{
    long N = J->N, ld = J->ld;
    int64_t *P = J->plan;
    P[P_VERSION] = LAYOUT_VERSION;
    P[P_DENSE] = 0;
    P[P_N] = N;
    P[P_LD] = ld;
    P[P_NF] = N_F;
    P[P_TMP] = (int64_t)(intptr_t)J->tmp;
    P[P_ACC] = (int64_t)(intptr_t)J->acc;
    P[P_F] = (int64_t)(intptr_t)J->f;
    P[P_ADV] = (int64_t)(intptr_t)J->adv;
    P[P_GT] = (int64_t)(intptr_t)J->gt;
    P[P_NOUT] = N_OUT;
    P[P_ROUT] = (int64_t)(intptr_t)J->rout;
    P[P_OUT] = (int64_t)(intptr_t)J->out;
    P[P_NW] = 2 * J->nw;
    P[P_RW] = (int64_t)(intptr_t)J->rw;
    P[P_DW] = (int64_t)(intptr_t)J->dw;
    P[P_WOUT] = (int64_t)(intptr_t)J->wout;
}

/* the rows of the array's key, made again if it changed (paths applied, a state restored, a new step) */
static void ensure_rows(Joint *J, double *v)
{
    if (!J->valid || J->key_xmon != jt_par(v, JP_x_monitor) || J->key_dt != jt_par(v, JP_dt) ||
        memcmp(J->key_x, v + J_XAPP, sizeof J->key_x) != 0)
        jt_make_rows(J, v);
    J->plan[P_Z] = (int64_t)(intptr_t)(v + J_Z);
    J->plan[P_FLAST] = (int64_t)(intptr_t)(v + J_FLAST);
}

/* the input paths applied where they differ from the state's (ModalStepper.set_wheel_paths: the state kept) */
static int apply_paths(Joint *J, double *v, char *msg, size_t n)
{
    if (memcmp(v + J_X, v + J_XAPP, N_WHEELS * sizeof *v) != 0) {
        if (jt_check_paths(v, msg, n))
            return 1;
        memcpy(v + J_XAPP, v + J_X, N_WHEELS * sizeof *v);
    }
    ensure_rows(J, v);
    return 0;
}

/* ---------------------------------------------------------------------------- life cycle and steps */
int joint_setup(double *v, void *joint, char *msg, size_t n)
{
    Joint *J = joint;
    char rule[160], a[32];
    for (int q = 0; q < N_JOINT_VARS; q++) {
        int k = JOINT_VARS[q].param;
        if (k >= 0 && J->is_fixed[k] && jt_par(v, k) != J->fixed[k])
            return joint_set_check(v, J, JOINT_VARS[q].vr, jt_par(v, k), msg, n);
    }
    if (!(isfinite(jt_par(v, JP_HZ)) && jt_par(v, JP_HZ) > 0))
        return jt_refuse(msg, n, "parameter", "HZ", jt_par(v, JP_HZ), "> 0 m");
    if (!(isfinite(jt_par(v, JP_W_Z)) && jt_par(v, JP_W_Z) >= 0))
        return jt_refuse(msg, n, "parameter", "W_Z", jt_par(v, JP_W_Z), "> 0 m3 (or 0: 2 I_Z / HZ)");
    if (!(isfinite(jt_par(v, JP_A_weld)) && jt_par(v, JP_A_weld) >= 0))
        return jt_refuse(msg, n, "parameter", "A_weld", jt_par(v, JP_A_weld), "> 0 m2 (or 0: no bearing-force term)");
    if (!(isfinite(jt_par(v, JP_dt)) && jt_par(v, JP_dt) > 0))
        return jt_refuse(msg, n, "parameter", "dt", jt_par(v, JP_dt), "> 0 s");
    double L = jt_par(v, JP_L_Z), xm = jt_par(v, JP_x_monitor);
    if (!(isfinite(xm) && xm >= 0 && xm <= L)) {
        snprintf(rule, sizeof rule, "in [0, %s] m", core_num(a, sizeof a, L));
        return jt_refuse(msg, n, "parameter", "x_monitor", xm, rule);
    }
    if (jt_check_paths(v, msg, n))
        return 1;
    memcpy(v + J_XAPP, v + J_X, N_WHEELS * sizeof *v);
    v[J_BASIS_ID] = (double)J->crc;
    v[J_NZ] = (double)J->N;
    J->valid = 0;
    ensure_rows(J, v);
    return 0;
}

int joint_reset(double *v, void *joint, char *msg, size_t n)
{
    (void)msg, (void)n;
    Joint *J = joint;
    memset(v + J_Z, 0, MAX_STATE * sizeof *v);
    memset(v + J_FLAST, 0, N_F * sizeof *v);
    memset(v + J_Y, 0, (size_t)(J_BASIS_ID - J_Y) * sizeof *v); /* every output */
    v[J_NSTEPS] = 0;
    v[J_TPART] = v[J_TPART + 1] = 0;
    v[J_BASIS_ID] = (double)J->crc;
    v[J_NZ] = (double)J->N;
    return 0;
}

void joint_inputs_set(double *v, void *joint)
{
    (void)v, (void)joint;
}

int joint_evaluate(double *v, void *joint, char *msg, size_t n)
{
    Joint *J = joint;
    if (apply_paths(J, v, msg, n))
        return 1;
    mbej_joint_rows(J->plan, 0, N_OUT, 0);
    memcpy(v + J_Y, J->out, N_F * sizeof *v);
    memcpy(v + J_YDOT, J->out + N_F, N_F * sizeof *v);
    memcpy(v + J_YMON, J->out + 2 * N_F, N_CB * sizeof *v);
    return 0;
}

/* the transition over a step of n dt (is_n) or of h, from the cache or made (ModalStepper._transition) */
static Transition *transition(Joint *J, int is_n, long nsteps, double h)
{
    for (int k = 0; k < JOINT_H_CACHE; k++) {
        Transition *t = &J->cache[k];
        if (t->used && t->is_n == is_n && (is_n ? t->n == nsteps : t->h == h))
            return t;
    }
    Transition *t = &J->cache[J->cache_next];
    J->cache_next = (J->cache_next + 1) % JOINT_H_CACHE;
    const double *lam = A(J, lam);
    long N = J->N, ld = J->ld;
    double len = is_n ? nsteps * J->key_dt : h;
    for (int k = 0; k < J->mk; k++) {
        Cplx l = {lam[2 * k], lam[2 * k + 1]}, lh = {l.re * len, l.im * len};
        Cplx a = cexp_(lh), g = cdiv(cexpm1_(lh), l);
        t->adv[2 * k] = a.re;
        t->adv[2 * k + 1] = a.im;
        for (int c = 0; c < N_F; c++) {
            Cplx G0 = {J->G0[(size_t)c * N + 2 * k], J->G0[(size_t)c * N + 2 * k + 1]}, G = cmul(g, G0);
            t->gt[(size_t)c * ld + 2 * k] = G.re;
            t->gt[(size_t)c * ld + 2 * k + 1] = G.im;
        }
    }
    t->used = 1, t->is_n = is_n, t->n = nsteps, t->h = h;
    return t;
}

/* one step of dt (ModalStepper.step: the tiny coordinates flushed every JOINT_FLUSH_EVERY steps) */
static void step_one(Joint *J, double *v)
{
    v[J_NSTEPS] += 1;
    double tiny = fmod(v[J_NSTEPS], JOINT_FLUSH_EVERY) != 0 ? 0.0 : JOINT_TINY;
    mbej_joint_advance(J->plan, J->adv, J->gt, tiny);
}

int joint_advance(double *v, void *joint, long n, double last, char *msg, size_t len)
{
    Joint *J = joint;
    if (apply_paths(J, v, msg, len))
        return 1;
    memcpy(J->f, v + J_F, N_F * sizeof *v);
    double dt = jt_par(v, JP_dt);
    if (last > 0) { /* not a multiple of dt: the exact transition over the whole step n dt + last (step_h) */
        double h = n * dt + last;
        if (h == dt) {
            step_one(J, v);
        } else {
            Transition *t = transition(J, 0, 0, h);
            mbej_joint_advance(J->plan, t->adv, t->gt, JOINT_TINY);
            clock_add(v + J_TPART, h);
        }
    } else if (n == 1) {
        step_one(J, v);
    } else if (n > 1) {
        Transition *t = transition(J, 1, n, 0.0);
        mbej_joint_advance(J->plan, t->adv, t->gt, JOINT_TINY);
        v[J_NSTEPS] += (double)n;
    }
    return 0;
}

int joint_lazy(double *v, void *joint, int groups, char *msg, size_t n)
{
    Joint *J = joint;
    if (apply_paths(J, v, msg, n))
        return 1;
    int m = J->m, nw = J->nw, nxb = J->nxb;
    long N = J->N;
    if (groups & 1) { /* weld moments and the bearing forces they use: kernel rows plus the static share */
        mbej_joint_rows(J->plan, 0, 2 * nw, 1);
        double W = jt_section_modulus(v), Aw = jt_par(v, JP_A_weld);
        memset(v + J_M, 0, N_XB_OUT * N_CB * sizeof *v);
        memset(v + J_SIGMA, 0, N_XB_OUT * N_CB * sizeof *v);
        for (int r = 0; r < nw; r++) {
            double M = J->wout[r], s = M / W;
            if (Aw > 0)
                s = s - J->wout[nw + r] / Aw;
            v[J_M + r] = M;
            v[J_SIGMA + r] = s;
        }
    }
    if (!(groups & 2))
        return 0;
    /* bearing forces of the modal state: q = Re(Vq eta), qdot = Re(Vv eta), u = phi q at the bearings */
    const double *z = v + J_Z, *Vq = A(J, Vq), *Vv = A(J, Vv);
    for (int j = 0; j < m; j++) { /* (the terms outside qspan are exact zeros: skipped, the same sums) */
        double a = 0.0, b = 0.0;
        for (long k = (long)J->qspan[2 * j], hi = (long)J->qspan[2 * j + 1]; k < hi; k += 2) {
            a += Vq[(size_t)j * N + k] * z[k] - Vq[(size_t)j * N + k + 1] * z[k + 1];
            b += Vv[(size_t)j * N + k] * z[k] - Vv[(size_t)j * N + k + 1] * z[k + 1];
        }
        J->q[j] = a;
        J->qd[j] = b;
    }
    const double *pa = A(J, phi_a), *pb = A(J, phi_b), *p0 = A(J, phi_0);
    double k1 = jt_par(v, JP_k1), c1 = jt_par(v, JP_c1), k2 = jt_par(v, JP_k2), c2 = jt_par(v, JP_c2);
    memset(v + J_FH, 0, N_XB_OUT * N_CB * sizeof *v);
    memset(v + J_FBOX, 0, N_XB_OUT * 2 * sizeof *v);
    for (int r = 0; r < nw; r++) {
        double ua = 0, ub = 0, va = 0, vb = 0;
        for (int j = 0; j < m; j++) {
            ua += pa[(size_t)r * m + j] * J->q[j];
            ub += pb[(size_t)r * m + j] * J->q[j];
            va += pa[(size_t)r * m + j] * J->qd[j];
            vb += pb[(size_t)r * m + j] * J->qd[j];
        }
        v[J_FH + r] = -k1 * (ua - ub) - c1 * (va - vb);
    }
    for (int r = 0; r < 2 * nxb; r++) {
        double u = 0, ud = 0;
        for (int j = 0; j < m; j++) {
            u += p0[(size_t)r * m + j] * J->q[j];
            ud += p0[(size_t)r * m + j] * J->qd[j];
        }
        v[J_FBOX + r] = -k2 * u - c2 * ud;
    }
    return 0;
}

double joint_time(const double *v)
{
    return v[J_NSTEPS] * v[J_PARAMS + JP_dt] + (v[J_TPART] + v[J_TPART + 1]);
}

double joint_step(const double *v)
{
    return v[J_PARAMS + JP_dt];
}

int joint_state_check(const double *v, void *joint, char *msg, size_t n)
{
    Joint *J = joint;
    if (v[J_VERSION] != JOINT_LAYOUT_VERSION || v[J_BASIS_ID] != (double)J->crc || v[J_NZ] != (double)J->N) {
        snprintf(msg, n, "it belongs to another joint basis (an FMU made for another design)");
        return 1;
    }
    double s = v[J_NSTEPS];
    if (!(s >= 0 && s < 1e15 && s == floor(s)) || !isfinite(v[J_TPART]) || !isfinite(v[J_TPART + 1])) {
        snprintf(msg, n, "its step count or clock is not one this model keeps");
        return 1;
    }
    for (int w = 0; w < N_WHEELS; w++)
        if (!(v[J_XAPP + w] >= 0 && v[J_XAPP + w] <= jt_par(v, JP_L_Z))) {
            snprintf(msg, n, "its wheel paths are not on the centre beams");
            return 1;
        }
    return 0;
}
