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
    int levels = 0;
    while (levels < ROAD_LEVELS && (2L << levels) <= n)
        levels++;
    size_t size = 4 * (size_t)n - 2 + 2 * (size_t)n + (size_t)n;
    for (int k = 0; k < levels; k++)
        size += 2 * (size_t)(n - (2L << k) + 1);
    VehicleRoad *road = malloc(sizeof *road + size * sizeof(double));
    if (!road) {
        if (msg)
            snprintf(msg, len, "out of memory for a road profile of %ld points", n);
        return NULL;
    }
    road->x0 = x0;
    road->dx = dx;
    road->n = n;
    road->inv_dx = 1.0 / dx;
    road->levels = levels;
    double *next = (double *)(road + 1);
    road->grid = next;
    next += n;
    for (long j = 0; j < n; j++)
        road->grid[j] = x0 + (double)j * dx;
    for (int t = 0; t < 2; t++) {
        road->track[t] = next;
        next += n;
        road->slope[t] = next;
        next += n - 1;
        road->sloped[t] = next;
        next += n;
        for (int k = 0; k < levels; k++) {
            road->upper[t][k] = next;
            next += n - (2L << k) + 1;
        }
        memcpy(road->track[t], src[t], (size_t)n * sizeof(double));
        const double *v = road->track[t];
        double *slope = road->slope[t], *sloped = road->sloped[t];
        for (long j = 0; j + 1 < n; j++)
            slope[j] = (v[j + 1] - v[j]) / dx;
        sloped[0] = 0.0;
        for (long j = 0; j + 1 < n; j++)
            sloped[j + 1] = sloped[j] + (slope[j] != 0.0 ? 1.0 : 0.0);
        for (int k = 0; k < levels; k++) { /* upper[k][j] = max(upper[k-1][j], upper[k-1][j + 2^k]) */
            const double *below = k ? road->upper[t][k - 1] : v;
            long h = 1L << k;
            double *up = road->upper[t][k];
            for (long j = 0; j + (2 * h) <= n; j++)
                up[j] = below[j + h] > below[j] ? below[j + h] : below[j];
        }
    }
    road->rough = road->sloped[0][n - 1] > 0.0 || road->sloped[1][n - 1] > 0.0;
    road->same_tracks = memcmp(road->track[0], road->track[1], (size_t)n * sizeof(double)) == 0;
    return road;
}

void vehicle_road_free(VehicleRoad *road)
{
    free(road);
}

/* PythonBackend._cell: the grid cell j (0 <= j <= n - 2) with t_j <= xi < t_j+1, t_j = x0 + j dx - zk
 * (the guess by 1 / dx, then the grid points themselves decide) */
static long road_cell(const VehicleRoad *road, double zk, double xi)
{
    const double *grid = road->grid;
    long n = road->n;
    double u = ((xi + zk) - road->x0) * road->inv_dx;
    long j = u > 0.0 ? (u < (double)(n - 2) ? (long)u : n - 2) : 0; /* floor, clipped to 0 .. n - 2 */
    if (j < n - 2 && grid[j + 1] - zk <= xi) {
        do
            j++;
        while (j < n - 2 && grid[j + 1] - zk <= xi);
        return j; /* t_j <= xi: no step back */
    }
    while (j > 0 && grid[j] - zk > xi)
        j--;
    return j;
}

/* PythonBackend._road_max: the largest of the grid values v[a .. b] (a <= b) of track t */
static double road_max(const VehicleRoad *road, int t, long a, long b)
{
    long count = b - a + 1;
    int k = 0;
    while (k < road->levels && (2L << k) <= count)
        k++;
    if (k == 0)
        return road->track[t][a];
    const double *up = road->upper[t][k - 1];
    long h = 1L << k;
    double m = up[a];
    for (long j = a + h; j + h - 1 < b; j += h) /* only for more than 2^(ROAD_LEVELS + 1) values */
        if (up[j] > m)
            m = up[j];
    if (up[b - h + 1] > m)
        m = up[b - h + 1];
    return m;
}

/* PythonBackend._road_level: whether track t is level over the deck part [lo, hi] (*w: that level) and an
 * upper bound of it there (*top) */
int road_level(const VehicleRoad *road, int t, double zk, double lo, double hi, double *w, double *top)
{
    double x0 = road->x0;
    long n = road->n;
    const double *v = road->track[t], *sloped = road->sloped[t];
    double t0 = x0 - zk;
    double tn = road->grid[n - 1] - zk;
    int off = lo < t0 || hi > tn;
    if (!(lo < tn && hi > t0)) {
        *w = 0.0;
        *top = 0.0;
        return 1;
    }
    long ja = road_cell(road, zk, lo > t0 ? lo : t0);
    double e = hi < tn ? hi : tn;
    long jb = road_cell(road, zk, e);
    if (!(road->grid[jb] - zk < e))
        jb--;
    int level = 1;
    double tp = off ? 0.0 : -INFINITY;
    if (jb >= ja) { /* the cells ja .. jb: their slopes, and the grid values ja .. jb + 1 */
        if (sloped[jb + 1] != sloped[ja])
            level = 0;
        double m = road_max(road, t, ja, jb + 1);
        if (m > tp)
            tp = m;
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
    double x0 = road->x0;
    long n = road->n;
    double t0 = x0 - zk;
    double tn = road->grid[n - 1] - zk;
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
        double tj = road->grid[j] - zk;
        if (tj > x)
            x = tj;
        while (x < hi && j < n - 1 && x < rho) {
            double tj1 = road->grid[j + 1] - zk; /* the next cell's tj */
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
            tj = tj1;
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
    double x0 = road->x0;
    if (!(x0 - zk <= xi && xi <= road->grid[road->n - 1] - zk))
        return 0.0;
    long j = road_cell(road, zk, xi);
    return road->track[t][j] + road->slope[t][j] * (xi - (road->grid[j] - zk));
}

/* PythonBackend._surface (surface_of, _gaps): the segments, gaps and road pieces under tire w at zk */
