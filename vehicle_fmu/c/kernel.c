/* The ctypes face of the C model (vehicle_fmu/kernel.py loads the library built from this file and
 * the physics beside it): plain C calls on caller-owned arrays, no Python API, so one build serves
 * every Python version of a host.  The native FMU does not link this file; it calls vehicle.h
 * through the generic FMI layer (fmu_build/fmi/).  Return codes: those of vehicle.h and tire.h,
 * -1 for an argument out of range.
 *
 * The road profile (issue 28): vk_set_road gives a vehicle array its own copy of a profile, which the
 * vk_* calls on that array then use (also the master's C loop, which calls vk_evaluate and
 * vk_advance_span by address on the same array).  The array has no room for it (its size is the
 * road's), so this file keeps a table of (array, road): the road is a parameter, not state, and a
 * saved and restored array keeps the road of the array it is restored into.  vk_set_road(V, ...)
 * with n = 0 (or vk_road_free(V)) frees it; the owner of an array must do that before the array's
 * memory is released (vehicle_fmu/compiled.py: a finalizer on the array). */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

#include "brentq.h"
#include "tire.h"
#include "vehicle.h"

#define EXPORT __attribute__((visibility("default")))

#ifndef KERNEL_HASH
#define KERNEL_HASH "" /* set by the build: hash of the sources (vehicle_fmu/kernel_build.py source_hash) */
#endif

#ifndef KERNEL_FLAGS
#define KERNEL_FLAGS "" /* set by the build: the compiler flags (vehicle_fmu/kernel_build.py flags_text) */
#endif

/* ---------------------------------------------------------------------------- the roads of the arrays */
typedef struct RoadEntry {
    const double *V;
    VehicleRoad *road;
    struct RoadEntry *next;
} RoadEntry;

static RoadEntry *roads = NULL;
static char roads_lock = 0; /* a spin lock (GCC / clang builtins): ctypes calls run without the GIL */

static void lock_roads(void)
{
    while (__atomic_test_and_set(&roads_lock, __ATOMIC_ACQUIRE))
        ;
}

static void unlock_roads(void)
{
    __atomic_clear(&roads_lock, __ATOMIC_RELEASE);
}

static const VehicleRoad *road_of(const double *V)
{
    const VehicleRoad *road = NULL;
    lock_roads();
    for (RoadEntry *e = roads; e; e = e->next)
        if (e->V == V) {
            road = e->road;
            break;
        }
    unlock_roads();
    return road;
}

/* replace the road of V (NULL: none); returns -1 if the table entry cannot be allocated */
static int road_put(const double *V, VehicleRoad *road)
{
    RoadEntry **p, *e;
    VehicleRoad *old = NULL;
    lock_roads();
    for (p = &roads; *p && (*p)->V != V; p = &(*p)->next)
        ;
    e = *p;
    if (e) {
        old = e->road;
        if (road) {
            e->road = road;
        } else {
            *p = e->next;
            free(e);
        }
    } else if (road) {
        e = malloc(sizeof *e);
        if (!e) {
            unlock_roads();
            return -1;
        }
        e->V = V;
        e->road = road;
        e->next = roads;
        roads = e;
    }
    unlock_roads();
    vehicle_road_free(old);
    return 0;
}

/* The road profile of the vehicle array V (set up: its r0 bounds dx), a copy of left, right (n values
 * each) on z_j = x0 + j dx; n = 0: flat decks (frees the road).  Returns 0, or VEHICLE_EARG and the
 * message (the argument named), or -1 out of memory. */
EXPORT long vk_set_road(double *V, double x0, double dx, long n, const double *left, const double *right, char *msg,
                        long len)
{
    if (n == 0) {
        road_put(V, NULL);
        V[V_STALE] = 1.0;
        return 0;
    }
    VehicleRoad *road = vehicle_road_new(V[V_R0], x0, dx, n, left, right, msg, (size_t)len);
    if (!road)
        return VEHICLE_EARG;
    if (road_put(V, road)) {
        vehicle_road_free(road);
        if (msg)
            snprintf(msg, (size_t)len, "out of memory for the road table");
        return -1;
    }
    V[V_STALE] = 1.0;
    return 0;
}

EXPORT void vk_road_free(double *V)
{
    road_put(V, NULL);
}

/* 1 if the array V has a road (tests) */
EXPORT long vk_has_road(const double *V)
{
    return road_of(V) != NULL;
}

EXPORT const char *vk_source_hash(void)
{
    return KERNEL_HASH;
}

EXPORT const char *vk_build_flags(void)
{
    return KERNEL_FLAGS;
}

EXPORT const char *vk_layout(void)
{
    return VEHICLE_LAYOUT_TEXT;
}

/* one tire on raw segment and gap lists (tests): the arguments of FlexibleRollerTire */
EXPORT long vk_tread_force(const double *tire, double c, double ydot_w, long nseg, const double *segs,
                             long ngap, const double *gaps, long nramp, const double *ramps, double *res, double *out,
                             double *dout, double *gout, double *dgout)
{
    if (nseg > NSEG_MAX || ngap > NGAP_MAX || nseg < 0 || ngap < 0 || nramp < 0 || nramp > NRAMP_MAX)
        return -1;
    tire_tread_force(tire, c, ydot_w, (int)nseg, segs, (int)ngap, gaps, (int)nramp, ramps, NULL, res, out, dout, gout,
                     dgout);
    return 0;
}

EXPORT long vk_tire_contact(const double *tire, double y_w, double ydot_w, long nseg, const double *segs,
                         long ngap, const double *gaps, long nramp, const double *ramps, double f_b_guess, double *res,
                         double *out, double *gout)
{
    if (nseg > NSEG_MAX || ngap > NGAP_MAX || nseg < 0 || ngap < 0 || nramp < 0 || nramp > NRAMP_MAX
        || nseg + nramp < 1)
        return -1;
    return tire_contact(tire, y_w, ydot_w, (int)nseg, segs, (int)ngap, gaps, (int)nramp, ramps, f_b_guess, res, out,
                        gout);
}

EXPORT long vk_tire_calibrate(double *tire, double F_static, double K_T, double C_T, double r0, double a_s,
                                long belt, long patch_variable, double bridging, long patch_supported, long *bad,
                                char *msg, long n)
{
    int b = -1;
    int rc = tire_calibrate(tire, F_static, K_T, C_T, r0, a_s, (int)belt, (int)patch_variable, bridging,
                            (int)patch_supported, &b, msg, (size_t)n);
    *bad = b;
    return rc;
}

EXPORT double vk_brentq(double (*f)(double, void *), double xa, double xb, double xtol, double rtol, long iter,
                          long *status)
{
    int s = 0;
    double x = brentq(f, xa, xb, xtol, rtol, (int)iter, NULL, &s, NULL);
    *status = s;
    return x;
}

EXPORT void vk_repr(double x, char *out, long n)
{
    vehicle_repr(x, out, (size_t)n);
}

/* the vehicle (vehicle.h) */
EXPORT long vk_setup(double *V, long *bad, char *msg, long n)
{
    int b = -1;
    int rc = vehicle_setup(V, &b, msg, (size_t)n);
    *bad = b;
    return rc;
}

EXPORT long vk_reset(double *V, char *msg, long n)
{
    return vehicle_reset(V, road_of(V), msg, (size_t)n);
}

EXPORT long vk_contact(double *V, double t)
{
    return vehicle_contact(V, road_of(V), t);
}

EXPORT long vk_evaluate(double *V, char *msg, long n)
{
    return vehicle_evaluate(V, road_of(V), msg, (size_t)n);
}

EXPORT long vk_advance(double *V, long n, char *msg, long len)
{
    return vehicle_advance(V, road_of(V), n, msg, (size_t)len);
}

EXPORT long vk_advance_span(double *V, long n, double last, char *msg, long len)
{
    return vehicle_advance_span(V, road_of(V), n, last, msg, (size_t)len);
}

EXPORT void vk_error_text(const double *V, long rc, char *msg, long n)
{
    vehicle_error_text(V, (int)rc, msg, (size_t)n);
}

EXPORT long vk_tire(double *V, long w, double zk, double y_w, double ydot_w, const double *by,
                              const double *bv, double tau, double f_b_guess, double *res, double *row)
{
    if (w < 0 || w > 3)
        return -1;
    return vehicle_tire(V, road_of(V), (int)w, zk, y_w, ydot_w, by, bv, tau, f_b_guess, res, row);
}

/* surface of tire w (w < 0: flat decks, the road left out; y_w NAN: every road piece of the patch): segs NSEG_MAX x 4, tags NSEG_MAX, gaps
 * NGAP_MAX x 8, gtags 2 NGAP_MAX, ramps NRAMP_MAX x 4; counts (nseg, ngap, nramp) in counts[3] */
EXPORT void vk_surface(const double *V, long w, double zk, const double *by, const double *bv, double tau,
                                 double y_w, long *counts, double *segs, long *tags, double *gaps, long *gtags,
                                 double *ramps)
{
    int nseg, ngap, nramp, t[NSEG_MAX], g[2 * NGAP_MAX];
    int wi = w < 0 ? 0 : (int)w;
    double c = isnan(y_w) ? NAN : V[V_TIRES + TIRE_N * wi + T_YTS] - y_w;
    vehicle_surface(V, w < 0 ? NULL : road_of(V), wi, zk, by, bv, tau, c, &nseg, segs, t, &ngap, gaps, g, &nramp,
                    ramps);
    counts[0] = nseg;
    counts[1] = ngap;
    counts[2] = nramp;
    for (int k = 0; k < nseg; k++)
        tags[k] = t[k];
    for (int k = 0; k < 2 * ngap; k++)
        gtags[k] = g[k];
}
