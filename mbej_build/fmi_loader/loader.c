/*
 * FMI 2.0 loader for a pythonfmu FMU on Linux: lets any FMI host load the FMU, with or
 * without a Python interpreter in its process.
 *
 * pythonfmu's library (libpythonfmu-export.so) calls the Python C API but does not link
 * libpython: in a Python host (fmpy, libcosimpy) the interpreter's symbols are already in
 * the process, in a C host (the FMI compliance checker, OMSimulator, Simulink, Dymola)
 * dlopen fails with "undefined symbol: _Py_NoneStruct".  mbej_build compiles this file
 * into binaries/linux64/<modelIdentifier>.so and ships pythonfmu's library beside it as
 * binaries/linux64/libpythonfmu-export.so.  At the first fmi2Instantiate this loader
 *
 *   1. looks for a Python interpreter in the process (dlsym(RTLD_DEFAULT, "Py_IsInitialized"));
 *      if there is one (a Python host, or another FMU loaded it) it is used, never a second one;
 *   2. otherwise loads libpython with RTLD_GLOBAL: the path in the environment variable
 *      MBEJ_LIBPYTHON if set, else the one found when the FMU was built, else that library's
 *      soname through the dynamic linker's search path.  With the build's library it also
 *      names the build's Python executable to the interpreter (Py_SetProgramName, where the
 *      Python version still has it), so that the embedded interpreter finds the same standard
 *      library and site-packages (a venv's too) as the Python that built the FMU;
 *   3. loads pythonfmu's library (RTLD_NOW | RTLD_LOCAL) and forwards every fmi2 function to it.
 *
 * Error statuses from Python.  pythonfmu's fmi2SetReal & co. return fmi2OK whenever the Python
 * method returns (its C++ side is void; a Python exception becomes fmi2Fatal and damages the
 * interpreter).  So the loader exports mbej_fmi2_report_status(status): the FMU's Python code
 * calls it (ctypes) inside an fmi2 call to make that call return at least `status`, e.g.
 * fmi2Error for a fixed parameter set after initialisation.  The reported status is per thread,
 * reset before each forwarded call and read after it (mbej_common/fmi_slave.py).
 *
 * If any of this fails, the reason goes to stderr and, if the host gave one, through the
 * fmi2 logger callback (status fmi2Error, category logStatusError), and fmi2Instantiate
 * returns NULL.  Nothing is ever unloaded: an interpreter with numpy cannot be finalised and
 * initialised again, and pythonfmu's library finalises it itself at process exit.
 *
 * Configuration (a header made by mbej_build, given with -include):
 *   MBEJ_DEFAULT_LIBPYTHON    path of the build's shared libpython ("" if it has none)
 *   MBEJ_DEFAULT_LIBPYTHON_SONAME   its soname, e.g. "libpython3.11.so.1.0" ("" if none)
 *   MBEJ_DEFAULT_PYTHON       the build's Python executable (sys.executable)
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

#ifndef MBEJ_DEFAULT_LIBPYTHON
#define MBEJ_DEFAULT_LIBPYTHON ""
#endif
#ifndef MBEJ_DEFAULT_LIBPYTHON_SONAME
#define MBEJ_DEFAULT_LIBPYTHON_SONAME ""
#endif
#ifndef MBEJ_DEFAULT_PYTHON
#define MBEJ_DEFAULT_PYTHON ""
#endif
#define LIBPYTHON_ENV "MBEJ_LIBPYTHON"
#define REAL_LIBRARY "libpythonfmu-export.so"

#define EXPORT __attribute__((visibility("default")))

/* ---- FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h), so no header is needed ---- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef const fmi2ValueReference *VRs;

/* Every function pythonfmu's library exports that returns an fmi2Status and takes the
 * component first: X(name, parameters, arguments).  fmi2GetTypesPlatform, fmi2GetVersion,
 * fmi2Instantiate and fmi2FreeInstance are written out below. */
#define FORWARDED(X) \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat)) \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start, \
                            fmi2Boolean stopDefined, fmi2Real stop), (c, tolDefined, tol, start, stopDefined, stop)) \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c)) \
    X(fmi2ExitInitializationMode, (fmi2Component c), (c)) \
    X(fmi2Terminate, (fmi2Component c), (c)) \
    X(fmi2Reset, (fmi2Component c), (c)) \
    X(fmi2GetReal, (fmi2Component c, VRs vr, size_t n, fmi2Real v[]), (c, vr, n, v)) \
    X(fmi2GetInteger, (fmi2Component c, VRs vr, size_t n, fmi2Integer v[]), (c, vr, n, v)) \
    X(fmi2GetBoolean, (fmi2Component c, VRs vr, size_t n, fmi2Boolean v[]), (c, vr, n, v)) \
    X(fmi2GetString, (fmi2Component c, VRs vr, size_t n, fmi2String v[]), (c, vr, n, v)) \
    X(fmi2SetReal, (fmi2Component c, VRs vr, size_t n, const fmi2Real v[]), (c, vr, n, v)) \
    X(fmi2SetInteger, (fmi2Component c, VRs vr, size_t n, const fmi2Integer v[]), (c, vr, n, v)) \
    X(fmi2SetBoolean, (fmi2Component c, VRs vr, size_t n, const fmi2Boolean v[]), (c, vr, n, v)) \
    X(fmi2SetString, (fmi2Component c, VRs vr, size_t n, const fmi2String v[]), (c, vr, n, v)) \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s)) \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s)) \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s)) \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size), (c, s, size)) \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size), (c, s, b, size)) \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s), (c, b, size, s)) \
    X(fmi2GetDirectionalDerivative, (fmi2Component c, VRs unknown, size_t nu, VRs known, size_t nk, \
                                     const fmi2Real dvKnown[], fmi2Real dvUnknown[]), \
      (c, unknown, nu, known, nk, dvKnown, dvUnknown)) \
    X(fmi2SetRealInputDerivatives, (fmi2Component c, VRs vr, size_t n, const fmi2Integer order[], \
                                    const fmi2Real v[]), (c, vr, n, order, v)) \
    X(fmi2GetRealOutputDerivatives, (fmi2Component c, VRs vr, size_t n, const fmi2Integer order[], \
                                     fmi2Real v[]), (c, vr, n, order, v)) \
    X(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior), (c, t, h, noSetPrior)) \
    X(fmi2CancelStep, (fmi2Component c), (c)) \
    X(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v)) \
    X(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v)) \
    X(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v)) \
    X(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v)) \
    X(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))

/* pointers into pythonfmu's library, set once (under the lock) by load() */
static struct {
#define POINTER(name, params, args) fmi2Status (*name) params;
    FORWARDED(POINTER)
#undef POINTER
    fmi2Component (*fmi2Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*fmi2FreeInstance)(fmi2Component);
} real;

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static int loaded = 0;

/* The worst status the FMU's Python code reported during the current fmi2 call of this thread,
 * kept as a thread-specific value (a pthread key: no dynamic TLS block in this dlopen-ed library). */
static pthread_key_t status_key;
static pthread_once_t status_once = PTHREAD_ONCE_INIT;

static void make_status_key(void) { pthread_key_create(&status_key, NULL); }

static int reported(void)
{
    pthread_once(&status_once, make_status_key);
    return (int)(intptr_t)pthread_getspecific(status_key);
}

static void set_reported(int status)
{
    pthread_once(&status_once, make_status_key);
    pthread_setspecific(status_key, (void *)(intptr_t)status);
}

EXPORT void mbej_fmi2_report_status(int status)
{
    if (status > reported())
        set_reported(status);
}

/* An error: on stderr and through the host's logger (with '%' doubled: FMI says the message
 * is a printf format). */
static void report(const fmi2CallbackFunctions *cb, fmi2String instance, const char *fmt, ...)
{
    char msg[4096], esc[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    fprintf(stderr, "%s: %s\n", instance ? instance : "fmi2Instantiate", msg);
    fflush(stderr);
    if (cb && cb->logger) {
        size_t j = 0;
        for (const char *p = msg; *p && j + 2 < sizeof esc; p++) {
            if (*p == '%') esc[j++] = '%';
            esc[j++] = *p;
        }
        esc[j] = '\0';
        cb->logger(cb->componentEnvironment, instance, fmi2Error, "logStatusError", esc);
    }
}

static int file_exists(const char *path)
{
    struct stat st;
    return path[0] != '\0' && stat(path, &st) == 0;
}

/* With the build's libpython, make the interpreter behave like the build's Python executable. */
static void name_program(void *libpython)
{
    typedef wchar_t *(*DecodeLocale)(const char *, size_t *);
    typedef void (*SetProgramName)(const wchar_t *);
    static wchar_t *name = NULL;  /* must outlive the interpreter */
    DecodeLocale decode = (DecodeLocale)dlsym(libpython, "Py_DecodeLocale");
    SetProgramName set = (SetProgramName)dlsym(libpython, "Py_SetProgramName");
    if (!decode || !set || !file_exists(MBEJ_DEFAULT_PYTHON) || name)
        return;
    name = decode(MBEJ_DEFAULT_PYTHON, NULL);
    if (name)
        set(name);
}

/* libpython in the process: 1 on success; else the reason reported, 0. */
static int ensure_python(const fmi2CallbackFunctions *cb, fmi2String instance)
{
    const char *env = getenv(LIBPYTHON_ENV);
    const char *tried[2];
    char errors[2][1024];
    int n = 0;
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized"))
        return 1;  /* a Python host, or another FMU loaded it: never load a second one */
    if (env && env[0]) {
        tried[n++] = env;
    } else {
        if (MBEJ_DEFAULT_LIBPYTHON[0])
            tried[n++] = MBEJ_DEFAULT_LIBPYTHON;
        if (MBEJ_DEFAULT_LIBPYTHON_SONAME[0])
            tried[n++] = MBEJ_DEFAULT_LIBPYTHON_SONAME;
    }
    for (int k = 0; k < n; k++) {
        void *h = dlopen(tried[k], RTLD_NOW | RTLD_GLOBAL);
        if (h) {
            if (!(env && env[0]))
                name_program(h);
            return 1;
        }
        const char *e = dlerror();
        snprintf(errors[k], sizeof errors[k], "%s", e ? e : tried[k]);
    }
    if (n == 0) {
        report(cb, instance, "this FMU runs its model in Python and the process has no Python interpreter; "
               "the Python that built the FMU has no shared libpython (it was built without --enable-shared): "
               "set the environment variable %s to the path of a shared libpython3.X.so, or load the FMU "
               "from a Python host (fmpy, libcosimpy)", LIBPYTHON_ENV);
    } else {
        char list[2200];
        int len = 0;
        for (int k = 0; k < n && len < (int)sizeof list; k++)
            len += snprintf(list + len, sizeof list - len, "%s%s", k ? "; " : "", errors[k]);
        report(cb, instance, "this FMU runs its model in Python and the process has no Python interpreter, "
               "and no shared libpython could be loaded (%s%s): set the environment variable %s to the path "
               "of a shared libpython3.X.so (its interpreter must then find its standard library and numpy "
               "and scipy: PYTHONHOME, PYTHONPATH)", env && env[0] ? "from " LIBPYTHON_ENV ": " : "", list, LIBPYTHON_ENV);
    }
    return 0;
}

static void locate_self(void) {}

/* Python, then pythonfmu's library: 1 on success, else the reason reported and 0. */
static void guard_exit(void *h); /* below */

static int load(const fmi2CallbackFunctions *cb, fmi2String instance)
{
    int ok = 0;
    pthread_mutex_lock(&lock);
    if (loaded) {
        pthread_mutex_unlock(&lock);
        return 1;
    }
    if (!ensure_python(cb, instance))
        goto done;

    Dl_info self;
    char path[4096];
    if (!dladdr((void *)&locate_self, &self) || !self.dli_fname) {
        report(cb, instance, "cannot find the FMU's binaries folder (dladdr failed)");
        goto done;
    }
    const char *slash = strrchr(self.dli_fname, '/');
    int dir_len = slash ? (int)(slash - self.dli_fname) : 1;
    snprintf(path, sizeof path, "%.*s/%s", dir_len, slash ? self.dli_fname : ".", REAL_LIBRARY);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char *e = dlerror();
        report(cb, instance, "cannot load pythonfmu's library %s: %s", path, e ? e : "unknown error");
        goto done;
    }
#define RESOLVE(name, params, args) *(void **)(&real.name) = dlsym(h, #name);
    FORWARDED(RESOLVE)
    RESOLVE(fmi2Instantiate, , )
    RESOLVE(fmi2FreeInstance, , )
#undef RESOLVE
    if (!real.fmi2Instantiate || !real.fmi2FreeInstance) {
        report(cb, instance, "%s does not export fmi2Instantiate/fmi2FreeInstance", path);
        goto done;
    }
    guard_exit(h);
    loaded = ok = 1;
done:
    pthread_mutex_unlock(&lock);
    return ok;
}

/* pythonfmu 0.7's library corrupts the heap at process exit (PythonFMU issue #229; measured
 * here with valgrind: "Invalid read of size 4 at finalizePythonInterpreter ... _dl_fini ...
 * 8 bytes inside a block of size 128 free'd", and ~1 run in 50 aborting with "corrupted
 * double-linked list").  Its static std::shared_ptr<PyState> is destroyed by the exit handlers,
 * then its destructor function finalizePythonInterpreter() resets that destroyed pointer in
 * _dl_fini and decrements the freed control block: in a free-list chunk that word is a list
 * pointer.  The cure is to call finalizePythonInterpreter() once *before* the static destructor
 * runs: the pointer is then released properly (the PyState's thread joined; in a C host, where
 * pythonfmu owns the interpreter, Py_Finalize as it would have run anyway) and both exit-time
 * destructors find it empty.  exit() runs handlers last-registered first, and this one is
 * registered after pythonfmu's library was loaded (its static constructors registered the
 * destructor then), so it runs first.  This loader is made non-unloadable (RTLD_NODELETE) so
 * the handler runs at exit, not when a host dlclose-s the FMU (fmpy does, after every
 * freeInstance) while it may still load the FMU again: nothing is unloaded, as before. */
static void (*real_finalize)(void);

static void release_python_state(void)
{
    void (*f)(void) = real_finalize;
    real_finalize = NULL;
    if (f)
        f();
}

static void guard_exit(void *h)
{
    Dl_info self;
    *(void **)(&real_finalize) = dlsym(h, "finalizePythonInterpreter");
    if (!real_finalize)
        return; /* another pythonfmu: nothing to guard */
    if (dladdr((void *)&guard_exit, &self) && self.dli_fname)
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
    atexit(release_python_state);
}

static fmi2Status missing(const char *name)
{
    fprintf(stderr, "%s: not available (the FMU was not instantiated, or pythonfmu does not provide it)\n", name);
    return fmi2Error;
}

/* ---- the exported FMI 2.0 functions ---- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }

EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!load(functions, instanceName))
        return NULL;
    return real.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible,
                                loggingOn);
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (real.fmi2FreeInstance)
        real.fmi2FreeInstance(c);
}

#define FORWARD(name, params, args) \
    EXPORT fmi2Status name params \
    { \
        if (!real.name) \
            return missing(#name); \
        set_reported(fmi2OK); \
        fmi2Status status = real.name args; \
        int worst = reported(); \
        return (int)status < worst ? (fmi2Status)worst : status; \
    }
FORWARDED(FORWARD)
#undef FORWARD
