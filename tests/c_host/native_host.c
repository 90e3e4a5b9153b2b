/*
 * A plain C FMI 2.0 host for one co-simulation FMU alone (no Python anywhere), for
 * tests/test_native_c_host.py and benchmarks/bench_native.py; builds for Linux (dlopen) and, with
 * zig, for Windows (LoadLibrary; run under wine).
 *
 *   native_host LIBRARY GUID RESOURCES STOP STEP RESULTS [REPEATS VR_IN...] -- VR_OUT...
 *
 * Among VR_IN, an argument rVR=VALUE or iVR=VALUE is no input but a parameter, set with fmi2SetReal
 * or fmi2SetInteger right after instantiation (a scenario: a rough road's class and seed).
 *
 * Instantiates the FMU (logging on; RESOURCES: its fmuResourceLocation URI, "" if it needs none), runs from 0 to STOP in communication steps of STEP with the
 * inputs at their start values (the vehicle: a rigid joint) and writes RESULTS: one line per
 * communication point, t and the VR_OUT values, %.17g.  With REPEATS > 0 and input value
 * references VR_IN, it then times REPEATS communication steps from the state at t = STOP (restored
 * with fmi2SetFMUstate before each, the inputs set to 0 by fmi2SetReal): the median of fmi2DoStep
 * alone ("step_us") and of the whole exchange fmi2SetReal + fmi2DoStep + fmi2GetReal of the
 * outputs ("exchange_us").
 *
 * stdout: "libpython_mapped 0|1" (from /proc/self/maps on Linux; -1 elsewhere), "peak_<vr> <max>"
 * of each recorded output, timings.  Exit status 0, 2 if a call failed (messages on stderr), 1 usage.
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "host_common.h"

#define MAX_VR 256

static void logger(void *env, fmi2String instance, fmi2Status status, fmi2String category, fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "[log %d] %s (%s): %s\n", (int)status, instance ? instance : "?", category ? category : "(NULL)",
            message ? message : "");
}

static int libpython_mapped(void)
{
#ifdef _WIN32
    return -1;
#else
    FILE *f = fopen("/proc/self/maps", "r");
    char line[4096];
    int found = 0;
    if (!f)
        return -1;
    while (fgets(line, sizeof line, f))
        if (strstr(line, "libpython"))
            found = 1;
    fclose(f);
    return found;
#endif
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

#define CALL(expr, what)                                          \
    do {                                                          \
        fmi2Status s_ = (expr);                                   \
        if (s_ > fmi2Warning) {                                   \
            fprintf(stderr, "host: %s returned %d\n", what, s_);  \
            return 2;                                             \
        }                                                         \
    } while (0)

int main(int argc, char **argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: native_host LIBRARY GUID RESOURCES STOP STEP RESULTS [REPEATS VR_IN...] -- VR_OUT...\n");
        return 1;
    }
    const char *path = argv[1], *guid = argv[2], *resources = argv[3];
    double stop = atof(argv[4]), h = atof(argv[5]);
    const char *results = argv[6];
    int repeats = 0, k = 7;
    fmi2ValueReference vin[MAX_VR], vout[MAX_VR], vpar[MAX_VR];
    double par[MAX_VR];
    char ptype[MAX_VR];
    size_t nin = 0, nout = 0, npar = 0;
    if (strcmp(argv[k], "--") != 0)
        repeats = atoi(argv[k++]);
    for (; k < argc && strcmp(argv[k], "--") != 0 && nin < MAX_VR && npar < MAX_VR; k++) {
        const char *eq = strchr(argv[k], '=');
        if (eq && (argv[k][0] == 'r' || argv[k][0] == 'i')) { /* a parameter: rVR=VALUE, iVR=VALUE */
            ptype[npar] = argv[k][0];
            vpar[npar] = (fmi2ValueReference)strtoul(argv[k] + 1, NULL, 10);
            par[npar++] = atof(eq + 1);
        } else
            vin[nin++] = (fmi2ValueReference)strtoul(argv[k], NULL, 10);
    }
    for (k++; k < argc && nout < MAX_VR; k++)
        vout[nout++] = (fmi2ValueReference)strtoul(argv[k], NULL, 10);

    printf("libpython_mapped_before %d\n", libpython_mapped());
    void *lib = open_library(path);
    if (!lib) {
        fprintf(stderr, "host: cannot load %s\n", path);
        return 2;
    }
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                 fmi2Boolean, fmi2Boolean) = symbol(lib, "fmi2Instantiate");
    void (*freeInstance)(fmi2Component) = symbol(lib, "fmi2FreeInstance");
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) =
        symbol(lib, "fmi2SetupExperiment");
    fmi2Status (*enterInit)(fmi2Component) = symbol(lib, "fmi2EnterInitializationMode");
    fmi2Status (*exitInit)(fmi2Component) = symbol(lib, "fmi2ExitInitializationMode");
    fmi2Status (*terminate)(fmi2Component) = symbol(lib, "fmi2Terminate");
    fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]) = symbol(lib, "fmi2GetReal");
    fmi2Status (*setReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]) =
        symbol(lib, "fmi2SetReal");
    fmi2Status (*setInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]) =
        symbol(lib, "fmi2SetInteger");
    fmi2Status (*doStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) = symbol(lib, "fmi2DoStep");
    fmi2Status (*getState)(fmi2Component, fmi2FMUstate *) = symbol(lib, "fmi2GetFMUstate");
    fmi2Status (*setState)(fmi2Component, fmi2FMUstate) = symbol(lib, "fmi2SetFMUstate");
    fmi2Status (*freeState)(fmi2Component, fmi2FMUstate *) = symbol(lib, "fmi2FreeFMUstate");
    if (!instantiate || !freeInstance || !setup || !enterInit || !exitInit || !terminate || !getReal || !setReal ||
        !setInteger || !doStep || !getState || !setState || !freeState) {
        fprintf(stderr, "host: a required fmi2 function is not exported\n");
        return 2;
    }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    double t0 = now();
    fmi2Component c = instantiate("vehicle", fmi2CoSimulation, guid, resources, &cb, 0, 1);
    if (!c) {
        fprintf(stderr, "host: fmi2Instantiate returned NULL\n");
        return 2;
    }
    for (size_t i = 0; i < npar; i++) {
        if (ptype[i] == 'i') {
            fmi2Integer v = (fmi2Integer)par[i];
            CALL(setInteger(c, &vpar[i], 1, &v), "fmi2SetInteger");
        } else
            CALL(setReal(c, &vpar[i], 1, &par[i]), "fmi2SetReal");
    }
    CALL(setup(c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment");
    CALL(enterInit(c), "fmi2EnterInitializationMode");
    CALL(exitInit(c), "fmi2ExitInitializationMode");
    printf("time_initialise %.9f\n", now() - t0);

    FILE *out = fopen(results, "w");
    if (!out) {
        perror(results);
        return 1;
    }
    double vals[MAX_VR], peak[MAX_VR];
    long n_steps = (long)(stop / h + 0.5);
    t0 = now();
    for (long n = 0; n <= n_steps; n++) {
        CALL(getReal(c, vout, nout, vals), "fmi2GetReal");
        fprintf(out, "%.17g", n * h);
        for (size_t i = 0; i < nout; i++) {
            fprintf(out, " %.17g", vals[i]);
            if (n == 0 || vals[i] > peak[i])
                peak[i] = vals[i];
        }
        fputc('\n', out);
        if (n < n_steps)
            CALL(doStep(c, n * h, h, 1), "fmi2DoStep");
    }
    fclose(out);
    printf("steps %ld\ntime_loop %.6f\n", n_steps, now() - t0);
    for (size_t i = 0; i < nout; i++)
        printf("peak_%u %.17g\n", vout[i], peak[i]);

    if (repeats > 0) {
        /* one communication step, again and again from the same state: set inputs, step, get outputs */
        fmi2FMUstate s = NULL;
        double tin[MAX_VR] = {0.0}, *times = calloc((size_t)repeats, sizeof(double));
        double t_now = n_steps * h;
        CALL(getState(c, &s), "fmi2GetFMUstate");
        for (int r = 0; r < repeats; r++) {
            CALL(setState(c, s), "fmi2SetFMUstate");
            CALL(setReal(c, vin, nin, tin), "fmi2SetReal");
            double a = now();
            CALL(doStep(c, t_now, h, 1), "fmi2DoStep");
            times[r] = now() - a;
        }
        qsort(times, (size_t)repeats, sizeof(double), cmp);
        printf("step_us %.4f\n", 1e6 * times[repeats / 2]);
        for (int r = 0; r < repeats; r++) {
            CALL(setState(c, s), "fmi2SetFMUstate");
            double a = now();
            CALL(setReal(c, vin, nin, tin), "fmi2SetReal");
            CALL(doStep(c, t_now, h, 1), "fmi2DoStep");
            CALL(getReal(c, vout, nout, vals), "fmi2GetReal");
            times[r] = now() - a;
        }
        qsort(times, (size_t)repeats, sizeof(double), cmp);
        printf("exchange_us %.4f\n", 1e6 * times[repeats / 2]);
        CALL(freeState(c, &s), "fmi2FreeFMUstate");
        free(times);
    }
    CALL(terminate(c), "fmi2Terminate");
    freeInstance(c);
    printf("libpython_mapped %d\n", libpython_mapped());
    fflush(stdout);
    return 0;
}
