/* loader.c, continued (included by it, not compiled alone): the Python C API, finding and starting
 * Python, the logging to the host, one kept Python thread state per host thread. */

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

