/*
 * A plain C FMI 2.0 master for the crossing (no Python anywhere): the vehicle and the joint FMU coupled
 * as libcosim couples them (fixed step, plain Jacobi: both FMUs step from t, then every connection's
 * output is read and passed to its input), for tests/test_native_joint.py and
 * benchmarks/bench_native_joint.py; builds for Linux (dlopen) and, with zig, for Windows (LoadLibrary;
 * run under wine).
 *
 *   pair_host VLIB VGUID VRES JLIB JGUID JRES SETUP STOP STEP
 *
 * VLIB, JLIB: the two FMUs' binaries; GUIDs; VRES, JRES: their fmuResourceLocation URIs.  SETUP, one
 * item a line (FMU 0 the vehicle, 1 the joint):
 *   p FMU VR VALUE        a Real parameter set before initialisation (%.17g)
 *   i FMU VR VALUE        an Integer parameter
 *   b FMU VR VALUE        a Boolean parameter (0 / 1)
 *   c FMU VR FMU2 VR2     a connection: the Real output VR of FMU to the input VR2 of FMU2
 *   r FMU VR              a Real output recorded (its min and max are printed)
 *   f FMU VR              a Real input driven by the host: at step j the k-th such input is
 *                         4e4 ((7 j + 3 k) mod 50) / 50 N (exact in every C: no library function)
 * VLIB "-": the joint alone (no vehicle; its driven inputs only, and every 7th step 0.6 STEP long, so
 * that the transitions of other lengths run too).
 * Initialisation: parameters set, the connections passed once in Initialization Mode, then steps of
 * STEP to STOP; an output is recorded after each step, before the inputs are passed (libcosim's order).
 *
 * stdout: "libpython_mapped 0|1" (from /proc/self/maps on Linux; -1 elsewhere), "steps N", per recorded
 * output "max_<fmu>_<vr> V" and "min_<fmu>_<vr> V" (%.17g) and "bits_<fmu>_<vr> H" (a 64-bit FNV-1a hash of
 * the bytes of every value recorded: equal hashes, the same history to the bit), and "joint_exchange_us M":
 * the median time of
 * the joint's part of a step where a wheel force is non-zero (its inputs set, fmi2DoStep, its recorded
 * and connected outputs read).  Exit status 0, 2 if a call failed (messages on stderr), 1 usage.
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "host_common.h"

typedef struct {
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                 fmi2Boolean, fmi2Boolean);
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*enter_init)(fmi2Component);
    fmi2Status (*exit_init)(fmi2Component);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
    fmi2Status (*set_integer)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *);
    fmi2Status (*set_boolean)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Boolean *);
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*terminate)(fmi2Component);
    void (*free_instance)(fmi2Component);
    fmi2Component c;
} Fmu;

static void logger(void *env, fmi2String name, fmi2Status status, fmi2String category, fmi2String message, ...)
{
    (void)env;
    if (status != fmi2OK)
        fprintf(stderr, "[%s] %s: %s\n", category, name, message);
}

static int load(Fmu *f, const char *lib_path)
{
    void *lib = open_library(lib_path);
    if (!lib) {
        fprintf(stderr, "cannot load %s\n", lib_path);
        return 0;
    }
#define SYM(field, name)                                     \
    if (!(*(void **)&f->field = symbol(lib, name))) {       \
        fprintf(stderr, "%s lacks %s\n", lib_path, name);  \
        return 0;                                          \
    }
    SYM(instantiate, "fmi2Instantiate")
    SYM(setup, "fmi2SetupExperiment")
    SYM(enter_init, "fmi2EnterInitializationMode")
    SYM(exit_init, "fmi2ExitInitializationMode")
    SYM(set_real, "fmi2SetReal")
    SYM(get_real, "fmi2GetReal")
    SYM(set_integer, "fmi2SetInteger")
    SYM(set_boolean, "fmi2SetBoolean")
    SYM(do_step, "fmi2DoStep")
    SYM(terminate, "fmi2Terminate")
    SYM(free_instance, "fmi2FreeInstance")
    return 1;
}

#define MAX_ITEMS 4096
typedef struct {
    char kind;
    int fmu, fmu2;
    unsigned vr, vr2;
    double value;
} Item;

static int libpython_mapped(void)
{
#ifdef __linux__
    FILE *m = fopen("/proc/self/maps", "r");
    char line[4096];
    int found = 0;
    if (!m)
        return -1;
    while (fgets(line, sizeof line, m))
        if (strstr(line, "libpython"))
            found = 1;
    fclose(m);
    return found;
#else
    return -1;
#endif
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

#define CHECK(call)                                                   \
    if ((call) > fmi2Warning) {                                       \
        fprintf(stderr, "%s failed at line %d\n", #call, __LINE__); \
        return 2;                                                   \
    }

int main(int argc, char **argv)
{
    if (argc != 10) {
        fprintf(stderr, "usage: pair_host VLIB VGUID VRES JLIB JGUID JRES SETUP STOP STEP\n");
        return 1;
    }
    static Item items[MAX_ITEMS];
    int n = 0;
    FILE *s = fopen(argv[7], "r");
    if (!s) {
        fprintf(stderr, "cannot read %s\n", argv[7]);
        return 1;
    }
    char kind;
    while (n < MAX_ITEMS && fscanf(s, " %c", &kind) == 1) {
        Item *it = &items[n++];
        it->kind = kind;
        if (kind == 'c') {
            if (fscanf(s, "%d %u %d %u", &it->fmu, &it->vr, &it->fmu2, &it->vr2) != 4)
                return 1;
        } else if (kind == 'r' || kind == 'f') {
            if (fscanf(s, "%d %u", &it->fmu, &it->vr) != 2)
                return 1;
        } else if (fscanf(s, "%d %u %lf", &it->fmu, &it->vr, &it->value) != 3) {
            return 1;
        }
    }
    fclose(s);
    double stop = atof(argv[8]), h = atof(argv[9]);
    Fmu fmu[2];
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    const char *libs[2] = {argv[1], argv[4]}, *guids[2] = {argv[2], argv[5]}, *res[2] = {argv[3], argv[6]};
    int alone = strcmp(argv[1], "-") == 0, first = alone ? 1 : 0;
    for (int k = first; k < 2; k++) {
        if (!load(&fmu[k], libs[k]))
            return 2;
        fmu[k].c = fmu[k].instantiate(k ? "joint" : "vehicle", fmi2CoSimulation, guids[k], res[k], &cb, 0, 0);
        if (!fmu[k].c) {
            fprintf(stderr, "fmi2Instantiate of %s failed\n", libs[k]);
            return 2;
        }
        CHECK(fmu[k].setup(fmu[k].c, 0, 0.0, 0.0, 1, stop))
        CHECK(fmu[k].enter_init(fmu[k].c))
    }
    for (int k = 0; k < n; k++) {
        Item *it = &items[k];
        if (it->fmu < first)
            continue;
        if (it->kind == 'p') {
            CHECK(fmu[it->fmu].set_real(fmu[it->fmu].c, &it->vr, 1, &it->value))
        } else if (it->kind == 'i') {
            fmi2Integer v = (fmi2Integer)it->value;
            CHECK(fmu[it->fmu].set_integer(fmu[it->fmu].c, &it->vr, 1, &v))
        } else if (it->kind == 'b') {
            fmi2Boolean v = it->value != 0;
            CHECK(fmu[it->fmu].set_boolean(fmu[it->fmu].c, &it->vr, 1, &v))
        }
    }
    static double buf[MAX_ITEMS], lo[MAX_ITEMS], hi[MAX_ITEMS];
    static unsigned long long bits[MAX_ITEMS];
    /* the connections once in Initialization Mode: every output read, then every input set */
    for (int k = 0; k < n && !alone; k++)
        if (items[k].kind == 'c')
            CHECK(fmu[items[k].fmu].get_real(fmu[items[k].fmu].c, &items[k].vr, 1, &buf[k]))
    for (int k = 0; k < n && !alone; k++)
        if (items[k].kind == 'c')
            CHECK(fmu[items[k].fmu2].set_real(fmu[items[k].fmu2].c, &items[k].vr2, 1, &buf[k]))
    for (int k = first; k < 2; k++)
        CHECK(fmu[k].exit_init(fmu[k].c))
    for (int k = 0; k < n; k++)
        lo[k] = 1e300, hi[k] = -1e300, bits[k] = 1469598103934665603ULL;
    long steps = (long)(stop / h + 0.5), timed = 0;
    double *joint_us = malloc(sizeof(double) * (size_t)(steps + 1)), joint_in = 0.0;
    if (!joint_us)
        return 2;
    double t_alone = 0.0;
    for (long j = 0; j < steps; j++) {
        double t = alone ? t_alone : j * h, tj = 0.0, hj = alone && j % 7 == 6 ? 0.6 * h : h;
        if (alone) { /* the driven inputs of step j */
            int q = 0;
            for (int k = 0; k < n; k++)
                if (items[k].kind == 'f') {
                    double v = 4e4 * (double)((7 * j + 3 * q++) % 50) / 50.0;
                    CHECK(fmu[1].set_real(fmu[1].c, &items[k].vr, 1, &v))
                }
            t_alone += hj;
        }
        for (int f = 1; f >= first; f--) { /* the joint, then the vehicle: its step, then its outputs read */
            double t0 = now();
            CHECK(fmu[f].do_step(fmu[f].c, t, hj, 1))
            for (int k = 0; k < n; k++) {
                Item *it = &items[k];
                if ((it->kind == 'c' || it->kind == 'r') && it->fmu == f) {
                    CHECK(fmu[f].get_real(fmu[f].c, &it->vr, 1, &buf[k]))
                    if (it->kind == 'r') {
                        lo[k] = buf[k] < lo[k] ? buf[k] : lo[k];
                        hi[k] = buf[k] > hi[k] ? buf[k] : hi[k];
                        const unsigned char *b = (const unsigned char *)&buf[k];
                        for (int q = 0; q < 8; q++)
                            bits[k] = (bits[k] ^ b[q]) * 1099511628211ULL;
                    }
                }
            }
            if (f == 1)
                tj += now() - t0;
        }
        joint_in = 0.0;
        for (int f = 1; f >= first && !alone; f--) { /* every input from the outputs read */
            double t0 = now();
            for (int k = 0; k < n; k++)
                if (items[k].kind == 'c' && items[k].fmu2 == f) {
                    CHECK(fmu[f].set_real(fmu[f].c, &items[k].vr2, 1, &buf[k]))
                    if (f == 1 && buf[k] != 0.0 && j + 1 < steps)
                        joint_in = 1.0;
                }
            if (f == 1)
                tj += now() - t0;
        }
        if (joint_in != 0.0) /* a wheel force on the joint: its inputs set, its step and its outputs read */
            joint_us[timed++] = 1e6 * tj;
    }
    for (int k = first; k < 2; k++) {
        CHECK(fmu[k].terminate(fmu[k].c))
        fmu[k].free_instance(fmu[k].c);
    }
    printf("libpython_mapped %d\n", libpython_mapped());
    printf("steps %ld\n", steps);
    for (int k = 0; k < n; k++)
        if (items[k].kind == 'r') {
            printf("max_%d_%u %.17g\n", items[k].fmu, items[k].vr, hi[k]);
            printf("min_%d_%u %.17g\n", items[k].fmu, items[k].vr, lo[k]);
            printf("bits_%d_%u %016llx\n", items[k].fmu, items[k].vr, bits[k]);
        }
    if (timed) {
        qsort(joint_us, (size_t)timed, sizeof *joint_us, cmp);
        printf("joint_exchange_us %.3f\n", joint_us[timed / 2]);
    }
    free(joint_us);
    return 0;
}
