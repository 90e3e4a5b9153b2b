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

/* the parts (one translation unit: their statics are this file's) */
#include "loader_python.c"
#include "loader_load.c"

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
