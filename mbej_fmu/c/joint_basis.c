/* The native joint's basis file (mbej_fmu/basis_file.py): read, checked, parsed (joint.h). */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "joint_internal.h"


double *jt_block(Joint *J, size_t count)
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
    J->L = jt_block(J, (size_t)(N_F + N_CB) * J->m);
    J->G0 = jt_block(J, (size_t)N_F * N);
    J->adv = jt_block(J, N);
    J->gt = jt_block(J, (size_t)N_F * ld);
    J->rout = jt_block(J, (size_t)N_OUT * ld);
    J->rw = jt_block(J, (size_t)2 * J->nw * ld);
    J->dw = jt_block(J, (size_t)2 * J->nw * N_F);
    J->out = jt_block(J, N_OUT);
    J->wout = jt_block(J, 2 * J->nw);
    J->tmp = jt_block(J, N);
    J->acc = jt_block(J, N);
    J->q = jt_block(J, J->m);
    J->qd = jt_block(J, J->m);
    J->qspan = jt_block(J, (size_t)2 * J->m);
    int ok = J->L && J->G0 && J->adv && J->gt && J->rout && J->rw && J->dw && J->out && J->wout && J->tmp && J->acc &&
             J->q && J->qd && J->qspan;
    if (ok) { /* each mode's eigenvectors with a nonzero in Vq or Vv: a contiguous run for a basis solved per symmetry
               * class (mbej_fmu/basis.py), all of them otherwise; the products skip exact zeros only */
        const double *Vq = A(J, Vq), *Vv = A(J, Vv);
        for (int j = 0; j < J->m; j++) {
            long lo = N, hi = 0;
            for (long k = 0; k < N; k += 2) {
                const double *a = Vq + (size_t)j * N + k, *b = Vv + (size_t)j * N + k;
                if (a[0] != 0.0 || a[1] != 0.0 || b[0] != 0.0 || b[1] != 0.0) {
                    if (k < lo)
                        lo = k;
                    hi = k + 2;
                }
            }
            J->qspan[2 * j] = (double)(lo < hi ? lo : 0);
            J->qspan[2 * j + 1] = (double)(lo < hi ? hi : 0);
        }
    }
    for (int k = 0; k < JOINT_H_CACHE && ok; k++) {
        J->cache[k].adv = jt_block(J, N);
        J->cache[k].gt = jt_block(J, (size_t)N_F * ld);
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
    jt_set_plan(J);
    *joint = J;
    return 0;
}

