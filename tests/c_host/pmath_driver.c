/*
 * pmath_driver.c -- runs pmath's functions (cosim_common/c/pmath.h) on given inputs.
 *
 * Two uses (tests/test_pmath.py):
 *   - linked into a shared library with pmath_*.c and loaded with ctypes:
 *         int pmd_eval(const char *name, const double *in, double *out, long n)
 *     evaluates pm_<name> on in[0..n-1] (returns 0, or -1 for an unknown name);
 *   - as a program, cross-compiled for other platforms:
 *         pmath_driver IN OUT
 *     IN has one input a line, "<name> <16 hex digits of the double's bits>"
 *     (name: asin log exp expm1 sin cos); OUT gets the result's 16 hex digits,
 *     one a line, in the same order.  The hex is read and written by hand (no
 *     printf/scanf of 64-bit integers, whose support differs between C
 *     runtimes), and the files are opened in binary mode (no CRLF on Windows).
 *
 * -DPMD_USE_LIBM evaluates the C library's asin, log, ... instead (the comparison pmath is for).
 *
 * Build (as the tests do):
 *   cc -std=c99 -O2 -ffp-contract=off -fno-fast-math -fno-math-errno \
 *      -I cosim_common/c cosim_common/c/pmath_*.c tests/c_host/pmath_driver.c -lm
 */
#include "pmath.h"

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#ifdef PMD_USE_LIBM
/* -DPMD_USE_LIBM: the platform C library's functions instead of pmath's (tests/test_pmath.py
 * shows with it what pmath is for: the C libraries' results differ between platforms). */
#include <math.h>
#define pm_asin asin
#define pm_log log
#define pm_exp exp
#define pm_expm1 expm1
#define pm_sin sin
#define pm_cos cos
#endif

typedef double (*pmd_fn)(double);

static pmd_fn pmd_lookup(const char *name)
{
    if (strcmp(name, "asin") == 0) return pm_asin;
    if (strcmp(name, "log") == 0) return pm_log;
    if (strcmp(name, "exp") == 0) return pm_exp;
    if (strcmp(name, "expm1") == 0) return pm_expm1;
    if (strcmp(name, "sin") == 0) return pm_sin;
    if (strcmp(name, "cos") == 0) return pm_cos;
    return NULL;
}

int pmd_eval(const char *name, const double *in, double *out, long n)
{
    long i;
    pmd_fn f = pmd_lookup(name);
    if (f == NULL) return -1;
    for (i = 0; i < n; i++) out[i] = f(in[i]);
    return 0;
}

static int pmd_hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

int main(int argc, char **argv)
{
    static const char digits[] = "0123456789abcdef";
    char line[256];
    FILE *fin, *fout;
    long lineno = 0;
    if (argc != 3) {
        fprintf(stderr, "usage: %s IN OUT\n", argv[0]);
        return 2;
    }
    fin = fopen(argv[1], "rb");
    if (fin == NULL) { fprintf(stderr, "cannot open %s\n", argv[1]); return 2; }
    fout = fopen(argv[2], "wb");
    if (fout == NULL) { fprintf(stderr, "cannot open %s\n", argv[2]); fclose(fin); return 2; }
    while (fgets(line, (int)sizeof line, fin) != NULL) {
        char name[16];
        char hex[17];
        size_t k = 0, m = 0;
        const char *p = line;
        uint64_t u = 0;
        double x, y;
        int i, d;
        pmd_fn f;
        lineno++;
        while (*p == ' ' || *p == '\t') p++;
        if (*p == '\0' || *p == '\n' || *p == '\r') continue;   /* blank line */
        while (*p != ' ' && *p != '\t' && *p != '\0' && k + 1 < sizeof name) name[k++] = *p++;
        name[k] = '\0';
        while (*p == ' ' || *p == '\t') p++;
        for (i = 0; i < 16; i++) {
            d = pmd_hexval((unsigned char)p[i]);
            if (d < 0) break;
            u = (u << 4) | (uint64_t)d;
            m++;
        }
        f = pmd_lookup(name);
        if (f == NULL || m != 16) {
            fprintf(stderr, "line %ld: expected '<name> <16 hex digits>'\n", lineno);
            fclose(fin); fclose(fout);
            return 1;
        }
        memcpy(&x, &u, sizeof x);
        y = f(x);
        memcpy(&u, &y, sizeof u);
        for (i = 15; i >= 0; i--) { hex[i] = digits[u & 0xf]; u >>= 4; }
        hex[16] = '\0';
        fputs(hex, fout);
        fputc('\n', fout);
    }
    fclose(fin);
    if (fclose(fout) != 0) return 1;
    return 0;
}
