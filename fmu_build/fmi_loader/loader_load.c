/* loader.c, continued (included by it, not compiled alone): the build's record, loading pythonfmu's
 * library, the Python modules the FMU needs. */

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

