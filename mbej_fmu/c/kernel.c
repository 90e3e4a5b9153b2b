/* Compiled kernel of the joint's modal stepper (mbej_fmu/stepper.py ModalStepper): the step
 * z <- adv z + G f and the output rows Re(C z) (+ D f_last), docs/model.md §4, mbej_fmu/README.md.
 *
 * stepper.py (numpy) is the reference and the fallback; mbej_fmu/compiled.py runs a ModalStepper on
 * this file.  What differs from numpy is the order of the arithmetic, and only that:
 *   - every sum of products is written out in a fixed order of explicit fused multiply-adds (one
 *     rounding each, "sums of products" below): the force term G f column after column, the
 *     output rows (and the dense form's transition) as dot products in 8 interleaved lanes combined
 *     pairwise; but the welds' static share D f_last, a short sum of a few nonzero forces, is plain
 *     multiplies and adds in column order.  numpy hands them to BLAS (OpenBLAS: blocked, with fused multiply-adds, its order
 *     chosen by the CPU); this file's order is its own, so its results are the same on every CPU
 *     with FMA, by either implementation of the products (AVX2 or scalar fma());
 *   - the complex product z * adv is (zr ar - zi ai, zr ai + zi ar), rounded after each operation
 *     (numpy 2 fuses one multiply into each part where the CPU has FMA);
 *   - columns of f that are exactly 0 are skipped: a wheel that carries no force on a beam costs
 *     nothing (numpy adds their products, each an exact 0).
 * Both stay within round-off of each other (tests/test_joint_kernel.py).
 *
 * The state and every matrix live in numpy arrays owned by the Python side; the plan (an int64
 * array, layout P_* below) holds their addresses and sizes.  No Python API: loaded with ctypes
 * (mbej_fmu/kernel.py), one build serves every Python of a host.  Functions return 0, or 1 for a
 * plan of another layout version.
 *
 * Storage.  Diagonal form ("diag"): the state is m' complex numbers as 2 m' doubles (re, im), the
 * advance adv likewise; N = 2 m'.  Dense form: the state is 2m doubles, adv the (N x N) transition,
 * row-major.  Force gains Gt (NF x N), row c the state increment per unit force f[c] (complex: the
 * re/im pairs).  Output rows R (n x N): Re(C z) = sum_j R[j] z[j] with R = (Re C, -Im C) interleaved
 * (diag) or C (dense).  Static share D (n x NF), row-major.  The rows of adv (dense), Gt and R are
 * LD doubles apart, LD = N rounded up to a multiple of 8, in arrays that start on 64 bytes, as the
 * state does (compiled.py): every vector load then lies within one cache line (unaligned rows made
 * the output products 1.5 times slower).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#ifndef EXPORT /* the native joint FMU (mbej_fmu/c/joint.c) includes this file with its functions hidden */
#define EXPORT __attribute__((visibility("default")))
#endif

#define LAYOUT_VERSION 2
#define LANES 8   /* partial sums of a dot product (fixed: it defines the summation order) */

enum {
    P_VERSION = 0,
    P_DENSE,      /* 0: diagonal complex form, 1: dense real form */
    P_N,          /* doubles in the state */
    P_LD,         /* stride of the rows of every matrix [doubles]: N rounded up to a multiple of 8 */
    P_NF,         /* force entries (wheels x beams) */
    P_Z,          /* state (N) */
    P_TMP,        /* scratch (N): the dense form's product */
    P_ACC,        /* scratch (N): the force term */
    P_F,          /* force of the step (NF), written by the caller */
    P_FLAST,      /* force held over the last step (NF), written here */
    P_ADV,        /* advance of one step of dt: diag (N), dense (N x N, row stride LD) */
    P_GT,         /* force gain of one step of dt (NF x N, row stride LD) */
    P_NOUT,       /* output rows */
    P_ROUT,       /* their coefficients (NOUT x N, row stride LD) */
    P_OUT,        /* their values (NOUT) */
    P_NW,         /* weld rows */
    P_RW,         /* their coefficients (NW x N, row stride LD) */
    P_DW,         /* their static share per force (NW x NF) */
    P_WOUT,       /* their values (NW) */
    P_SIZE
};

#ifndef KERNEL_HASH
#define KERNEL_HASH "" /* set by the build: hash of this file (cosim_common/ckernel.py source_hash) */
#endif

#ifndef KERNEL_FLAGS
#define KERNEL_FLAGS "" /* set by the build: the compiler flags (cosim_common/ckernel.py flags_text) */
#endif

EXPORT const char *mbej_joint_source_hash(void)
{
    return KERNEL_HASH;
}

EXPORT const char *mbej_joint_build_flags(void)
{
    return KERNEL_FLAGS;
}

EXPORT const char *mbej_joint_layout(void)
{
    static char text[512];
    snprintf(text, sizeof text,
             "version=%d size=%d lanes=%d DENSE=%d N=%d LD=%d NF=%d Z=%d TMP=%d ACC=%d F=%d FLAST=%d ADV=%d GT=%d "
             "NOUT=%d ROUT=%d OUT=%d NW=%d RW=%d DW=%d WOUT=%d",
             LAYOUT_VERSION, P_SIZE, LANES, P_DENSE, P_N, P_LD, P_NF, P_Z, P_TMP, P_ACC, P_F, P_FLAST, P_ADV, P_GT,
             P_NOUT, P_ROUT, P_OUT, P_NW, P_RW, P_DW, P_WOUT);
    return text;
}

#define PTR(plan, i) ((double *)(intptr_t)(plan)[i])

/* ---- sums of products -------------------------------------------------------------------------
 * Dot products sum_j a[j] b[j] in one fixed order: lane l (0..7) accumulates the products j = l mod 8 in
 * increasing j, each a fused multiply-add s_l <- fma(a[j], b[j], s_l) (one rounding: the fma of
 * IEEE 754-2008, as C99's fma() and every x86-64 FMA instruction compute it), the tail
 * j >= n - n % 8 joins lane j mod 8 the same way, then ((s0 + s1) + (s2 + s3)) + ((s4 + s5) +
 * (s6 + s7)).  Two implementations give the same bits: 4 rows at a time in AVX2 registers (two
 * per row, lanes 0-3 and 4-7) where the CPU has AVX2 and FMA, else one row at a time in scalars
 * with fma() (correct anywhere; fast only with hardware FMA: without it kernel.py does not select
 * this library).  The fused form halves the arithmetic of these products, which are what the
 * outputs cost (45 rows of 610 at the defaults).  The force term (force_term) likewise: per state
 * element, fma over the non-zero force columns in increasing order, from 0. */
static double combine(double *l, const double *a, const double *b, long j, long n)
{
    for (long t = 0; j < n; j++, t++)
        l[t] = fma(a[j], b[j], l[t]);
    return ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]));
}

static void rows_scalar(const double *R, const double *z, long n, long ld, long count, double *out)
{
    for (long r = 0; r < count; r++) {
        const double *a = R + r * ld;
        double l[LANES] = {0};
        long j = 0;
        for (; j + LANES <= n; j += LANES)
            for (int t = 0; t < LANES; t++)
                l[t] = fma(a[j + t], z[j + t], l[t]);
        out[r] = combine(l, a, z, j, n);
    }
}

/* acc[k] = sum over the q < cnt of gt[nz[q]][k] f[nz[q]], in increasing q, for k0 <= k < n: fused
 * multiply-adds from 0 */
static void force_scalar_impl(const double *gt, const double *f, const long *nz, long cnt, long n, long ld,
                              long k0, double *acc)
{
    for (long k = k0; k < n; k++) {
        double a = 0.0;
        for (long q = 0; q < cnt; q++)
            a = fma(gt[nz[q] * ld + k], f[nz[q]], a);
        acc[k] = a;
    }
}

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define HAVE_AVX2_PATH 1

/* the rows of the last group of 4 repeat the last row (computed, not stored) */
__attribute__((target("avx2,fma"))) static void rows_avx2(const double *R, const double *z, long n, long ld,
                                                          long count, double *out)
{
    for (long r0 = 0; r0 < count; r0 += 4) {
        const double *a0 = R + r0 * ld;
        const double *a1 = R + (r0 + 1 < count ? r0 + 1 : count - 1) * ld;
        const double *a2 = R + (r0 + 2 < count ? r0 + 2 : count - 1) * ld;
        const double *a3 = R + (r0 + 3 < count ? r0 + 3 : count - 1) * ld;
        __m256d s0 = _mm256_setzero_pd(), t0 = s0, s1 = s0, t1 = s0, s2 = s0, t2 = s0, s3 = s0, t3 = s0;
        long j = 0;
        for (; j + LANES <= n; j += LANES) {
            __m256d x = _mm256_loadu_pd(z + j), y = _mm256_loadu_pd(z + j + 4);
            s0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + j), x, s0);
            t0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + j + 4), y, t0);
            s1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + j), x, s1);
            t1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + j + 4), y, t1);
            s2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + j), x, s2);
            t2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + j + 4), y, t2);
            s3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + j), x, s3);
            t3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + j + 4), y, t3);
        }
        double l[4][LANES];
        _mm256_storeu_pd(l[0], s0), _mm256_storeu_pd(l[0] + 4, t0);
        _mm256_storeu_pd(l[1], s1), _mm256_storeu_pd(l[1] + 4, t1);
        _mm256_storeu_pd(l[2], s2), _mm256_storeu_pd(l[2] + 4, t2);
        _mm256_storeu_pd(l[3], s3), _mm256_storeu_pd(l[3] + 4, t3);
        const double *a[4] = {a0, a1, a2, a3};
        for (int g = 0; g < 4 && r0 + g < count; g++)
            out[r0 + g] = combine(l[g], a[g], z, j, n);
    }
}

/* force_scalar_impl, 16 and then 4 doubles at a time (each element's sum in the same order) */
__attribute__((target("avx2,fma"))) static void force_avx2(const double *gt, const double *f, const long *nz, long cnt,
                                                           long n, long ld, double *acc)
{
    long k = 0;
    for (; k + 16 <= n; k += 16) {
        __m256d a0 = _mm256_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
        for (long q = 0; q < cnt; q++) {
            const double *g = gt + nz[q] * ld + k;
            __m256d fc = _mm256_set1_pd(f[nz[q]]);
            a0 = _mm256_fmadd_pd(_mm256_loadu_pd(g), fc, a0);
            a1 = _mm256_fmadd_pd(_mm256_loadu_pd(g + 4), fc, a1);
            a2 = _mm256_fmadd_pd(_mm256_loadu_pd(g + 8), fc, a2);
            a3 = _mm256_fmadd_pd(_mm256_loadu_pd(g + 12), fc, a3);
        }
        _mm256_storeu_pd(acc + k, a0), _mm256_storeu_pd(acc + k + 4, a1);
        _mm256_storeu_pd(acc + k + 8, a2), _mm256_storeu_pd(acc + k + 12, a3);
    }
    for (; k + 4 <= n; k += 4) {
        __m256d a = _mm256_setzero_pd();
        for (long q = 0; q < cnt; q++)
            a = _mm256_fmadd_pd(_mm256_loadu_pd(gt + nz[q] * ld + k), _mm256_set1_pd(f[nz[q]]), a);
        _mm256_storeu_pd(acc + k, a);
    }
    force_scalar_impl(gt, f, nz, cnt, n, ld, k, acc);   /* the last n % 4 */
}

static int cpu_avx2_fma(void)
{
    static int known = -1;
    if (known < 0) {
        __builtin_cpu_init();
        known = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    }
    return known;
}
#else
#define HAVE_AVX2_PATH 0
static int cpu_avx2_fma(void)
{
    return 0;
}
#endif

static int force_scalar = 0;  /* mbej_joint_cpu(2) */

/* out[r] = R[r] . z (n doubles) for the rows [0, count) of R (stride ld) */
static void rows(const double *R, const double *z, long n, long ld, long count, double *out)
{
#if HAVE_AVX2_PATH
    if (!force_scalar && cpu_avx2_fma()) {
        rows_avx2(R, z, n, ld, count, out);
        return;
    }
#endif
    rows_scalar(R, z, n, ld, count, out);
}

/* acc = sum over the c with f[c] != 0, in increasing c, of gt[c] f[c] (n doubles each), as fused
 * multiply-adds from 0: a column of exact zeros in f adds nothing and is skipped (a NaN is not 0:
 * it propagates) */
static void force_term(const double *gt, const double *f, long nf, long n, long ld, double *acc)
{
    long nz[nf], cnt = 0;
    for (long c = 0; c < nf; c++)
        if (f[c] != 0.0)
            nz[cnt++] = c;
#if HAVE_AVX2_PATH
    if (!force_scalar && cpu_avx2_fma()) {
        force_avx2(gt, f, nz, cnt, n, ld, acc);
        return;
    }
#endif
    force_scalar_impl(gt, f, nz, cnt, n, ld, 0, acc);
}

/* mode 0: 1 if the AVX2 + FMA path runs, else 0; mode 2: use the scalar path from now on, mode 3:
 * back to the CPU's (tests: both give the same bits) */
EXPORT long mbej_joint_cpu(long mode)
{
    if (mode == 2)
        force_scalar = 1;
    else if (mode == 3)
        force_scalar = 0;
    return cpu_avx2_fma();
}

/* One step: z <- adv z + Gt^T f, f_last <- f, then (tiny > 0) every state double below tiny in
 * magnitude set to 0 (ModalStepper._flush_tiny).  adv, gt: the transition of the step (one step of
 * dt: the plan's P_ADV, P_GT; n steps or another length: the caller's). */
EXPORT long mbej_joint_advance(const int64_t *plan, const double *adv, const double *gt, double tiny)
{
    if (plan[P_VERSION] != LAYOUT_VERSION)
        return 1;
    long n = plan[P_N], ld = plan[P_LD], nf = plan[P_NF];
    double *z = PTR(plan, P_Z), *acc = PTR(plan, P_ACC), *f = PTR(plan, P_F), *flast = PTR(plan, P_FLAST);
    force_term(gt, f, nf, n, ld, acc);
    if (plan[P_DENSE]) {
        double *tmp = PTR(plan, P_TMP);
        rows(adv, z, n, ld, n, tmp);                 /* tmp = adv z, then z = tmp + G f (numpy's order) */
        for (long k = 0; k < n; k++)
            z[k] = tmp[k] + acc[k];
    } else {
        for (long k = 0; k < n; k += 2) {
            double zr = z[k], zi = z[k + 1], ar = adv[k], ai = adv[k + 1];
            double pr = zr * ar - zi * ai;
            double pi = zr * ai + zi * ar;
            z[k] = pr + acc[k];
            z[k + 1] = pi + acc[k + 1];
        }
    }
    memcpy(flast, f, nf * sizeof *f);
    if (tiny > 0.0)
        for (long k = 0; k < n; k++)
            if (fabs(z[k]) < tiny)
                z[k] = 0.0;
    return 0;
}

/* mbej_joint_advance with the plan's transition of one step of dt */
EXPORT long mbej_joint_step(const int64_t *plan, double tiny)
{
    return mbej_joint_advance(plan, PTR(plan, P_ADV), PTR(plan, P_GT), tiny);
}

/* Output rows [first, first + count): weld = 0: OUT[r] = ROUT[r] . z; weld = 1: WOUT[r] = RW[r] . z
 * + (sum over the c with f_last[c] != 0, in increasing c, of DW[r, c] f_last[c]).  Returns 2 for
 * rows out of range. */
EXPORT long mbej_joint_rows(const int64_t *plan, long first, long count, long weld)
{
    if (plan[P_VERSION] != LAYOUT_VERSION)
        return 1;
    long n = plan[P_N], ld = plan[P_LD], nf = plan[P_NF], total = weld ? plan[P_NW] : plan[P_NOUT];
    if (first < 0 || count < 0 || first + count > total)
        return 2;
    const double *R = PTR(plan, weld ? P_RW : P_ROUT) + first * ld, *z = PTR(plan, P_Z);
    double *out = PTR(plan, weld ? P_WOUT : P_OUT) + first;
    rows(R, z, n, ld, count, out);
    if (weld) {
        const double *D = PTR(plan, P_DW) + first * nf, *flast = PTR(plan, P_FLAST);
        for (long r = 0; r < count; r++) {
            double s = 0.0;
            for (long c = 0; c < nf; c++)
                if (flast[c] != 0.0)
                    s += D[r * nf + c] * flast[c];
            out[r] = out[r] + s;
        }
    }
    return 0;
}
