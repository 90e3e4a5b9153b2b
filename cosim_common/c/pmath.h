/*
 * pmath.h -- portable, bit-reproducible elementary functions for the mbej FMUs.
 *
 * The results depend only on IEEE 754 binary64 arithmetic (+, -, *, /, sqrt,
 * all correctly rounded in round-to-nearest) and on integer bit manipulation,
 * never on the platform's libm.  They are therefore bit-identical on every
 * platform that evaluates double expressions in double (SSE2 on x86_64, the
 * FPU of aarch64), compiled without contraction into FMA:
 *     -std=c99 -O2 -ffp-contract=off -fno-fast-math -fno-math-errno
 * (no x87, no long double, no FMA).
 *
 * The algorithms and every coefficient are Sun's fdlibm (as kept in FreeBSD
 * msun and JuliaMath/openlibm, src/e_asin.c, e_log.c, e_exp.c, s_expm1.c,
 * k_sin.c, k_cos.c, s_sin.c, s_cos.c, e_rem_pio2.c, k_rem_pio2.c, s_scalbn.c,
 * s_floor.c); fdlibm documents an error below 1 ulp for each of them.
 *
 * Special values follow C99 Annex F (the values; floating-point exception
 * flags are not a goal): NaN in -> NaN out (the input NaN, quieted);
 * out-of-domain input -> the default quiet NaN 0x7ff8000000000000 (one
 * pattern on every platform, unlike the hardware's own default NaNs);
 * log(+-0) = -inf, log(x<0) = NaN, log(+inf) = +inf; exp(+inf) = +inf,
 * exp(-inf) = +0, overflow -> +inf, underflow -> subnormal or +0;
 * expm1(-inf) = -1; sin/cos(+-inf) = NaN; asin(+-0) = sin(+-0) = +-0,
 * expm1(+-0) = +-0.
 */
#ifndef PMATH_H
#define PMATH_H

#ifdef __cplusplus
extern "C" {
#endif

double pm_asin(double x);
double pm_log(double x);
double pm_exp(double x);
double pm_expm1(double x);
double pm_sin(double x);
double pm_cos(double x);

#ifdef __cplusplus
}
#endif

#endif /* PMATH_H */
