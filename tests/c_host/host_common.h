/* What the C hosts of the tests share (host.c, native_host.c, pair_host.c): loading a library and a
 * monotonic clock on Linux and Windows, and the FMI 2.0 types they call with (declared here, so that
 * no FMI header is needed). */
#ifndef HOST_COMMON_H
#define HOST_COMMON_H

#include <stddef.h>
#include <time.h>

#ifdef _WIN32
#include <windows.h>
static inline void *open_library(const char *path) { return (void *)LoadLibraryA(path); }
static inline void *symbol(void *lib, const char *name) { return (void *)GetProcAddress((HMODULE)lib, name); }
static inline double now(void)
{
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}
#else
#include <dlfcn.h>
static inline void *open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static inline void *symbol(void *lib, const char *name) { return dlsym(lib, name); }
static inline double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
#endif

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef struct {
    void (*logger)(void *, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

#endif
