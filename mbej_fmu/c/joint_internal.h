/* What the parts of the native joint's C model share (joint.c: life cycle and steps; joint_basis.c:
 * the basis file; joint_rows.c: the values of the array and the rows of a key): the instance's data
 * and the complex arithmetic of the diagonal form. */
#ifndef MBEJ_JOINT_INTERNAL_H
#define MBEJ_JOINT_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "joint.h"
#include "pmath.h" /* exp, expm1, sin, cos of our own: the same bits on every platform (cosim_common/c) */

#define N_OUT (2 * N_F + N_CB) /* output rows: y, ydot under the wheels [w, i], the monitor [i] */
#define JOINT_PLAN_SIZE 19     /* the kernel's P_SIZE (mbej_fmu/c/kernel.c) */

typedef struct {
    double re, im;
} Cplx;

static inline Cplx cmul(Cplx a, Cplx b)
{
    Cplx r = {a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re};
    return r;
}

/* a / b by Smith's method (numpy's) */
static inline Cplx cdiv(Cplx a, Cplx b)
{
    Cplx r;
    if (fabs(b.re) >= fabs(b.im)) {
        double t = b.im / b.re, d = b.re + b.im * t;
        r.re = (a.re + a.im * t) / d;
        r.im = (a.im - a.re * t) / d;
    } else {
        double t = b.re / b.im, d = b.re * t + b.im;
        r.re = (a.re * t + a.im) / d;
        r.im = (a.im * t - a.re) / d;
    }
    return r;
}

static inline Cplx cexp_(Cplx z)
{
    double e = pm_exp(z.re);
    Cplx r = {e * pm_cos(z.im), e * pm_sin(z.im)};
    return r;
}

/* exp(z) - 1 without cancellation (numpy's nc_expm1) */
static inline Cplx cexpm1_(Cplx z)
{
    double a = pm_sin(z.im / 2);
    Cplx r = {pm_expm1(z.re) * pm_cos(z.im) - 2 * a * a, pm_exp(z.re) * pm_sin(z.im)};
    return r;
}

/* ---------------------------------------------------------------------------- the instance's data */
typedef struct {
    int used, is_n;
    long n;
    double h;
    double *adv, *gt;
} Transition;

#define MAX_BLOCKS 64

struct Joint {
    unsigned char *file;
    uint32_t crc;
    int m, mk, nn, ncb, nxb, nw;
    const double *arr[BASIS_N_ARRAYS];
    double fixed[N_PARAMS];
    int is_fixed[N_PARAMS];
    double start[N_JOINT_VARS];
    int has_start[N_JOINT_VARS];
    long N, ld; /* doubles of the state (2 mk); row stride of the kernel's matrices */
    /* derived from the key (paths, monitor point, step) */
    int valid;
    double key_x[N_WHEELS], key_xmon, key_dt;
    double *L;    /* (N_F + N_CB) x m: the CB deflection under each wheel [w, i] and at the monitor [i] on the modes */
    double *G0;   /* N_F x N: the eta load of a unit downward force of each wheel on each CB (complex pairs) */
    double *adv, *gt, *rout, *rw, *dw, *out, *wout, *tmp, *acc, *q, *qd;
    double *qspan; /* m x 2: the [lo, hi) of each mode's row of Vq and Vv outside which both are exact zeros */
    double f[N_F];
    Transition cache[JOINT_H_CACHE];
    int cache_next;
    int64_t plan[JOINT_PLAN_SIZE]; /* the kernel's plan (P_SIZE, checked in joint.c) */
    void *blocks[MAX_BLOCKS];
    int n_blocks;
};
typedef struct Joint Joint;

#define A(J, name) ((J)->arr[BA_##name])


/* count doubles, zeroed, on 64 bytes (the kernel's rows), freed with the joint; NULL if out of memory */
double *jt_block(Joint *J, size_t count);
/* a double in the shortest %g text that reads back as it (the FMI layer's, fmu_build/fmi/fmu_support.c) */
const char *core_num(char *buf, size_t n, double x);
/* joint_rows.c: the array's values and the rows of a key */
double jt_par(const double *v, int k);
double jt_section_modulus(const double *v);
int jt_refuse(char *msg, size_t n, const char *kind, const char *name, double value, const char *rule);
int jt_check_paths(const double *v, char *msg, size_t n);
void jt_make_rows(Joint *J, const double *v);
/* joint.c: the kernel's plan of the instance's arrays */
void jt_set_plan(Joint *J);
#endif
