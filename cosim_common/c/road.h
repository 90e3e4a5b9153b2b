/*
 * road.h -- the road roughness ahead of and after the joint (issue 28): the C twin of
 * cosim_common/road.py (read its module docstring for the model, the grid and the order of the
 * operations; this file follows it operation for operation).
 *
 * ISO 8608: Gd(n) = Gd_n0 (n / 0.1)^-w; the profile sum_k a_k cos(2 pi n_k z + phi_k) with n_k the
 * geometric midpoints of n_harmonics equal bands in ln n over [n_min, n_max], a_k = sqrt(2 Gd(n_k)
 * dn_k), phi_k = 2 pi (u_k >> 11) 2^-53 with u_k the SplitMix64 stream of the seed; each part
 * (before the joint, after it) shifted to 0 at its joint edge, a raised-cosine window over `taper`
 * metres at both far ends, 0 over the joint and outside.  Both wheel tracks get the same profile.
 *
 * The elementary functions are pmath's (pm_cos, pm_exp, pm_log): the same bits on every platform.
 * Nothing here allocates: the caller makes the grid (road_make_grid), allocates grid.n doubles per
 * track and calls road_generate.  Compile with the project's flags (-std=c99 -ffp-contract=off
 * -fno-fast-math) together with pmath_*.c.
 */
#ifndef ROAD_H
#define ROAD_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ROAD_MAX_HARMONICS 100000   /* road.py MAX_HARMONICS */
#define ROAD_MAX_NODES 50000000     /* road.py MAX_NODES */
#define ROAD_DX_MAX 0.05            /* largest default grid spacing [m] */

typedef struct {
    double Gd_n0;          /* displacement PSD at n0 = 0.1 cycles/m [m^3]; 0: flat (see road_class_Gd_n0) */
    double waviness;       /* w in (0, 5] [-] */
    uint64_t seed;         /* < 2^63 */
    double length_before;  /* rough stretch before the joint [m], >= 0 */
    double length_after;   /* rough stretch after the joint [m], >= 0 */
    double n_min, n_max;   /* the band [cycles/m], 0 < n_min < n_max */
    int n_harmonics;       /* in [1, ROAD_MAX_HARMONICS] */
    double taper;          /* raised-cosine run-in and run-out [m], >= 0 */
    double dx;             /* largest grid spacing [m], <= 1/(4 n_max); 0: the default min(1/(4 n_max), 0.05) */
} road_spec;

typedef struct {
    double W;              /* joint width [m] */
    double dx;             /* the grid's spacing [m] */
    int n_before, n_joint, n_after;  /* steps before, over and after the joint */
    int n;                 /* nodes: n_before + n_joint + n_after + 1 */
} road_grid;

/* error codes (0: fine); road_error_key names the parameter as a scenario's [road] table does */
enum {
    ROAD_OK = 0, ROAD_E_GD_N0, ROAD_E_WAVINESS, ROAD_E_SEED, ROAD_E_LENGTH_BEFORE, ROAD_E_LENGTH_AFTER,
    ROAD_E_N_MIN, ROAD_E_N_MAX, ROAD_E_N_HARMONICS, ROAD_E_TAPER, ROAD_E_DX, ROAD_E_W, ROAD_E_GRID
};

const char *road_error_key(int code);          /* "road.Gd_n0", ...; "" for ROAD_OK, "?" unknown */
double road_class_Gd_n0(const char *profile);  /* "flat" 0, "A".."E" ISO's Gd(n0) [m^3]; -1 otherwise */
uint64_t road_splitmix64(uint64_t *state);     /* the next output; advances *state */
double road_phase(uint64_t u);                 /* 2 pi ((u >> 11) 2^-53) [rad] */
int road_check(const road_spec *s);            /* 0 or the first bad parameter's code */
int road_make_grid(const road_spec *s, double W, road_grid *g);   /* 0 or an error code */
double road_grid_z(const road_grid *g, int i); /* node i [m] (road.py RoadGrid.z) */
/* the elevation [m] of both tracks at the grid's g->n nodes (right may be NULL); 0 or an error code
 * (ROAD_E_GRID: g is not consistent, e.g. n != n_before + n_joint + n_after + 1).  The grid comes from
 * road_make_grid rather than (x0, dx, n): it puts nodes exactly at z = 0 and z = W (node i is
 * (i - n_before) dx before the exit edge, W + (i - n_before - n_joint) dx from it on), which
 * x0 + i dx cannot in general (W is rarely a multiple of the ulp of z near the grid's far end). */
int road_generate(const road_spec *s, const road_grid *g, double *left, double *right);

#ifdef __cplusplus
}
#endif

#endif /* ROAD_H */
