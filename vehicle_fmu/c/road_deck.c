/* The road under the decks (issue 28), for vehicle.c: a profile's copy (vehicle_road_new,
 * vehicle_road_free) and, under a tire, its level parts and linear pieces (PythonBackend's road
 * helpers, vehicle_fmu/python_backend.py), operation for operation. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tire.h"
#include "vehicle.h"
#include "road_deck.h"

static int road_refused(char *msg, size_t len, const char *name, double value, const char *rule)
{
    char a[64];
    vehicle_repr(value, a, sizeof a);
    if (msg)
        snprintf(msg, len, "argument %s = %s is out of range: it must be %s", name, a, rule);
    return 1;
}

VehicleRoad *vehicle_road_new(double r0, double x0, double dx, long n, const double *left, const double *right,
                              char *msg, size_t len)
{
    char rule[128], a[64];
    if (!isfinite(x0)) {
        road_refused(msg, len, "x0", x0, "a finite number m");
        return NULL;
    }
    if (!(isfinite(dx) && dx > 0.0)) {
        road_refused(msg, len, "dx", dx, "> 0 m");
        return NULL;
    }
    double dx_min = 2.0 * r0 / (NRAMP_MAX - 4);
    if (!(dx >= dx_min)) {
        vehicle_repr(dx_min, a, sizeof a);
        snprintf(rule, sizeof rule, ">= 2 r0 / %d = %s (at most %d road pieces under a tire) m", NRAMP_MAX - 4, a,
                 NRAMP_MAX);
        road_refused(msg, len, "dx", dx, rule);
        return NULL;
    }
    if (n < 2) {
        if (msg)
            snprintf(msg, len, "argument n = %ld is out of range: it must be >= 2 (grid points)", n);
        return NULL;
    }
    if (!left || !right) {
        if (msg)
            snprintf(msg, len, "argument %s is NULL: it must be %ld values", left ? "right" : "left", n);
        return NULL;
    }
    const double *src[2] = {left, right};
    for (int t = 0; t < 2; t++)
        for (long j = 0; j < n; j++)
            if (!isfinite(src[t][j])) {
                char name[48];
                snprintf(name, sizeof name, "%s[%ld]", t ? "right" : "left", j);
                road_refused(msg, len, name, src[t][j], "a finite number m");
                return NULL;
            }
    VehicleRoad *road = malloc(sizeof *road + (4 * (size_t)n - 2) * sizeof(double));
    if (!road) {
        if (msg)
            snprintf(msg, len, "out of memory for a road profile of %ld points", n);
        return NULL;
    }
    road->x0 = x0;
    road->dx = dx;
    road->n = n;
    road->track[0] = (double *)(road + 1);
    road->track[1] = road->track[0] + n;
    road->slope[0] = road->track[1] + n;
    road->slope[1] = road->slope[0] + (n - 1);
    memcpy(road->track[0], left, (size_t)n * sizeof(double));
    memcpy(road->track[1], right, (size_t)n * sizeof(double));
    for (int t = 0; t < 2; t++)
        for (long j = 0; j + 1 < n; j++)
            road->slope[t][j] = (road->track[t][j + 1] - road->track[t][j]) / dx;
    return road;
}

void vehicle_road_free(VehicleRoad *road)
{
    free(road);
}

/* PythonBackend._cell: the grid cell j (0 <= j <= n - 2) with t_j <= xi < t_j+1, t_j = x0 + j dx - zk */
static long road_cell(const VehicleRoad *road, double zk, double xi)
{
    double x0 = road->x0, dx = road->dx;
    long n = road->n;
    long j = (long)floor(((xi + zk) - x0) / dx);
    j = j < 0 ? 0 : (j > n - 2 ? n - 2 : j);
    while (j < n - 2 && (x0 + (double)(j + 1) * dx) - zk <= xi)
        j++;
    while (j > 0 && (x0 + (double)j * dx) - zk > xi)
        j--;
    return j;
}

/* PythonBackend._road_level: whether track t is level over the deck part [lo, hi] (*w: that level) and an
 * upper bound of it there (*top) */
int road_level(const VehicleRoad *road, int t, double zk, double lo, double hi, double *w, double *top)
{
    double x0 = road->x0, dx = road->dx;
    long n = road->n;
    const double *v = road->track[t], *slope = road->slope[t];
    double t0 = x0 - zk;
    double tn = (x0 + (double)(n - 1) * dx) - zk;
    int off = lo < t0 || hi > tn;
    if (!(lo < tn && hi > t0)) {
        *w = 0.0;
        *top = 0.0;
        return 1;
    }
    long ja = road_cell(road, zk, lo > t0 ? lo : t0);
    double e = hi < tn ? hi : tn;
    long jb = road_cell(road, zk, e);
    if (!((x0 + (double)jb * dx) - zk < e))
        jb--;
    int level = 1;
    double tp = off ? 0.0 : -INFINITY;
    for (long j = ja; j <= jb; j++) {
        if (slope[j] != 0.0)
            level = 0;
        tp = v[j] > tp ? v[j] : tp;
        tp = v[j + 1] > tp ? v[j + 1] : tp;
    }
    if (off && v[ja] != 0.0)
        level = 0;
    *w = v[ja];
    *top = tp;
    return level;
}

/* PythonBackend._road_pieces: the pieces (lo, hi, wa, g) of track t over the deck part [lo, hi] of a deck
 * at offset dh that reach into |xi| < rho, appended at ramps + 4 *nr (never more than NRAMP_MAX in all:
 * vehicle_road_new's dx) */
void road_pieces(const VehicleRoad *road, int t, double zk, double lo, double hi, double dh, double rho,
                 double *ramps, int *nr)
{
    const double *v = road->track[t], *slope = road->slope[t];
    double x0 = road->x0, dx = road->dx;
    long n = road->n;
    double t0 = x0 - zk;
    double tn = (x0 + (double)(n - 1) * dx) - zk;
    double x = lo;
    int k = *nr;
    if (x < t0) {
        double end = hi < t0 ? hi : t0;
        if (end > -rho && x < rho && k < NRAMP_MAX) {
            double *o = ramps + 4 * k++;
            o[0] = x;
            o[1] = end;
            o[2] = dh;
            o[3] = 0.0;
        }
        x = end;
    }
    if (x < hi && x < tn && x < rho) {
        long j = road_cell(road, zk, x > -rho ? x : -rho);
        double tj = (x0 + (double)j * dx) - zk;
        if (tj > x)
            x = tj;
        while (x < hi && j < n - 1 && x < rho) {
            tj = (x0 + (double)j * dx) - zk;
            double tj1 = (x0 + (double)(j + 1) * dx) - zk;
            double g = slope[j];
            double end = hi < tj1 ? hi : tj1;
            if (end > x) {
                if (end > -rho && k < NRAMP_MAX) {
                    double *o = ramps + 4 * k++;
                    o[0] = x;
                    o[1] = end;
                    o[2] = dh + (v[j] + g * (x - tj));
                    o[3] = g;
                }
                x = end;
            }
            j++;
        }
    }
    if (x < hi && x < rho && hi > -rho && k < NRAMP_MAX) {
        double *o = ramps + 4 * k++;
        o[0] = x;
        o[1] = hi;
        o[2] = dh;
        o[3] = 0.0;
    }
    *nr = k;
}

/* PythonBackend._road_at: track v at patch coordinate xi (0 outside the grid) */
double road_at(const VehicleRoad *road, int t, double zk, double xi)
{
    double x0 = road->x0, dx = road->dx;
    if (!(x0 - zk <= xi && xi <= (x0 + (double)(road->n - 1) * dx) - zk))
        return 0.0;
    long j = road_cell(road, zk, xi);
    return road->track[t][j] + road->slope[t][j] * (xi - ((x0 + (double)j * dx) - zk));
}

/* PythonBackend._surface (surface_of, _gaps): the segments, gaps and road pieces under tire w at zk */
