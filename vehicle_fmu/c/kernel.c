/* The ctypes face of the C model (vehicle_fmu/kernel.py loads the library built from this file and
 * the physics beside it): plain C calls on caller-owned arrays, no Python API, so one build serves
 * every Python version of a host.  The native FMU does not link this file; it calls vehicle.h
 * through the generic FMI layer (fmu_build/fmi/).  Return codes: those of vehicle.h and tire.h,
 * -1 for an argument out of range. */
#include <stddef.h>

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
                             long ngap, const double *gaps, double *res, double *out, double *dout,
                             double *gout, double *dgout)
{
    if (nseg > NSEG_MAX || ngap > NGAP_MAX || nseg < 0 || ngap < 0)
        return -1;
    tire_tread_force(tire, c, ydot_w, (int)nseg, segs, (int)ngap, gaps, res, out, dout, gout, dgout);
    return 0;
}

EXPORT long vk_tire_contact(const double *tire, double y_w, double ydot_w, long nseg, const double *segs,
                         long ngap, const double *gaps, double f_b_guess, double *res, double *out, double *gout)
{
    if (nseg > NSEG_MAX || ngap > NGAP_MAX || nseg < 1 || ngap < 0)
        return -1;
    return tire_contact(tire, y_w, ydot_w, (int)nseg, segs, (int)ngap, gaps, f_b_guess, res, out, gout);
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
    return vehicle_reset(V, msg, (size_t)n);
}

EXPORT long vk_contact(double *V, double t)
{
    return vehicle_contact(V, t);
}

EXPORT long vk_evaluate(double *V, char *msg, long n)
{
    return vehicle_evaluate(V, msg, (size_t)n);
}

EXPORT long vk_advance(double *V, long n, char *msg, long len)
{
    return vehicle_advance(V, n, msg, (size_t)len);
}

EXPORT long vk_advance_span(double *V, long n, double last, char *msg, long len)
{
    return vehicle_advance_span(V, n, last, msg, (size_t)len);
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
    return vehicle_tire(V, (int)w, zk, y_w, ydot_w, by, bv, tau, f_b_guess, res, row);
}

/* surface: segs NSEG_MAX x 4, tags NSEG_MAX, gaps NGAP_MAX x 8, gtags 2 NGAP_MAX; counts in counts[2] */
EXPORT void vk_surface(const double *V, double zk, const double *by, const double *bv, double tau,
                                 long *counts, double *segs, long *tags, double *gaps, long *gtags)
{
    int nseg, ngap, t[NSEG_MAX], g[2 * NGAP_MAX];
    vehicle_surface(V, zk, by, bv, tau, &nseg, segs, t, &ngap, gaps, g);
    counts[0] = nseg;
    counts[1] = ngap;
    for (int k = 0; k < nseg; k++)
        tags[k] = t[k];
    for (int k = 0; k < 2 * ngap; k++)
        gtags[k] = g[k];
}
