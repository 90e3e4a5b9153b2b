/* What the generic FMI layer's core (fmu_core.c) leans on: the table of live instances, the resource
 * URI, the log and the text of a number. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"

/* ---------------------------------------------------------------------------- live instances */
/* Open addressing over CORE_LIVE_SLOTS addresses, each slot NULL (never used), TOMB (freed) or a live
 * instance; every change is one atomic compare-and-swap, every read an atomic load, so instances
 * made and freed in several threads at once need no lock.  A live instance is found by probing from
 * its hash to the first NULL slot. */
static void *live_slots[CORE_LIVE_SLOTS];
static char tomb_mark;
#define TOMB ((void *)&tomb_mark)

static size_t live_hash(const void *p)
{
    uint64_t h = (uint64_t)(uintptr_t)p;
    h ^= h >> 33;
    h *= 0xff51afd7ed558ccdULL;
    h ^= h >> 33;
    return (size_t)(h & (CORE_LIVE_SLOTS - 1));
}

int core_live_add(void *p)
{
    size_t s = live_hash(p);
    for (size_t k = 0; k < CORE_LIVE_SLOTS; k++) {
        void **slot = &live_slots[(s + k) & (CORE_LIVE_SLOTS - 1)];
        void *seen = __atomic_load_n(slot, __ATOMIC_ACQUIRE);
        if ((seen == NULL || seen == TOMB) &&
            __atomic_compare_exchange_n(slot, &seen, p, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE))
            return 1;
    }
    return 0;
}

static void **live_find(const void *p)
{
    size_t s = live_hash(p);
    for (size_t k = 0; k < CORE_LIVE_SLOTS; k++) {
        void **slot = &live_slots[(s + k) & (CORE_LIVE_SLOTS - 1)];
        void *seen = __atomic_load_n(slot, __ATOMIC_ACQUIRE);
        if (seen == p)
            return slot;
        if (seen == NULL)
            return NULL;
    }
    return NULL;
}

int core_live_remove(const void *p)
{
    void **slot = live_find(p);
    void *seen = (void *)p;
    return slot && __atomic_compare_exchange_n(slot, &seen, TOMB, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE);
}

int core_live(const void *p)
{
    return p != NULL && p != TOMB && live_find(p) != NULL;
}

/* ---------------------------------------------------------------------------- resources */
static int hex_digit(char c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                                                                                        : -1;
}

void core_uri_to_path(const char *uri, char *out, size_t n)
{
    if (!out || !n)
        return;
    out[0] = 0;
    if (!uri)
        return;
    const char *p = uri;
    int is_uri = 0;
    if (strncmp(p, "file://localhost/", 17) == 0)
        p += 16, is_uri = 1;
    else if (strncmp(p, "file:///", 8) == 0)
        p += 7, is_uri = 1;
    else if (strncmp(p, "file:/", 6) == 0)
        p += 5, is_uri = 1;
    /* file:///C:/x -> C:/x (a drive letter after the slash) */
    if (is_uri && p[0] == '/' && ((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z')) && p[2] == ':')
        p++;
    size_t k = 0;
    for (; *p && k + 1 < n; p++) {
        int a, b;
        if (is_uri && p[0] == '%' && (a = hex_digit(p[1])) >= 0 && (b = hex_digit(p[2])) >= 0) {
            out[k++] = (char)(a * 16 + b);
            p += 2;
        } else {
            out[k++] = *p;
        }
    }
    out[k] = 0;
}

/* ---------------------------------------------------------------------------- messages */
const char *core_mode_name(Mode m)
{
    switch (m) {
    case MODE_INSTANTIATED: return "the Instantiated state (before initialisation)";
    case MODE_INIT: return "Initialization Mode";
    case MODE_STEP: return "Step Mode";
    case MODE_STEP_FAILED: return "the state after a failed step (fmi2Discard: restore a state, terminate or free)";
    case MODE_TERMINATED: return "the Terminated state";
    case MODE_ERROR: return "the Error state (after an error: reset or free the instance)";
    }
    return "an unknown state";
}

static const char *category(Status s)
{
    switch (s) {
    case ST_WARNING: return "logStatusWarning";
    case ST_DISCARD: return "logStatusDiscard";
    case ST_ERROR: return "logStatusError";
    case ST_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

void core_log(Instance *inst, Status status, const char *fmt, ...)
{
    if (!inst || !inst->log || (status == ST_OK && !inst->logging_on))
        return;
    char text[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    inst->log(inst, status, category(status), text);
}

/* a double in the shortest %g text that reads back as it (for messages) */
const char *core_num(char *buf, size_t n, double x)
{
    for (int p = 1; p <= 17; p++) {
        snprintf(buf, n, "%.*g", p, x);
        if (strtod(buf, NULL) == x || isnan(x))
            break;
    }
    return buf;
}

