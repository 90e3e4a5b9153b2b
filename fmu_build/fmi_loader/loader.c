/*
 * FMI 2.0 loader for a pythonfmu FMU on Linux: lets any FMI host load the FMU, with or
 * without a Python interpreter in its process.
 *
 * pythonfmu's library (libpythonfmu-export.so) calls the Python C API but does not link
 * libpython: in a Python host (fmpy, libcosimpy) the interpreter's symbols are already in
 * the process, in a C host (the FMI compliance checker, OMSimulator, ecos, Simulink, Dymola)
 * dlopen fails with "undefined symbol: _Py_NoneStruct".  fmu_build compiles this file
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
 * What the loader adds to pythonfmu's library:
 *
 *   - Its own instances.  fmi2Instantiate returns a record of the loader's (pythonfmu's component
 *     and the host's callbacks); every other fmi2 function checks it first: a NULL instance, or a
 *     pointer that is not a live instance of this FMU, returns fmi2Error with a message on stderr
 *     instead of crashing inside pythonfmu (ecos calls fmi2SetupExperiment on the NULL that a
 *     failed fmi2Instantiate returned); fmi2FreeInstance(NULL) does nothing.
 *   - Checks at fmi2Instantiate, each failure a NULL with the reason on stderr and through the
 *     host's logger: the arguments (an instance name, a resource location, co-simulation); the
 *     GUID (it must be the one of this FMU's modelDescription.xml, which fmu_build records in
 *     resources/fmu_loader.txt: a wrong GUID means the host read another FMU's model
 *     description); and that every Python module the FMU needs (listed in the same file: numpy,
 *     scipy) imports in the interpreter the FMU runs in, else the message names the module, that
 *     Python, and how to point the FMU at another (MBEJ_LIBPYTHON, PYTHONPATH).
 *   - A category on every log message.  pythonfmu logs its own failures (an exception in
 *     fmi2Instantiate) with category NULL, on which OMSimulator's logger aborts; the loader gives
 *     pythonfmu a logger of its own that passes each message on with the category its status
 *     calls for (logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal; logAll for
 *     fmi2OK and fmi2Pending) and with '%' doubled (pythonfmu passes its text as the printf format).
 *   - One Python thread state per host thread.  In a thread that has none (every thread of a C
 *     host; a C++ master's worker threads in a Python host) pythonfmu's PyGILState_Ensure and
 *     PyGILState_Release make and destroy a thread state in every call: ~10 us each (fmi2GetReal
 *     of 20 values 12.2 us instead of 2.5 us from a Python thread).  The loader gives such a
 *     thread one thread state at its first call and keeps it, the GIL released
 *     (PyGILState_Ensure + PyEval_SaveThread); pythonfmu's Ensure/Release then only take and give
 *     back the GIL.  When the thread ends, the state is deleted if a loader (this FMU's, or another
 *     of ours in the process: $LOADER_STARTED_PYTHON) loaded libpython (a C host) and the
 *     interpreter is neither finalising nor gone; in a Python host it is left to
 *     the interpreter's finalisation (deleting it needs the GIL, which a host thread joining the
 *     worker may hold).
 *
 * Error statuses from Python.  pythonfmu's fmi2SetReal & co. return fmi2OK whenever the Python
 * method returns (its C++ side is void; a Python exception becomes fmi2Fatal and damages the
 * interpreter).  So the loader exports fmu_fmi2_report_status(status): the FMU's Python code
 * calls it (ctypes) inside an fmi2 call to make that call return at least `status`, e.g.
 * fmi2Error for a fixed parameter set after initialisation.  The reported status is per thread,
 * reset before each forwarded call and read after it (cosim_common/fmi_slave.py).
 *
 * Nothing is ever unloaded: an interpreter with numpy cannot be finalised and initialised again,
 * and pythonfmu's library finalises it itself at process exit.
 *
 * Configuration (a header made by fmu_build, given with -include):
 *   LOADER_DEFAULT_LIBPYTHON    path of the build's shared libpython ("" if it has none)
 *   LOADER_DEFAULT_LIBPYTHON_SONAME   its soname, e.g. "libpython3.11.so.1.0" ("" if none)
 *   LOADER_DEFAULT_PYTHON       the build's Python executable (sys.executable)
 * and, per FMU, resources/fmu_loader.txt (written by fmu_build.loader_build.write_record): lines
 * "model <name>", "guid <GUID>", "module <name>" (one per module the FMU imports from the host).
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
#include <limits.h>
#include <sys/stat.h>
#include <unistd.h>
#include <wchar.h>

#ifndef LOADER_DEFAULT_LIBPYTHON
#define LOADER_DEFAULT_LIBPYTHON ""
#endif
#ifndef LOADER_DEFAULT_LIBPYTHON_SONAME
#define LOADER_DEFAULT_LIBPYTHON_SONAME ""
#endif
#ifndef LOADER_DEFAULT_PYTHON
#define LOADER_DEFAULT_PYTHON ""
#endif
#define LIBPYTHON_ENV "MBEJ_LIBPYTHON"
#define STARTED_ENV "LOADER_STARTED_PYTHON"  /* "<pid>:<how>": a loader of this process loaded libpython */
#define REAL_LIBRARY "libpythonfmu-export.so"
#define RECORD_FILE "fmu_loader.txt"     /* in the FMU's resources/ (fmu_build/loader_build.py) */
#define MAX_MODULES 16
#define INSTANCE_MAGIC 0x4d42454aU        /* "MBEJ": a live instance of this loader */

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

/* One instance: pythonfmu's component, the host's callbacks, and the callbacks pythonfmu gets
 * (the loader's logger, with this record as its environment).  pythonfmu keeps the pointer to
 * `to_real`, so the record lives until fmi2FreeInstance. */
typedef struct {
    unsigned magic;
    fmi2Component real;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions to_real;
    int instantiating;          /* inside pythonfmu's fmi2Instantiate: its errors go to stderr too, */
    int host_hears;             /* unless the host's logger hears them (a logger, loggingOn) */
} Instance;

/* ---- the Python C API, looked up once the process has an interpreter ---- */
typedef void PyObj;
static struct {
    int (*IsInitialized)(void);
    int (*IsFinalizing)(void);                 /* _Py_IsFinalizing / Py_IsFinalizing; may be NULL */
    void *(*GetThisThreadState)(void);
    int (*Ensure)(void);                       /* PyGILState_STATE is an int-sized enum */
    void (*Release)(int);
    void *(*SaveThread)(void);
    void (*RestoreThread)(void *);
    void (*ThreadStateClear)(void *);
    void (*DeleteCurrent)(void);
    PyObj *(*ImportModule)(const char *);
    void (*ErrFetch)(PyObj **, PyObj **, PyObj **);
    void (*ErrNormalize)(PyObj **, PyObj **, PyObj **);
    void (*ErrClear)(void);
    PyObj *(*ObjectStr)(PyObj *);
    PyObj *(*GetAttrString)(PyObj *, const char *);
    const char *(*AsUTF8)(PyObj *);
    PyObj *(*SysGetObject)(const char *);
    void (*DecRef)(PyObj *);
} py;
static char libpython_file[4096];   /* the library (or executable) the interpreter lives in */
static char libpython_origin[256];  /* how a loader found it ("" = the process had Python: a Python host) */
static volatile int python_gone = 0; /* set before the interpreter is finalised at exit */

/* ---- what fmu_build recorded for this FMU (resources/fmu_loader.txt) ---- */
static struct {
    char path[4200];
    char model[256];
    char guid[256];
    int n_modules;
    char modules[MAX_MODULES][256];
} record;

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

EXPORT void fmu_fmi2_report_status(int status)
{
    if (status > reported())
        set_reported(status);
}

/* ---- logging ---- */
static const char *category_of(fmi2Status status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";   /* fmi2OK, fmi2Pending: the categories this FMU declares */
    }
}

/* Pass `text` to a host logger as the message, its '%' doubled (FMI: the message is a format). */
static void log_text(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, fmi2String instance,
                     fmi2Status status, fmi2String category, const char *text)
{
    if (!strchr(text, '%')) {
        logger(env, instance, status, category, text);
        return;
    }
    size_t n = strlen(text);
    char *esc = malloc(2 * n + 1);
    if (!esc) {
        logger(env, instance, status, category, "(a log message was lost: out of memory)");
        return;
    }
    size_t j = 0;
    for (const char *p = text; *p; p++) {
        if (*p == '%')
            esc[j++] = '%';
        esc[j++] = *p;
    }
    esc[j] = '\0';
    logger(env, instance, status, category, esc);
    free(esc);
}

/* An error of the loader's: on stderr and through the host's logger (fmi2Error, logStatusError). */
static void report(const fmi2CallbackFunctions *cb, fmi2String instance, const char *fmt, ...)
{
    char msg[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    fprintf(stderr, "%s: %s\n", instance ? instance : "fmi2Instantiate", msg);
    fflush(stderr);
    if (cb && cb->logger)
        log_text(cb->logger, cb->componentEnvironment, instance, fmi2Error, "logStatusError", msg);
}

/* The logger pythonfmu gets: the host's, with a category on every message. */
static void relay_log(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                      fmi2String message, ...)
{
    Instance *in = env;
    const char *text = message ? message : "";
    if (in && in->instantiating && !in->host_hears && status >= fmi2Error) {  /* why fmi2Instantiate fails */
        fprintf(stderr, "%s: %s\n", instance ? instance : "?", text);
        fflush(stderr);
    }
    if (!in || !in->host.logger)
        return;
    log_text(in->host.logger, in->host.componentEnvironment, instance, status,
             category && category[0] ? category : category_of(status), text);
}

/* ---- finding Python ---- */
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
    if (!decode || !set || !file_exists(LOADER_DEFAULT_PYTHON) || name)
        return;
    name = decode(LOADER_DEFAULT_PYTHON, NULL);
    if (name)
        set(name);
}

/* The interpreter the loader starts serves the FMUs alone (the host has no Python): its BLAS
 * libraries start with one thread unless the environment says otherwise (OpenBLAS reads
 * OPENBLAS_NUM_THREADS, GOTO_NUM_THREADS, OMP_NUM_THREADS when numpy loads it).  The FMUs limit
 * BLAS to one thread inside their calls anyway (cosim_common/blas_threads.py); with more threads
 * configured they would set and restore the count around every call, and OpenBLAS's idle server
 * threads would spin on the host's cores between calls. */
static void one_blas_thread(void)
{
    if (!getenv("OPENBLAS_NUM_THREADS") && !getenv("GOTO_NUM_THREADS") && !getenv("OMP_NUM_THREADS"))
        setenv("OPENBLAS_NUM_THREADS", "1", 0);
}

/* libpython in the process: 1 on success; else the reason reported, 0. */
static int ensure_python(const fmi2CallbackFunctions *cb, fmi2String instance)
{
    const char *env = getenv(LIBPYTHON_ENV);
    const char *tried[2];
    char errors[2][1024];
    int n = 0;
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {  /* a Python host, or another FMU loaded it: never a second one */
        /* another FMU's loader (ours) in this process of a C host: then it is a C host for this one too */
        const char *mark = getenv(STARTED_ENV);
        char pid[32];
        snprintf(pid, sizeof pid, "%ld:", (long)getpid());
        if (mark && strncmp(mark, pid, strlen(pid)) == 0)
            snprintf(libpython_origin, sizeof libpython_origin, "%s (another FMU's loader)", mark + strlen(pid));
        return 1;
    }
    if (env && env[0]) {
        tried[n++] = env;
    } else {
        if (LOADER_DEFAULT_LIBPYTHON[0])
            tried[n++] = LOADER_DEFAULT_LIBPYTHON;
        if (LOADER_DEFAULT_LIBPYTHON_SONAME[0])
            tried[n++] = LOADER_DEFAULT_LIBPYTHON_SONAME;
    }
    for (int k = 0; k < n; k++) {
        void *h = dlopen(tried[k], RTLD_NOW | RTLD_GLOBAL);
        if (h) {
            one_blas_thread();
            if (env && env[0]) {
                snprintf(libpython_origin, sizeof libpython_origin, "loaded by this FMU from %s", LIBPYTHON_ENV);
            } else {
                snprintf(libpython_origin, sizeof libpython_origin, "loaded by this FMU: the Python that built it");
                name_program(h);
            }
            char mark[320];  /* for the other FMUs' loaders of this process (their globals are their own) */
            snprintf(mark, sizeof mark, "%ld:%s", (long)getpid(), libpython_origin);
            setenv(STARTED_ENV, mark, 1);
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

/* The Python C API functions the loader calls itself: 1, or the missing one reported and 0. */
static int resolve_python(const fmi2CallbackFunctions *cb, fmi2String instance)
{
    static const struct { const char *name; size_t offset; } need[] = {
#define NEED(field, symbol) {symbol, offsetof(__typeof__(py), field)}
        NEED(IsInitialized, "Py_IsInitialized"), NEED(GetThisThreadState, "PyGILState_GetThisThreadState"),
        NEED(Ensure, "PyGILState_Ensure"), NEED(Release, "PyGILState_Release"),
        NEED(SaveThread, "PyEval_SaveThread"), NEED(RestoreThread, "PyEval_RestoreThread"),
        NEED(ThreadStateClear, "PyThreadState_Clear"), NEED(DeleteCurrent, "PyThreadState_DeleteCurrent"),
        NEED(ImportModule, "PyImport_ImportModule"), NEED(ErrFetch, "PyErr_Fetch"),
        NEED(ErrNormalize, "PyErr_NormalizeException"), NEED(ErrClear, "PyErr_Clear"),
        NEED(ObjectStr, "PyObject_Str"), NEED(GetAttrString, "PyObject_GetAttrString"),
        NEED(AsUTF8, "PyUnicode_AsUTF8"), NEED(SysGetObject, "PySys_GetObject"), NEED(DecRef, "Py_DecRef"),
#undef NEED
    };
    for (size_t k = 0; k < sizeof need / sizeof need[0]; k++) {
        void *f = dlsym(RTLD_DEFAULT, need[k].name);
        if (!f) {
            report(cb, instance, "the Python in this process does not export %s (a Python 3 C API function "
                   "this FMU's loader calls)", need[k].name);
            return 0;
        }
        *(void **)((char *)&py + need[k].offset) = f;
    }
    *(void **)(&py.IsFinalizing) = dlsym(RTLD_DEFAULT, "Py_IsFinalizing");
    if (!py.IsFinalizing)
        *(void **)(&py.IsFinalizing) = dlsym(RTLD_DEFAULT, "_Py_IsFinalizing");
    Dl_info info;
    if (dladdr((void *)py.IsInitialized, &info) && info.dli_fname)
        snprintf(libpython_file, sizeof libpython_file, "%s", info.dli_fname);
    return 1;
}

/* ---- one kept Python thread state per host thread ---- */
typedef struct { void *tstate; } Kept;
#define HOST_OWN ((void *)1)   /* the thread has a thread state of its own (a Python thread) */
static pthread_key_t kept_key;
static pthread_once_t kept_once = PTHREAD_ONCE_INIT;

static void drop_kept(void *value)
{
    if (value == HOST_OWN)
        return;
    Kept *k = value;
    /* delete it only where no other thread can hold the GIL for long: a C host (the loader loaded
     * libpython), the interpreter alive and not finalising; otherwise the interpreter's own
     * finalisation frees it (PyThreadState_DeleteCurrent needs no gilstate bookkeeping, which the
     * C library may have cleared for this exiting thread already) */
    if (libpython_origin[0] && !python_gone && py.IsInitialized() && !(py.IsFinalizing && py.IsFinalizing())) {
        py.RestoreThread(k->tstate);
        py.ThreadStateClear(k->tstate);
        py.DeleteCurrent();
    }
    free(k);
}

static void make_kept_key(void) { pthread_key_create(&kept_key, drop_kept); }

/* Give the calling thread a Python thread state it keeps (see the top of the file); cheap after
 * the first call of a thread (one pthread_getspecific). */
static void keep_thread_state(void)
{
    if (!py.IsInitialized)
        return;
    pthread_once(&kept_once, make_kept_key);
    if (pthread_getspecific(kept_key))
        return;
    if (python_gone || !py.IsInitialized())
        return;
    if (py.GetThisThreadState()) {
        pthread_setspecific(kept_key, HOST_OWN);
        return;
    }
    Kept *k = malloc(sizeof *k);
    if (!k)
        return;   /* pythonfmu makes one per call, as without the loader */
    py.Ensure();
    k->tstate = py.SaveThread();
    pthread_setspecific(kept_key, k);
}

/* ---- the record of the build (resources/fmu_loader.txt) ---- */
static void locate_self(void) {}

/* The folder of this library (binaries/linux64), into `dir`: 1, or 0. */
static int own_folder(char *dir, size_t size)
{
    Dl_info self;
    if (!dladdr((void *)&locate_self, &self) || !self.dli_fname)
        return 0;
    const char *slash = strrchr(self.dli_fname, '/');
    if (slash)
        snprintf(dir, size, "%.*s", (int)(slash - self.dli_fname), self.dli_fname);
    else
        snprintf(dir, size, ".");
    return 1;
}

static int read_record(const fmi2CallbackFunctions *cb, fmi2String instance, const char *binaries)
{
    char line[512], key[32], value[256], resolved[PATH_MAX];
    snprintf(record.path, sizeof record.path, "%s/../../resources/%s", binaries, RECORD_FILE);
    if (realpath(record.path, resolved))
        snprintf(record.path, sizeof record.path, "%s", resolved);
    FILE *f = fopen(record.path, "r");
    if (!f) {
        report(cb, instance, "this FMU's build record %s cannot be read: the archive is incomplete (unpack the "
               "whole .fmu) or was not made by fmu_build; rebuild it (mbej-cosim build --force)", record.path);
        return 0;
    }
    record.n_modules = 0;
    record.guid[0] = record.model[0] = '\0';
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '#' || sscanf(line, "%31s %255s", key, value) != 2)
            continue;
        if (!strcmp(key, "guid"))
            snprintf(record.guid, sizeof record.guid, "%s", value);
        else if (!strcmp(key, "model"))
            snprintf(record.model, sizeof record.model, "%s", value);
        else if (!strcmp(key, "module") && record.n_modules < MAX_MODULES)
            snprintf(record.modules[record.n_modules++], sizeof record.modules[0], "%s", value);
    }
    fclose(f);
    if (!record.guid[0]) {
        report(cb, instance, "this FMU's build record %s names no GUID: the archive was changed after the build; "
               "rebuild it (mbej-cosim build --force)", record.path);
        return 0;
    }
    return 1;
}

/* ---- loading: Python, the record, pythonfmu's library ---- */
static void guard_exit(void *h); /* below */

/* Python, the record, then pythonfmu's library: 1 on success, else the reason reported and 0. */
static int load(const fmi2CallbackFunctions *cb, fmi2String instance)
{
    int ok = 0;
    char dir[4096], path[4200];
    pthread_mutex_lock(&lock);
    if (loaded) {
        pthread_mutex_unlock(&lock);
        return 1;
    }
    if (!own_folder(dir, sizeof dir)) {
        report(cb, instance, "cannot find the FMU's binaries folder (dladdr failed)");
        goto done;
    }
    if (!read_record(cb, instance, dir) || !ensure_python(cb, instance) || !resolve_python(cb, instance))
        goto done;
    snprintf(path, sizeof path, "%s/%s", dir, REAL_LIBRARY);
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
 * freeInstance) while it may still load the FMU again (and so that the destructor of the kept
 * thread states stays mapped for the threads that end later): nothing is unloaded, as before. */
static void (*real_finalize)(void);

static void release_python_state(void)
{
    void (*f)(void) = real_finalize;
    real_finalize = NULL;
    python_gone = 1;   /* from here on no kept thread state is touched */
    if (f)
        f();
}

static void guard_exit(void *h)
{
    Dl_info self;
    if (dladdr((void *)&guard_exit, &self) && self.dli_fname)
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
    *(void **)(&real_finalize) = dlsym(h, "finalizePythonInterpreter");
    atexit(release_python_state);
}

static fmi2Status missing(const char *name)
{
    fprintf(stderr, "%s: not available (pythonfmu does not provide it)\n", name);
    return fmi2Error;
}

/* The instance behind `c`, or NULL (the reason on stderr: there is no instance to log through). */
static Instance *instance_of(fmi2Component c, const char *function)
{
    Instance *in = c;
    if (!in) {
        fprintf(stderr, "%s: called with a NULL instance (did fmi2Instantiate fail?): fmi2Error\n", function);
        return NULL;
    }
    if (in->magic != INSTANCE_MAGIC) {
        fprintf(stderr, "%s: %p is not a live instance of this FMU (freed, or another FMU's): fmi2Error\n",
                function, c);
        return NULL;
    }
    return in;
}

/* ---- the Python modules the FMU needs ---- */

/* UTF-8 text of a Python object's str() into `out` ("?" if it fails; the error cleared). */
static void str_of(PyObj *o, char *out, size_t size)
{
    snprintf(out, size, "?");
    if (!o)
        return;
    PyObj *s = py.ObjectStr(o);
    const char *u = s ? py.AsUTF8(s) : NULL;
    if (u)
        snprintf(out, size, "%s", u);
    else
        py.ErrClear();
    if (s)
        py.DecRef(s);
}

/* 1 if every recorded module imports; else the first that does not reported and 0. */
static int modules_import(const fmi2CallbackFunctions *cb, fmi2String instance)
{
    char error[1024] = "", exe[1024], version[256], prefix[1024], all[1024] = "", prose[1024] = "";
    const char *bad = NULL;
    int gil = py.Ensure();
    for (int k = 0; k < record.n_modules && !bad; k++) {
        PyObj *m = py.ImportModule(record.modules[k]);
        if (m) {
            py.DecRef(m);
            continue;
        }
        bad = record.modules[k];
        PyObj *type = NULL, *value = NULL, *tb = NULL;
        char name[128], text[880];
        py.ErrFetch(&type, &value, &tb);
        py.ErrNormalize(&type, &value, &tb);
        PyObj *type_name = type ? py.GetAttrString(type, "__name__") : NULL;
        if (!type_name)
            py.ErrClear();
        str_of(type_name, name, sizeof name);
        str_of(value, text, sizeof text);
        snprintf(error, sizeof error, "%s: %s", name, text);
        PyObj *refs[] = {type_name, type, value, tb};
        for (size_t j = 0; j < sizeof refs / sizeof refs[0]; j++)
            if (refs[j])
                py.DecRef(refs[j]);
    }
    if (bad) {
        str_of(py.SysGetObject("executable"), exe, sizeof exe);
        str_of(py.SysGetObject("version"), version, sizeof version);
        str_of(py.SysGetObject("prefix"), prefix, sizeof prefix);
    }
    py.Release(gil);
    if (!bad)
        return 1;
    version[strcspn(version, " \n")] = '\0';   /* "3.11.7 (main, ...) [GCC ...]" -> "3.11.7" */
    for (int k = 0, len = 0, plen = 0; k < record.n_modules && len < (int)sizeof all && plen < (int)sizeof prose;
         k++) {
        len += snprintf(all + len, sizeof all - len, "%s%s", k ? " " : "", record.modules[k]);
        plen += snprintf(prose + plen, sizeof prose - plen, "%s%s", !k ? "" : k + 1 < record.n_modules ? ", " : " and ",
                         record.modules[k]);
    }
    if (libpython_origin[0]) {
        report(cb, instance, "%s needs the Python module '%s', which does not import in the Python this FMU runs "
               "in: %s (Python %s; sys.executable %s; sys.prefix %s; libpython %s, %s).  The FMU needs %s in that "
               "Python, nothing else: install them there (%s -m pip install %s), or point the FMU at a Python "
               "that has them: set %s to that Python's shared libpython3.X.so and PYTHONPATH to the site-packages "
               "folder holding %s (PYTHONHOME to its prefix if it does not find its standard library)",
               record.model, bad, error, version, exe, prefix, libpython_file, libpython_origin, prose, exe, all,
               LIBPYTHON_ENV, prose);
    } else {
        report(cb, instance, "%s needs the Python module '%s', which does not import in the Python this FMU runs "
               "in, the host's own interpreter: %s (Python %s; sys.executable %s; sys.prefix %s; interpreter in %s).  The FMU "
               "needs %s in that Python, nothing else: install them there (%s -m pip install %s) or start the "
               "host with PYTHONPATH naming the site-packages folder that holds them (%s applies only to a host "
               "without Python)", record.model, bad, error, version, exe, prefix, libpython_file, prose, exe, all,
               LIBPYTHON_ENV);
    }
    return 0;
}

/* ---- the exported FMI 2.0 functions ---- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }

EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!instanceName) {
        report(functions, NULL, "instanceName is NULL: give the instance a name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        report(functions, instanceName, "fmuType = %d: this FMU is for co-simulation only (fmi2CoSimulation = %d)",
               (int)fmuType, (int)fmi2CoSimulation);
        return NULL;
    }
    if (!fmuResourceLocation) {
        report(functions, instanceName, "fmuResourceLocation is NULL: give the URI of the unpacked FMU's "
               "resources folder (file:///.../resources)");
        return NULL;
    }
    if (!load(functions, instanceName))
        return NULL;
    if (!fmuGUID || strcmp(fmuGUID, record.guid) != 0) {
        report(functions, instanceName, "fmuGUID %s%s%s is not the GUID of this FMU (%s %s, recorded in %s at its "
               "build): the host read the modelDescription.xml of another FMU, or of another build of this one; "
               "instantiate it with the GUID of the modelDescription.xml unpacked beside these binaries",
               fmuGUID ? "'" : "", fmuGUID ? fmuGUID : "NULL", fmuGUID ? "'" : "", record.model, record.guid,
               record.path);
        return NULL;
    }
    int checked = py.IsInitialized();   /* a C host's first instance: pythonfmu starts the interpreter */
    if (checked) {
        keep_thread_state();
        if (!modules_import(functions, instanceName))
            return NULL;
    }
    Instance *in = calloc(1, sizeof *in);
    if (!in) {
        report(functions, instanceName, "out of memory");
        return NULL;
    }
    in->magic = INSTANCE_MAGIC;
    if (functions)
        in->host = *functions;
    in->to_real.logger = relay_log;
    in->to_real.allocateMemory = functions && functions->allocateMemory ? functions->allocateMemory : calloc;
    in->to_real.freeMemory = functions && functions->freeMemory ? functions->freeMemory : free;
    in->to_real.componentEnvironment = in;
    in->instantiating = 1;
    in->host_hears = functions && functions->logger && loggingOn;
    in->real = real.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &in->to_real, visible,
                                    loggingOn);
    in->instantiating = 0;
    if (!checked) {
        keep_thread_state();
        if (!modules_import(functions, instanceName)) {
            if (in->real)
                real.fmi2FreeInstance(in->real);
            in->magic = 0;
            free(in);
            return NULL;
        }
    }
    if (!in->real) {
        report(functions, instanceName, "pythonfmu could not instantiate the FMU (%s)",
               loggingOn ? "its reason is the log message before this one"
                         : "its reason is on stderr above; with loggingOn = fmi2True it also goes to the logger");
        in->magic = 0;
        free(in);
        return NULL;
    }
    return in;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (!c)
        return;
    Instance *in = instance_of(c, "fmi2FreeInstance");
    if (!in)
        return;
    keep_thread_state();
    if (real.fmi2FreeInstance && in->real)
        real.fmi2FreeInstance(in->real);
    in->magic = 0;
    free(in);
}

/* The component parameter `c` is the loader's instance; the inner `c` handed to pythonfmu is its
 * own component (a shadowing declaration, so the argument lists stay those of FORWARDED). */
#define FORWARD(name, params, args) \
    EXPORT fmi2Status name params \
    { \
        Instance *inst_ = instance_of(c, #name); \
        if (!inst_) \
            return fmi2Error; \
        if (!real.name) \
            return missing(#name); \
        keep_thread_state(); \
        set_reported(fmi2OK); \
        fmi2Status status; \
        { \
            fmi2Component c = inst_->real; \
            status = real.name args; \
        } \
        int worst = reported(); \
        return (int)status < worst ? (fmi2Status)worst : status; \
    }
FORWARDED(FORWARD)
#undef FORWARD
