/* The native joint's values of the array and the rows of a key (paths, monitor point, step): see joint.c. */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "joint_internal.h"

/* ---------------------------------------------------------------------------- values of the array */
void joint_init(double *v, void *joint)
{
    (void)joint;
    memset(v, 0, J_SIZE * sizeof *v);
    v[J_VERSION] = JOINT_LAYOUT_VERSION;
}

void joint_starts(double *v, void *joint)
{
    Joint *J = joint;
    for (int q = 0; q < N_JOINT_VARS; q++)
        v[JOINT_VARS[q].offset] = J->start[q];
    v[J_BASIS_ID] = (double)J->crc;
    v[J_NZ] = (double)J->N;
    for (int w = 0; w < N_WHEELS; w++)
        v[J_XAPP + w] = v[J_X + w];
}

int joint_set_check(const double *v, void *joint, unsigned vr, double x, char *msg, size_t n)
{
    (void)v;
    Joint *J = joint;
    for (int q = 0; q < N_JOINT_VARS; q++) {
        int k = JOINT_VARS[q].param;
        if (JOINT_VARS[q].vr != vr || k < 0 || !J->is_fixed[k])
            continue;
        if (x == J->fixed[k])
            return 0;
        char a[32], b[32];
        snprintf(msg, n, "parameter %s is fixed at %s%s%s in this FMU, which was made for one joint design (its modal "
                 "basis is in the FMU's resources): %s refused. An FMU for another design: mbej-cosim export-fmu "
                 "--scenario FILE --out FILE.fmu, with [joint] %s = %s in the scenario", JOINT_VARS[q].name,
                 core_num(a, sizeof a, J->fixed[k]), *JOINT_VARS[q].unit ? " " : "", JOINT_VARS[q].unit,
                 core_num(b, sizeof b, x), JOINT_VARS[q].name, b);
        return 1;
    }
    return 0;
}

double jt_par(const double *v, int k)
{
    return v[J_PARAMS + k];
}

double jt_section_modulus(const double *v)
{
    return jt_par(v, JP_W_Z) > 0 ? jt_par(v, JP_W_Z) : 2.0 * jt_par(v, JP_I_Z) / jt_par(v, JP_HZ);
}

/* "parameter name = value is out of range: it must be rule" (cosim_common.parameters) */
int jt_refuse(char *msg, size_t n, const char *kind, const char *name, double value, const char *rule)
{
    char a[32];
    snprintf(msg, n, "%s %s = %s is out of range: it must be %s", kind, name, core_num(a, sizeof a, value), rule);
    return 1;
}

static const char *WHEEL_NAMES[N_WHEELS] = {"FL", "FR", "RL", "RR"};

int jt_check_paths(const double *v, char *msg, size_t n)
{
    double L = jt_par(v, JP_L_Z);
    char rule[96], a[32], name[16];
    for (int w = 0; w < N_WHEELS; w++) {
        double x = v[J_X + w];
        if (!(x >= 0 && x <= L)) {
            snprintf(rule, sizeof rule, "in [0, L_Z = %s] m", core_num(a, sizeof a, L));
            snprintf(name, sizeof name, "x_%s", WHEEL_NAMES[w]);
            return jt_refuse(msg, n, "input", name, x, rule);
        }
    }
    return 0;
}

/* ---------------------------------------------------------------------------- the rows of a key */
/* Hermite interpolation of the deflection at x on the CB mesh: element e, coefficients c (w_a, theta_a, w_b,
 * theta_b), as hermite.shape_rows */
static void hermite_row(const Joint *J, double x, int *e_out, double c[4])
{
    const double *xn = A(J, x_nodes);
    int lo = 0, hi = J->nn - 1; /* e: the last node with xn[e] <= x, in [0, nn - 2] */
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (xn[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    int e = lo;
    if (e > J->nn - 2)
        e = J->nn - 2;
    double h = xn[e + 1] - xn[e], xi = (x - xn[e]) / h;
    xi = xi < 0 ? 0 : xi > 1 ? 1 : xi;
    double xi2 = xi * xi, xi3 = xi2 * xi;
    c[0] = 1 - 3 * xi2 + 2 * xi3;
    c[1] = h * (xi - 2 * xi2 + xi3);
    c[2] = 3 * xi2 - 2 * xi3;
    c[3] = h * (xi3 - xi2);
    *e_out = e;
}

/* the fixed-end moments of wheels inside an element next to a bearing (welds.moment_load_matrix): added
 * into dw's moment rows */
static void add_fixed_end_moments(Joint *J, const double *x)
{
    const double *xn = A(J, x_nodes), *xb = A(J, xb_node);
    for (int j = 0; j < J->nxb; j++) {
        int node = (int)xb[j], ns = 0, el[2], end[2];
        if (node > 0)
            el[ns] = node - 1, end[ns++] = 1;
        if (node < J->nn - 1)
            el[ns] = node, end[ns++] = 0;
        for (int w = 0; w < N_WHEELS; w++) {
            double c = 0.0;
            for (int s = 0; s < ns; s++) {
                double h = xn[el[s] + 1] - xn[el[s]], a = x[w] - xn[el[s]];
                if (0 < a && a < h) {
                    double b = h - a;
                    c += end[s] ? -a * a * b / (h * h) : -a * b * b / (h * h);
                }
            }
            if (c != 0.0)
                for (int i = 0; i < N_CB; i++)
                    J->dw[(j * N_CB + i) * N_F + w * N_CB + i] += c / ns;
        }
    }
}

/* the rows and force gains for the array's paths XAPP, monitor point and step (ModalStepper.set_wheel_paths) */
void jt_make_rows(Joint *J, const double *v)
{
    int m = J->m, mk = J->mk;
    long N = J->N, ld = J->ld;
    const double *phi = A(J, phi_cb), *Vq = A(J, Vq), *Vv = A(J, Vv), *Vinv = A(J, Vinv_f), *lam = A(J, lam);
    const double *w2 = A(J, w2), *R = A(J, R), *WK = A(J, WK);
    double x[N_WHEELS], dt = jt_par(v, JP_dt), xmon = jt_par(v, JP_x_monitor);
    int base[N_F];
    double coef[N_F][4];
    for (int w = 0; w < N_WHEELS; w++)
        x[w] = v[J_XAPP + w];
    /* L: rows under the wheels [w, i], then at the monitor [i], on the modes */
    for (int r = 0; r < N_F + N_CB; r++) {
        int wheel = r < N_F ? r / N_CB : -1, i = r < N_F ? r % N_CB : r - N_F, e;
        double c[4];
        hermite_row(J, wheel >= 0 ? x[wheel] : xmon, &e, c);
        int b = i * 2 * J->nn + 2 * e;
        if (r < N_F) {
            base[r] = b;
            memcpy(coef[r], c, sizeof c);
        }
        double *Lr = J->L + (size_t)r * m;
        for (int j = 0; j < m; j++)
            Lr[j] = c[0] * phi[(size_t)b * m + j] + c[1] * phi[(size_t)(b + 1) * m + j] +
                    c[2] * phi[(size_t)(b + 2) * m + j] + c[3] * phi[(size_t)(b + 3) * m + j];
    }
    /* output rows Re(C eta): y = L_w Vq, ydot = L_w Vv, y_mon = L_m Vq; kernel rows (Re C, -Im C) */
    for (int r = 0; r < N_OUT; r++) {
        const double *Lr = J->L + (size_t)(r < N_F ? r : r - N_F) * m; /* ydot: the wheels' rows again */
        const double *V = r >= N_F && r < 2 * N_F ? Vv : Vq;
        double *out = J->rout + (size_t)r * ld;
        for (int k = 0; k < mk; k++) {
            double re = 0.0, im = 0.0;
            for (int j = 0; j < m; j++) {
                re += Lr[j] * V[(size_t)j * N + 2 * k];
                im += Lr[j] * V[(size_t)j * N + 2 * k + 1];
            }
            out[2 * k] = re;
            out[2 * k + 1] = -im;
        }
    }
    /* G0 = Vinv_f (-L_w^T) and the step of dt: adv = exp(lam dt), gain = expm1(lam dt) / lam */
    for (int c = 0; c < N_F; c++) {
        const double *Lr = J->L + (size_t)c * m;
        for (int k = 0; k < mk; k++) {
            double re = 0.0, im = 0.0;
            for (int j = 0; j < m; j++) {
                re += Vinv[(size_t)k * 2 * m + 2 * j] * -Lr[j];
                im += Vinv[(size_t)k * 2 * m + 2 * j + 1] * -Lr[j];
            }
            J->G0[(size_t)c * N + 2 * k] = re;
            J->G0[(size_t)c * N + 2 * k + 1] = im;
        }
    }
    for (int k = 0; k < mk; k++) {
        Cplx l = {lam[2 * k], lam[2 * k + 1]}, ldt = {l.re * dt, l.im * dt};
        Cplx a = cexp_(ldt), g = cdiv(cexpm1_(ldt), l);
        J->adv[2 * k] = a.re;
        J->adv[2 * k + 1] = a.im;
        for (int c = 0; c < N_F; c++) {
            Cplx G0 = {J->G0[(size_t)c * N + 2 * k], J->G0[(size_t)c * N + 2 * k + 1]}, G = cmul(g, G0);
            J->gt[(size_t)c * ld + 2 * k] = G.re;
            J->gt[(size_t)c * ld + 2 * k + 1] = G.im;
        }
    }
    /* the weld outputs' static share of the truncated modes: res = -(WK L_full^T - (R / w2) L_w^T) */
    int nw = J->nw;
    double k1 = jt_par(v, JP_k1);
    for (int r = 0; r < 2 * nw; r++) {
        const double *WKr = WK + (size_t)r * J->ncb, *Rr = R + (size_t)r * m;
        for (int c = 0; c < N_F; c++) {
            const double *Lr = J->L + (size_t)c * m;
            double full = coef[c][0] * WKr[base[c]] + coef[c][1] * WKr[base[c] + 1] + coef[c][2] * WKr[base[c] + 2] +
                          coef[c][3] * WKr[base[c] + 3];
            double modal = 0.0;
            for (int j = 0; j < m; j++)
                modal += Rr[j] / w2[j] * Lr[j];
            double res = -(full - modal);
            J->dw[(size_t)r * N_F + c] = r < nw ? res : -k1 * res;
        }
    }
    add_fixed_end_moments(J, x);
    for (int k = 0; k < JOINT_H_CACHE; k++)
        J->cache[k].used = 0;
    memcpy(J->key_x, x, sizeof x);
    J->key_xmon = xmon;
    J->key_dt = dt;
    J->valid = 1;
}
