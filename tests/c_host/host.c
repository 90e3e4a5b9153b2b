/*
 * A plain C FMI 2.0 co-simulation host (no Python in the process), for tests/test_c_host.py.
 *
 *   host CONFIG RESULTS
 *
 * CONFIG (written by the test; one item per line):
 *   fmu <k> <unzip dir> <modelIdentifier> <guid> <instance name>   FMUs k = 0, 1, ...
 *   time <start> <stop> <communication step>
 *   real <k> <vr> <value>                      set after fmi2EnterInitializationMode
 *   couple <from k> <from vr> <to k> <to vr>   output -> input, exchanged at every point
 *   record <k> <vr>                            written to RESULTS at every point
 *   bench <k> <calls> <repeats> <n> <vr>...    after the initialisation: <repeats> times <calls>
 *                                              fmi2GetReal of the n values of FMU k, timed
 *   null_calls                                 if an fmi2Instantiate returns NULL: call the other
 *                                              functions with that NULL and print their statuses
 *
 * Per FMU: dlopen binaries/linux64/<modelIdentifier>.so, fmi2Instantiate (logging on),
 * fmi2SetupExperiment, fmi2EnterInitializationMode, the `real` values,
 * fmi2ExitInitializationMode.  Then a Jacobi loop: at each communication point t_n = start +
 * n h, read every coupled output of every FMU (one fmi2GetReal per FMU), write them into the
 * inputs (one fmi2SetReal per FMU), fmi2DoStep every FMU from t_n by h; until stop.  Then
 * fmi2Terminate, fmi2FreeInstance, dlclose.  RESULTS: one line per point (t_0 after the
 * initialisation, then after each step): t and the recorded values, %.17g.
 *
 * stdout: "python_in_process_before 0|1", timings "time_<what> <seconds>", the benchmark as
 * "bench_getreal_<repeat> <seconds per call>", the NULL calls as "null_<function> <status>".
 * The logger prints "[log <status>] <instance> (<category>): <message>", "(NULL)" for a NULL
 * category.  Exit status: 0 success, 2 a call failed or fmi2Instantiate returned NULL (messages
 * on stderr), 1 usage.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "host_common.h"

#define MAX_FMU 4
#define MAX_VR 512

typedef struct {
    char dir[2048], id[256], guid[256], name[256];
    void *lib;
    fmi2Component c;
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                 fmi2Boolean, fmi2Boolean);
    void (*freeInstance)(fmi2Component);
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*enterInit)(fmi2Component);
    fmi2Status (*exitInit)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*setReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*doStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    /* coupled outputs read from this FMU, inputs written into it, recorded outputs */
    fmi2ValueReference out_vr[MAX_VR], in_vr[MAX_VR], rec_vr[MAX_VR];
    fmi2Real out_val[MAX_VR], in_val[MAX_VR], rec_val[MAX_VR];
    size_t n_out, n_in, n_rec;
} Fmu;

typedef struct { int from, from_pos, to, to_pos; } Couple;

static struct {
    int k, calls, repeats, n;
    fmi2ValueReference vr[MAX_VR];
    fmi2Real val[MAX_VR];
} bench = {-1, 0, 0, 0, {0}, {0}};
static int null_calls = 0;

static Fmu fmu[MAX_FMU];
static int n_fmu = 0;
static Couple couples[MAX_VR];
static int n_couples = 0;
static fmi2Real t_start = 0, t_stop = 0, h = 0;
static int errors_logged = 0;

static void logger(void *env, fmi2String instance, fmi2Status status, fmi2String category, fmi2String message,
                   ...)
{
    (void)env;
    if (status >= fmi2Error)
        errors_logged++;
    fprintf(stderr, "[log %d] %s (%s): %s\n", (int)status, instance ? instance : "?", category ? category : "NULL",
            message ? message : "");
}

static void fail(const char *what, int k)
{
    fprintf(stderr, "host: %s failed (FMU %d)\n", what, k);
    for (int j = 0; j < n_fmu; j++)
        if (fmu[j].c)
            fmu[j].freeInstance(fmu[j].c);  /* after an error only fmi2FreeInstance */
    exit(2);
}

#define CHECK(call, what, k) do { if ((call) > fmi2Warning) fail(what, k); } while (0)

static void *sym(Fmu *f, const char *name)
{
    void *p = dlsym(f->lib, name);
    if (!p) {
        fprintf(stderr, "host: %s not exported by %s\n", name, f->id);
        exit(2);
    }
    return p;
}

static size_t add(fmi2ValueReference *list, size_t *n, fmi2ValueReference vr)
{
    for (size_t i = 0; i < *n; i++)
        if (list[i] == vr)
            return i;
    list[*n] = vr;
    return (*n)++;
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: host CONFIG RESULTS\n");
        return 1;
    }
    FILE *cfg = fopen(argv[1], "r");
    if (!cfg) {
        perror(argv[1]);
        return 1;
    }
    struct { int k; fmi2ValueReference vr; fmi2Real v; } reals[MAX_VR];
    int n_reals = 0;
    char word[64];
    while (fscanf(cfg, "%63s", word) == 1) {
        if (!strcmp(word, "fmu")) {
            int k;
            if (fscanf(cfg, "%d", &k) != 1 || k != n_fmu || k >= MAX_FMU)
                return 1;
            Fmu *f = &fmu[n_fmu++];
            if (fscanf(cfg, "%2047s %255s %255s %255s", f->dir, f->id, f->guid, f->name) != 4)
                return 1;
        } else if (!strcmp(word, "time")) {
            if (fscanf(cfg, "%lf %lf %lf", &t_start, &t_stop, &h) != 3)
                return 1;
        } else if (!strcmp(word, "real")) {
            if (fscanf(cfg, "%d %u %lf", &reals[n_reals].k, &reals[n_reals].vr, &reals[n_reals].v) != 3)
                return 1;
            n_reals++;
        } else if (!strcmp(word, "couple")) {
            int a, b;
            fmi2ValueReference va, vb;
            if (fscanf(cfg, "%d %u %d %u", &a, &va, &b, &vb) != 4)
                return 1;
            Couple *c = &couples[n_couples++];
            c->from = a;
            c->to = b;
            c->from_pos = (int)add(fmu[a].out_vr, &fmu[a].n_out, va);
            c->to_pos = (int)add(fmu[b].in_vr, &fmu[b].n_in, vb);
        } else if (!strcmp(word, "record")) {
            int k;
            fmi2ValueReference vr;
            if (fscanf(cfg, "%d %u", &k, &vr) != 2)
                return 1;
            fmu[k].rec_vr[fmu[k].n_rec++] = vr;
        } else if (!strcmp(word, "bench")) {
            if (fscanf(cfg, "%d %d %d %d", &bench.k, &bench.calls, &bench.repeats, &bench.n) != 4 || bench.n > MAX_VR)
                return 1;
            for (int i = 0; i < bench.n; i++)
                if (fscanf(cfg, "%u", &bench.vr[i]) != 1)
                    return 1;
        } else if (!strcmp(word, "null_calls")) {
            null_calls = 1;
        } else {
            fprintf(stderr, "host: unknown config item %s\n", word);
            return 1;
        }
    }
    fclose(cfg);
    FILE *out = fopen(argv[2], "w");
    if (!out) {
        perror(argv[2]);
        return 1;
    }

    printf("python_in_process_before %d\n", dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (int k = 0; k < n_fmu; k++) {
        Fmu *f = &fmu[k];
        char path[8192], uri[8192];
        snprintf(path, sizeof path, "%.4000s/binaries/linux64/%.255s.so", f->dir, f->id);
        snprintf(uri, sizeof uri, "file://%.4000s/resources", f->dir);
        double t0 = now();
        f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!f->lib) {
            fprintf(stderr, "host: dlopen failed: %s\n", dlerror());
            return 2;
        }
        printf("time_dlopen_%d %.6f\n", k, now() - t0);
        *(void **)&f->instantiate = sym(f, "fmi2Instantiate");
        *(void **)&f->freeInstance = sym(f, "fmi2FreeInstance");
        *(void **)&f->setup = sym(f, "fmi2SetupExperiment");
        *(void **)&f->enterInit = sym(f, "fmi2EnterInitializationMode");
        *(void **)&f->exitInit = sym(f, "fmi2ExitInitializationMode");
        *(void **)&f->terminate = sym(f, "fmi2Terminate");
        *(void **)&f->getReal = sym(f, "fmi2GetReal");
        *(void **)&f->setReal = sym(f, "fmi2SetReal");
        *(void **)&f->doStep = sym(f, "fmi2DoStep");
        t0 = now();
        f->c = f->instantiate(f->name, fmi2CoSimulation, f->guid, uri, &cb, 0, 1);
        if (!f->c) {
            fprintf(stderr, "host: fmi2Instantiate returned NULL (FMU %d)\n", k);
            if (null_calls) {  /* what a host that goes on anyway meets (ecos calls fmi2SetupExperiment) */
                fmi2ValueReference vr = 0;
                fmi2Real v = 0.0;
                printf("null_fmi2SetupExperiment %d\n", (int)f->setup(NULL, 0, 0.0, t_start, 1, t_stop));
                printf("null_fmi2EnterInitializationMode %d\n", (int)f->enterInit(NULL));
                printf("null_fmi2ExitInitializationMode %d\n", (int)f->exitInit(NULL));
                printf("null_fmi2SetReal %d\n", (int)f->setReal(NULL, &vr, 1, &v));
                printf("null_fmi2GetReal %d\n", (int)f->getReal(NULL, &vr, 1, &v));
                printf("null_fmi2DoStep %d\n", (int)f->doStep(NULL, t_start, h, 1));
                printf("null_fmi2Terminate %d\n", (int)f->terminate(NULL));
                f->freeInstance(NULL);
                printf("null_fmi2FreeInstance done\n");
                fflush(stdout);
            }
            return 2;
        }
        printf("time_instantiate_%d %.6f\n", k, now() - t0);
    }
    double t0 = now();
    for (int k = 0; k < n_fmu; k++) {
        CHECK(fmu[k].setup(fmu[k].c, 0, 0.0, t_start, 1, t_stop), "fmi2SetupExperiment", k);
        CHECK(fmu[k].enterInit(fmu[k].c), "fmi2EnterInitializationMode", k);
    }
    for (int i = 0; i < n_reals; i++)
        CHECK(fmu[reals[i].k].setReal(fmu[reals[i].k].c, &reals[i].vr, 1, &reals[i].v), "fmi2SetReal", reals[i].k);
    for (int k = 0; k < n_fmu; k++)
        CHECK(fmu[k].exitInit(fmu[k].c), "fmi2ExitInitializationMode", k);
    printf("time_initialise %.6f\n", now() - t0);
    if (errors_logged) {
        fprintf(stderr, "host: errors logged during initialisation\n");
        fail("initialisation", -1);
    }
    if (bench.k >= 0) {
        Fmu *f = &fmu[bench.k];
        CHECK(f->getReal(f->c, bench.vr, (size_t)bench.n, bench.val), "fmi2GetReal", bench.k);  /* warm */
        for (int r = 0; r < bench.repeats; r++) {
            double b0 = now();
            for (int i = 0; i < bench.calls; i++)
                CHECK(f->getReal(f->c, bench.vr, (size_t)bench.n, bench.val), "fmi2GetReal", bench.k);
            printf("bench_getreal_%d %.9f\n", r, (now() - b0) / bench.calls);
        }
    }

    long n_steps = (long)((t_stop - t_start) / h + 0.5);
    t0 = now();
    for (long n = 0; n <= n_steps; n++) {
        fmi2Real t = t_start + n * h;
        fprintf(out, "%.17g", t);
        for (int k = 0; k < n_fmu; k++) {
            if (fmu[k].n_rec)
                CHECK(fmu[k].getReal(fmu[k].c, fmu[k].rec_vr, fmu[k].n_rec, fmu[k].rec_val), "fmi2GetReal", k);
            for (size_t i = 0; i < fmu[k].n_rec; i++)
                fprintf(out, " %.17g", fmu[k].rec_val[i]);
        }
        fputc('\n', out);
        if (n == n_steps)
            break;
        for (int k = 0; k < n_fmu; k++)
            CHECK(fmu[k].getReal(fmu[k].c, fmu[k].out_vr, fmu[k].n_out, fmu[k].out_val), "fmi2GetReal", k);
        for (int i = 0; i < n_couples; i++)
            fmu[couples[i].to].in_val[couples[i].to_pos] = fmu[couples[i].from].out_val[couples[i].from_pos];
        for (int k = 0; k < n_fmu; k++)
            CHECK(fmu[k].setReal(fmu[k].c, fmu[k].in_vr, fmu[k].n_in, fmu[k].in_val), "fmi2SetReal", k);
        for (int k = 0; k < n_fmu; k++)
            CHECK(fmu[k].doStep(fmu[k].c, t, h, 1), "fmi2DoStep", k);
    }
    double loop = now() - t0;
    printf("steps %ld\ntime_loop %.6f\ntime_per_step %.9f\n", n_steps, loop, n_steps ? loop / n_steps : 0.0);
    fclose(out);
    for (int k = 0; k < n_fmu; k++) {
        CHECK(fmu[k].terminate(fmu[k].c), "fmi2Terminate", k);
        fmu[k].freeInstance(fmu[k].c);
        fmu[k].c = NULL;
    }
    for (int k = 0; k < n_fmu; k++)
        dlclose(fmu[k].lib);
    printf("python_in_process_after %d\n", dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL);
    fflush(stdout);
    return 0;
}
