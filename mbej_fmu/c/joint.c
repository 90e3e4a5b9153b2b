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

#include "joint.h"
#include "pmath.h" /* exp, expm1, sin, cos of our own: the same bits on every platform (cosim_common/c) */

#define EXPORT /* the kernel's functions stay inside this library (hidden, as every other symbol) */
#include "kernel.c"

#define N_OUT (2 * N_F + N_CB) /* output rows: y, ydot under the wheels [w, i], the monitor [i] */

typedef struct {
    double re, im;
} Cplx;

static Cplx cmul(Cplx a, Cplx b)
{
    Cplx r = {a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re};
    return r;
}

/* a / b by Smith's method (numpy's) */
static Cplx cdiv(Cplx a, Cplx b)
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

static Cplx cexp_(Cplx z)
{
    double e = pm_exp(z.re);
    Cplx r = {e * pm_cos(z.im), e * pm_sin(z.im)};
    return r;
}

/* exp(z) - 1 without cancellation (numpy's nc_expm1) */
static Cplx cexpm1_(Cplx z)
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
    double f[N_F];
    Transition cache[JOINT_H_CACHE];
    int cache_next;
    int64_t plan[P_SIZE];
    void *blocks[MAX_BLOCKS];
    int n_blocks;
};
typedef struct Joint Joint;

#define A(J, name) ((J)->arr[BA_##name])

/* count doubles, zeroed, on 64 bytes (the kernel's rows), freed with the joint; NULL if out of memory */
static double *block(Joint *J, size_t count)
{
    if (J->n_blocks >= MAX_BLOCKS)
        return NULL;
    void *raw = calloc(count + 8, sizeof(double));
    if (!raw)
        return NULL;
    J->blocks[J->n_blocks++] = raw;
    uintptr_t p = (uintptr_t)raw;
    return (double *)((p + 63) & ~(uintptr_t)63);
}

void joint_close(void *joint)
{
    Joint *J = joint;
    if (!J)
        return;
    for (int k = 0; k < J->n_blocks; k++)
        free(J->blocks[k]);
    free(J->file);
    free(J);
}

/* a double in the shortest %g text that reads back as it */
static const char *num(char *buf, size_t n, double x)
{
    for (int p = 1; p <= 17; p++) {
        snprintf(buf, n, "%.*g", p, x);
        if (strtod(buf, NULL) == x || isnan(x))
            break;
    }
    return buf;
}

static uint32_t crc32_of(const unsigned char *p, size_t n)
{
    uint32_t table[256];
    for (uint32_t i = 0; i < 256; i++) {
        uint32_t c = i;
        for (int k = 0; k < 8; k++)
            c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        table[i] = c;
    }
    uint32_t c = 0xFFFFFFFFu;
    for (size_t k = 0; k < n; k++)
        c = table[(c ^ p[k]) & 0xFFu] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

static uint32_t u32_at(const unsigned char *p)
{
    uint32_t v;
    memcpy(&v, p, 4);
    return v;
}

/* the whole file; 1 and why if it cannot be read */
static int read_file(const char *path, unsigned char **data, size_t *size, char *msg, size_t n)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(msg, n, "cannot open the joint's basis %s: %s", path, strerror(errno));
        return 1;
    }
    long len = -1;
    if (fseek(f, 0, SEEK_END) == 0)
        len = ftell(f);
    if (len < 0 || fseek(f, 0, SEEK_SET) != 0 || len > (1L << 30)) {
        snprintf(msg, n, "the joint's basis %s cannot be read (%s)", path,
                 len > (1L << 30) ? "larger than 1 GiB" : "not a regular file");
        fclose(f);
        return 1;
    }
    *data = malloc((size_t)len + 1);
    if (!*data) {
        snprintf(msg, n, "out of memory reading the joint's basis (%ld bytes)", len);
        fclose(f);
        return 1;
    }
    size_t got = fread(*data, 1, (size_t)len, f);
    fclose(f);
    if (got != (size_t)len) {
        snprintf(msg, n, "the joint's basis %s: read %lu of %ld bytes", path, (unsigned long)got, len);
        return 1;
    }
    *size = (size_t)len;
    return 0;
}

static int dim_value(const Joint *J, int id)
{
    switch (id) {
    case 0: return 1;
    case 1: return J->m;
    case 2: return J->mk;
    case 3: return J->nn;
    case 4: return J->ncb;
    case 5: return J->nxb;
    case 6: return J->nw;
    }
    return -1;
}

/* the basis file checked and taken apart; 1 and why if it is not one for this FMU */
static int parse(Joint *J, size_t size, const char *token, char *msg, size_t n)
{
    const unsigned char *p = J->file;
    if (size < BASIS_HEAD + 4 || memcmp(p, "MBEJBSIS", 8) != 0) {
        snprintf(msg, n, "not a basis file of the joint (no MBEJBSIS header)");
        return 1;
    }
    if (u32_at(p + 8) != BASIS_FORMAT) {
        snprintf(msg, n, "basis file of format %u, this FMU reads format %d", u32_at(p + 8), BASIS_FORMAT);
        return 1;
    }
    if (u32_at(p + 12) != 0x01020304u) {
        snprintf(msg, n, "the basis file was written on a machine of the other byte order");
        return 1;
    }
    if (u32_at(p + 16) != BASIS_MODEL_VERSION) {
        snprintf(msg, n, "the basis file is of joint model version %u, this FMU's model is version %d: make the FMU "
                 "again (mbej-cosim export-fmu)", u32_at(p + 16), BASIS_MODEL_VERSION);
        return 1;
    }
    uint64_t payload;
    memcpy(&payload, p + 32, 8);
    if (u32_at(p + 20) != BASIS_HEAD || payload != size - BASIS_HEAD - 4) {
        snprintf(msg, n, "the basis file has %lu bytes, its header says %lu: truncated or damaged", (unsigned long)size,
                 (unsigned long)(BASIS_HEAD + payload + 4));
        return 1;
    }
    uint32_t crc = crc32_of(p, size - 4);
    if (crc != u32_at(p + size - 4)) {
        snprintf(msg, n, "the basis file's checksum does not match its contents: the file was changed or damaged");
        return 1;
    }
    J->crc = crc;
    char own[129];
    memcpy(own, p + 40, 128);
    own[128] = 0;
    if (strcmp(own, token) != 0) {
        snprintf(msg, n, "the instantiation token '%s' is not this FMU's ('%s'): the model description and the "
                 "resources do not belong together", token, own);
        return 1;
    }
    uint32_t n_values = u32_at(p + 24), n_arrays = u32_at(p + 28);
    if (n_arrays != BASIS_N_ARRAYS || (uint64_t)n_values * 48 + (uint64_t)n_arrays * 24 > payload) {
        snprintf(msg, n, "the basis file has %u arrays, this model reads %d", n_arrays, BASIS_N_ARRAYS);
        return 1;
    }
    /* named values: fixed parameters, start values, dimensions */
    const unsigned char *v = p + BASIS_HEAD;
    int dims[7] = {1, -1, -1, -1, -1, -1, -1};
    for (uint32_t k = 0; k < n_values; k++, v += 48) {
        char name[33];
        memcpy(name, v, 32);
        name[32] = 0;
        uint32_t kind = u32_at(v + 32), vr = u32_at(v + 36);
        double x;
        memcpy(&x, v + 40, 8);
        if (kind == 2) {
            int id = 0;
            for (int d = 1; d < 7; d++)
                if (strcmp(name, BASIS_DIM_NAMES[d]) == 0)
                    id = d;
            if (!id || !(x >= 1 && x <= 1e7 && x == floor(x))) {
                snprintf(msg, n, "the basis file's dimension '%s' = %g is not one this model knows", name, x);
                return 1;
            }
            dims[id] = (int)x;
            continue;
        }
        int found = -1;
        for (int q = 0; q < N_JOINT_VARS; q++)
            if (JOINT_VARS[q].vr == vr && strcmp(JOINT_VARS[q].name, name) == 0)
                found = q;
        if (found < 0 || kind > 1 || !isfinite(x) || (kind == 0 && JOINT_VARS[found].param < 0)) {
            snprintf(msg, n, "the basis file's value '%s' (value reference %u) is not a variable of this FMU", name, vr);
            return 1;
        }
        if (kind == 0) {
            J->fixed[JOINT_VARS[found].param] = x;
            J->is_fixed[JOINT_VARS[found].param] = 1;
        }
        J->start[found] = x;
        J->has_start[found] = 1;
    }
    for (int q = 0; q < N_JOINT_VARS; q++)
        if (!J->has_start[q]) {
            snprintf(msg, n, "the basis file gives no value of %s", JOINT_VARS[q].name);
            return 1;
        }
    for (int d = 1; d < 7; d++)
        if (dims[d] < 1) {
            snprintf(msg, n, "the basis file gives no dimension %s", BASIS_DIM_NAMES[d]);
            return 1;
        }
    J->m = dims[1], J->mk = dims[2], J->nn = dims[3], J->ncb = dims[4], J->nxb = dims[5], J->nw = dims[6];
    if (2 * J->mk > MAX_STATE || J->mk > 2 * J->m || J->nxb > N_XB_OUT || J->nw != J->nxb * N_CB ||
        J->ncb != N_CB * 2 * J->nn || J->nn < 2) {
        snprintf(msg, n, "the basis file's dimensions are not ones this FMU can step (%d modes, %d coordinates, at "
                 "most %d; %d crossbeams, at most %d)", J->m, J->mk, MAX_STATE / 2, J->nxb, N_XB_OUT);
        return 1;
    }
    /* the arrays: their names and shapes, then their doubles (8-byte aligned in the file) */
    const unsigned char *d = v;
    uint64_t offset = (uint64_t)(v - p) + (uint64_t)n_arrays * 24, total = 0;
    for (int a = 0; a < BASIS_N_ARRAYS; a++, d += 24) {
        char name[17];
        memcpy(name, d, 16);
        name[16] = 0;
        uint32_t rows = u32_at(d + 16), cols = u32_at(d + 20);
        uint32_t want_r = BASIS_ARRAY_SHAPE[a][0] * dim_value(J, BASIS_ARRAY_SHAPE[a][1]);
        uint32_t want_c = BASIS_ARRAY_SHAPE[a][2] * dim_value(J, BASIS_ARRAY_SHAPE[a][3]);
        if (strcmp(name, BASIS_ARRAY_NAMES[a]) != 0 || rows != want_r || cols != want_c) {
            snprintf(msg, n, "the basis file's array %d is '%s' (%u x %u), this model reads '%s' (%u x %u)", a, name,
                     rows, cols, BASIS_ARRAY_NAMES[a], want_r, want_c);
            return 1;
        }
        total += (uint64_t)rows * cols;
    }
    if (offset + 8 * total + 4 != size) {
        snprintf(msg, n, "the basis file's arrays do not fill it (%lu doubles for %lu bytes)", (unsigned long)total,
                 (unsigned long)size);
        return 1;
    }
    for (int a = 0; a < BASIS_N_ARRAYS; a++) {
        J->arr[a] = (const double *)(p + offset);
        offset += 8 * (uint64_t)(BASIS_ARRAY_SHAPE[a][0] * dim_value(J, BASIS_ARRAY_SHAPE[a][1])) *
                  (uint64_t)(BASIS_ARRAY_SHAPE[a][2] * dim_value(J, BASIS_ARRAY_SHAPE[a][3]));
    }
    const double *xn = A(J, x_nodes), *xb = A(J, xb_node);
    for (int k = 0; k + 1 < J->nn; k++)
        if (!(xn[k + 1] > xn[k])) {
            snprintf(msg, n, "the basis file's mesh is not increasing");
            return 1;
        }
    for (int j = 0; j < J->nxb; j++)
        if (!(xb[j] >= 0 && xb[j] < J->nn && xb[j] == floor(xb[j]))) {
            snprintf(msg, n, "the basis file's crossbeam nodes are not mesh nodes");
            return 1;
        }
    return 0;
}

int joint_open(void **joint, const char *resources, const char *token, char *msg, size_t n)
{
    *joint = NULL;
    Joint *J = calloc(1, sizeof *J);
    if (!J) {
        snprintf(msg, n, "out of memory");
        return 1;
    }
    size_t len = strlen(resources);
    char *path = malloc(len + strlen(BASIS_FILE) + 2);
    if (!path) {
        free(J);
        snprintf(msg, n, "out of memory");
        return 1;
    }
    int sep = len > 0 && (resources[len - 1] == '/' || resources[len - 1] == '\\');
    sprintf(path, "%s%s%s", resources, sep || !len ? "" : "/", BASIS_FILE);
    size_t size = 0;
    int rc = read_file(path, &J->file, &size, msg, n);
    if (!rc) {
        rc = parse(J, size, token, msg, n);
        if (rc) {
            char why[768];
            snprintf(why, sizeof why, "%s", msg);
            snprintf(msg, n, "the joint's basis %s refused: %s", path, why);
        }
    }
    free(path);
    if (rc) {
        joint_close(J);
        return 1;
    }
    J->N = 2 * J->mk;
    J->ld = (J->N + 7) / 8 * 8;
    long N = J->N, ld = J->ld;
    J->L = block(J, (size_t)(N_F + N_CB) * J->m);
    J->G0 = block(J, (size_t)N_F * N);
    J->adv = block(J, N);
    J->gt = block(J, (size_t)N_F * ld);
    J->rout = block(J, (size_t)N_OUT * ld);
    J->rw = block(J, (size_t)2 * J->nw * ld);
    J->dw = block(J, (size_t)2 * J->nw * N_F);
    J->out = block(J, N_OUT);
    J->wout = block(J, 2 * J->nw);
    J->tmp = block(J, N);
    J->acc = block(J, N);
    J->q = block(J, J->m);
    J->qd = block(J, J->m);
    int ok = J->L && J->G0 && J->adv && J->gt && J->rout && J->rw && J->dw && J->out && J->wout && J->tmp && J->acc &&
             J->q && J->qd;
    for (int k = 0; k < JOINT_H_CACHE && ok; k++) {
        J->cache[k].adv = block(J, N);
        J->cache[k].gt = block(J, (size_t)N_F * ld);
        ok = J->cache[k].adv && J->cache[k].gt;
    }
    if (!ok) {
        snprintf(msg, n, "out of memory for the joint's rows");
        joint_close(J);
        return 1;
    }
    /* the weld rows on eta do not depend on the paths: kernel rows (Re C, -Im C) once */
    const double *C = A(J, Cweld);
    for (int r = 0; r < 2 * J->nw; r++)
        for (int k = 0; k < J->mk; k++) {
            J->rw[r * ld + 2 * k] = C[r * N + 2 * k];
            J->rw[r * ld + 2 * k + 1] = -C[r * N + 2 * k + 1];
        }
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
    *joint = J;
    return 0;
}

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
                 num(a, sizeof a, J->fixed[k]), *JOINT_VARS[q].unit ? " " : "", JOINT_VARS[q].unit,
                 num(b, sizeof b, x), JOINT_VARS[q].name, b);
        return 1;
    }
    return 0;
}

static double par(const double *v, int k)
{
    return v[J_PARAMS + k];
}

static double section_modulus(const double *v)
{
    return par(v, JP_W_Z) > 0 ? par(v, JP_W_Z) : 2.0 * par(v, JP_I_Z) / par(v, JP_HZ);
}

/* "parameter name = value is out of range: it must be rule" (cosim_common.parameters) */
static int refuse(char *msg, size_t n, const char *kind, const char *name, double value, const char *rule)
{
    char a[32];
    snprintf(msg, n, "%s %s = %s is out of range: it must be %s", kind, name, num(a, sizeof a, value), rule);
    return 1;
}

static const char *WHEEL_NAMES[N_WHEELS] = {"FL", "FR", "RL", "RR"};

static int check_paths(const double *v, char *msg, size_t n)
{
    double L = par(v, JP_L_Z);
    char rule[96], a[32], name[16];
    for (int w = 0; w < N_WHEELS; w++) {
        double x = v[J_X + w];
        if (!(x >= 0 && x <= L)) {
            snprintf(rule, sizeof rule, "in [0, L_Z = %s] m", num(a, sizeof a, L));
            snprintf(name, sizeof name, "x_%s", WHEEL_NAMES[w]);
            return refuse(msg, n, "input", name, x, rule);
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
static void make_rows(Joint *J, const double *v)
{
    int m = J->m, mk = J->mk;
    long N = J->N, ld = J->ld;
    const double *phi = A(J, phi_cb), *Vq = A(J, Vq), *Vv = A(J, Vv), *Vinv = A(J, Vinv_f), *lam = A(J, lam);
    const double *w2 = A(J, w2), *R = A(J, R), *WK = A(J, WK);
    double x[N_WHEELS], dt = par(v, JP_dt), xmon = par(v, JP_x_monitor);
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
    double k1 = par(v, JP_k1);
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

/* the rows of the array's key, made again if it changed (paths applied, a state restored, a new step) */
static void ensure_rows(Joint *J, double *v)
{
    if (!J->valid || J->key_xmon != par(v, JP_x_monitor) || J->key_dt != par(v, JP_dt) ||
        memcmp(J->key_x, v + J_XAPP, sizeof J->key_x) != 0)
        make_rows(J, v);
    J->plan[P_Z] = (int64_t)(intptr_t)(v + J_Z);
    J->plan[P_FLAST] = (int64_t)(intptr_t)(v + J_FLAST);
}

/* the input paths applied where they differ from the state's (ModalStepper.set_wheel_paths: the state kept) */
static int apply_paths(Joint *J, double *v, char *msg, size_t n)
{
    if (memcmp(v + J_X, v + J_XAPP, N_WHEELS * sizeof *v) != 0) {
        if (check_paths(v, msg, n))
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
        if (k >= 0 && J->is_fixed[k] && par(v, k) != J->fixed[k])
            return joint_set_check(v, J, JOINT_VARS[q].vr, par(v, k), msg, n);
    }
    if (!(isfinite(par(v, JP_HZ)) && par(v, JP_HZ) > 0))
        return refuse(msg, n, "parameter", "HZ", par(v, JP_HZ), "> 0 m");
    if (!(isfinite(par(v, JP_W_Z)) && par(v, JP_W_Z) >= 0))
        return refuse(msg, n, "parameter", "W_Z", par(v, JP_W_Z), "> 0 m3 (or 0: 2 I_Z / HZ)");
    if (!(isfinite(par(v, JP_A_weld)) && par(v, JP_A_weld) >= 0))
        return refuse(msg, n, "parameter", "A_weld", par(v, JP_A_weld), "> 0 m2 (or 0: no bearing-force term)");
    if (!(isfinite(par(v, JP_dt)) && par(v, JP_dt) > 0))
        return refuse(msg, n, "parameter", "dt", par(v, JP_dt), "> 0 s");
    double L = par(v, JP_L_Z), xm = par(v, JP_x_monitor);
    if (!(isfinite(xm) && xm >= 0 && xm <= L)) {
        snprintf(rule, sizeof rule, "in [0, %s] m", num(a, sizeof a, L));
        return refuse(msg, n, "parameter", "x_monitor", xm, rule);
    }
    if (check_paths(v, msg, n))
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

static void clock_add(double *part, double h)
{
    double s = part[0], c = part[1], t = s + h;
    if (fabs(s) >= fabs(h))
        c += (s - t) + h;
    else
        c += (h - t) + s;
    part[0] = t;
    part[1] = c;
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
    double dt = par(v, JP_dt);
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

int joint_lazy(double *v, void *joint, char *msg, size_t n)
{
    Joint *J = joint;
    if (apply_paths(J, v, msg, n))
        return 1;
    int m = J->m, nw = J->nw, nxb = J->nxb;
    long N = J->N;
    /* weld moments and the bearing forces they use: kernel rows plus the static share */
    mbej_joint_rows(J->plan, 0, 2 * nw, 1);
    double W = section_modulus(v), Aw = par(v, JP_A_weld);
    memset(v + J_M, 0, N_XB_OUT * N_CB * sizeof *v);
    memset(v + J_SIGMA, 0, N_XB_OUT * N_CB * sizeof *v);
    for (int r = 0; r < nw; r++) {
        double M = J->wout[r], s = M / W;
        if (Aw > 0)
            s = s - J->wout[nw + r] / Aw;
        v[J_M + r] = M;
        v[J_SIGMA + r] = s;
    }
    /* bearing forces of the modal state: q = Re(Vq eta), qdot = Re(Vv eta), u = phi q at the bearings */
    const double *z = v + J_Z, *Vq = A(J, Vq), *Vv = A(J, Vv);
    for (int j = 0; j < m; j++) {
        double a = 0.0, b = 0.0;
        for (long k = 0; k < N; k += 2) {
            a += Vq[(size_t)j * N + k] * z[k] - Vq[(size_t)j * N + k + 1] * z[k + 1];
            b += Vv[(size_t)j * N + k] * z[k] - Vv[(size_t)j * N + k + 1] * z[k + 1];
        }
        J->q[j] = a;
        J->qd[j] = b;
    }
    const double *pa = A(J, phi_a), *pb = A(J, phi_b), *p0 = A(J, phi_0);
    double k1 = par(v, JP_k1), c1 = par(v, JP_c1), k2 = par(v, JP_k2), c2 = par(v, JP_c2);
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
        if (!(v[J_XAPP + w] >= 0 && v[J_XAPP + w] <= par(v, JP_L_Z))) {
            snprintf(msg, n, "its wheel paths are not on the centre beams");
            return 1;
        }
    return 0;
}
