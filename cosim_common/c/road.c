/* The road roughness generator (road.h; the twin of cosim_common/road.py, same operations in the
 * same order).  C99, no allocation, pmath's elementary functions. */
#include "road.h"

#include <math.h>    /* sqrt (correctly rounded by IEEE 754), ceil (exact) */
#include <string.h>

#include "pmath.h"

static const double N0 = 0.1;                              /* ISO 8608 reference frequency [cycles/m] */
static const double PI = 3.14159265358979311600e+00;       /* math.pi */
static const double TWO_PI = 2.0 * 3.14159265358979311600e+00;

const char *road_error_key(int code)
{
    static const char *const keys[] = {"", "road.Gd_n0", "road.waviness", "road.seed", "road.length_before",
                                       "road.length_after", "road.n_min", "road.n_max", "road.n_harmonics",
                                       "road.taper", "road.dx", "W", "road.dx"};
    return (code >= 0 && code <= ROAD_E_GRID) ? keys[code] : "?";
}

double road_class_Gd_n0(const char *p)
{
    if (p == NULL) return -1.0;
    if (strcmp(p, "flat") == 0) return 0.0;
    if (p[0] != '\0' && p[1] == '\0') {
        switch (p[0]) {
        case 'A': return 16e-6;
        case 'B': return 64e-6;
        case 'C': return 256e-6;
        case 'D': return 1024e-6;
        case 'E': return 4096e-6;
        default: break;
        }
    }
    return -1.0;
}

uint64_t road_splitmix64(uint64_t *state)
{
    uint64_t z = (*state += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

double road_phase(uint64_t u)
{
    return TWO_PI * ((double)(u >> 11) * 0x1p-53);
}

static int finite_(double x) { return x - x == 0.0; }   /* false for NaN and +-inf */
static int at_least(double x, double lo) { return finite_(x) && x >= lo; }

static double spec_dx(const road_spec *s)
{
    double quarter = 0.25 / s->n_max;
    if (s->dx == 0.0) return quarter < ROAD_DX_MAX ? quarter : ROAD_DX_MAX;
    return s->dx;
}

int road_check(const road_spec *s)
{
    if (!at_least(s->Gd_n0, 0.0)) return ROAD_E_GD_N0;
    if (!(finite_(s->waviness) && s->waviness > 0.0 && s->waviness <= 5.0)) return ROAD_E_WAVINESS;
    if (s->seed >= (UINT64_C(1) << 63)) return ROAD_E_SEED;
    if (!at_least(s->length_before, 0.0)) return ROAD_E_LENGTH_BEFORE;
    if (!at_least(s->length_after, 0.0)) return ROAD_E_LENGTH_AFTER;
    if (!(finite_(s->n_min) && s->n_min > 0.0)) return ROAD_E_N_MIN;
    if (!(finite_(s->n_max) && s->n_max > 0.0)) return ROAD_E_N_MAX;
    if (!(s->n_min < s->n_max)) return ROAD_E_N_MIN;
    if (s->n_harmonics < 1 || s->n_harmonics > ROAD_MAX_HARMONICS) return ROAD_E_N_HARMONICS;
    if (!at_least(s->taper, 0.0)) return ROAD_E_TAPER;
    if (s->dx != 0.0 && !(finite_(s->dx) && s->dx > 0.0 && s->dx <= 0.25 / s->n_max)) return ROAD_E_DX;
    return ROAD_OK;
}

/* the fewest steps of dx from start that reach start + length (road.py _steps) */
static int steps(double length, double dx, double start)
{
    double k = ceil(length / dx);
    while (start + k * dx < start + length) k += 1.0;
    return (int)k;
}

int road_make_grid(const road_spec *s, double W, road_grid *g)
{
    int e = road_check(s);
    double dx;
    int n_joint = 0;
    if (e) return e;
    if (!at_least(W, 0.0)) return ROAD_E_W;
    dx = spec_dx(s);
    if (W > 0.0) {
        double k = ceil(W / dx);
        if (k < 1.0) k = 1.0;
        if (W / k > dx) k += 1.0;
        if (k >= ROAD_MAX_NODES) return ROAD_E_GRID;
        n_joint = (int)k;
        dx = W / k;
    }
    if (!(s->length_before / dx + s->length_after / dx + (double)n_joint < ROAD_MAX_NODES)) return ROAD_E_GRID;
    g->W = W;
    g->dx = dx;
    g->n_before = steps(s->length_before, dx, 0.0);
    g->n_joint = n_joint;
    g->n_after = steps(s->length_after, dx, W);
    g->n = g->n_before + g->n_joint + g->n_after + 1;
    return ROAD_OK;
}

double road_grid_z(const road_grid *g, int i)
{
    int iw = g->n_before + g->n_joint;
    return i < iw ? (double)(i - g->n_before) * g->dx : g->W + (double)(i - iw) * g->dx;
}

/* the raised-cosine run-in at distance s from the stretch's far end (road.py _window) */
static double window(double s, double taper)
{
    if (s <= 0.0) return 0.0;
    if (s < taper) return 0.5 - 0.5 * pm_cos((PI / taper) * s);
    return 1.0;
}

int road_generate(const road_spec *s, const road_grid *g, double *left, double *right)
{
    int e = road_check(s), i, k;
    const int ib = g->n_before, iw = g->n_before + g->n_joint, n = g->n;
    double edge0, edgeW, end;
    if (e) return e;
    if (g->n_before < 0 || g->n_joint < 0 || g->n_after < 0 || n != ib + g->n_joint + g->n_after + 1 ||
        !(finite_(g->dx) && g->dx > 0.0) || !at_least(g->W, 0.0))
        return ROAD_E_GRID;                          /* not a grid of road_make_grid */
    for (i = 0; i < n; i++) left[i] = 0.0;
    if (s->Gd_n0 > 0.0) {
        const int kn = s->n_harmonics;
        const double u_min = pm_log(s->n_min);
        const double du = (pm_log(s->n_max) - u_min) / (double)kn;
        uint64_t state = s->seed;
        for (k = 0; k < kn; k++) {
            const double lo = pm_exp(u_min + (double)k * du), hi = pm_exp(u_min + (double)(k + 1) * du);
            const double nk = pm_exp(u_min + ((double)k + 0.5) * du);
            const double dn = hi - lo;
            const double gd = s->Gd_n0 * pm_exp(-s->waviness * pm_log(nk / N0));
            const double ak = sqrt(2.0 * gd * dn);
            const double phik = road_phase(road_splitmix64(&state));
            const double ck = TWO_PI * nk;
            for (i = 0; i < n; i++) {
                if (i > ib && i < iw) continue;      /* the joint's inner nodes stay 0 */
                left[i] = left[i] + ak * pm_cos(ck * road_grid_z(g, i) + phik);
            }
        }
    }
    edge0 = left[ib];
    edgeW = left[iw];
    end = g->W + s->length_after;
    for (i = 0; i < n; i++) {
        const double z = road_grid_z(g, i);
        if (i <= ib)
            left[i] = s->length_before > 0.0 ? (left[i] - edge0) * window(z + s->length_before, s->taper) + 0.0 : 0.0;
        else if (i < iw)
            left[i] = 0.0;
        else
            left[i] = s->length_after > 0.0 ? (left[i] - edgeW) * window(end - z, s->taper) + 0.0 : 0.0;
    }
    if (right != NULL) memcpy(right, left, (size_t)n * sizeof *left);
    return ROAD_OK;
}
