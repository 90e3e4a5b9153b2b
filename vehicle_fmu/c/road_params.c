/* The road of the vehicle's parameters (RoadParams, vehicle_fmu/params.py; issue 28): the ISO 8608
 * profile of cosim_common/c/road.c (cosim_common/road.py's twin, the same bits) on the grid road.c
 * makes, copied into a VehicleRoad; and the per-instance slot of the native FMU that owns it.  The
 * parameter checks are vehicle_setup's (setup.c): these functions run on parameters it accepted. */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>

#include "road.h"
#include "vehicle.h"

/* road_class 0 .. 6 (vehicle_fmu.params.ROAD_CLASSES) */
static const char *const CLASSES[7] = {"flat", "A", "B", "C", "D", "E", "custom"};

int vehicle_road_rough(const double *P)
{
    double c = P[P_road_class];
    return (c >= 1.0 && c <= 5.0) || P[P_road_Gd_n0] > 0.0;
}

void vehicle_road_spec(const double *P, road_spec *s)
{
    int c = (int)P[P_road_class];
    double g = road_class_Gd_n0(CLASSES[c < 0 || c > 6 ? 0 : c]);
    s->Gd_n0 = c == 6 ? P[P_road_Gd_n0] : (g > 0.0 ? g : 0.0);
    s->waviness = P[P_road_waviness];
    s->seed = (uint64_t)P[P_road_seed];
    s->length_before = P[P_road_length_before];
    s->length_after = P[P_road_length_after];
    s->n_min = P[P_road_n_min];
    s->n_max = P[P_road_n_max];
    s->n_harmonics = (int)P[P_road_n_harmonics];
    s->taper = P[P_road_taper];
    s->dx = P[P_road_dx]; /* 0: road.c's default, min(1/(4 n_max), 0.05) */
}

int vehicle_road_of_params(const double *V, VehicleRoad **out, char *msg, size_t n)
{
    const double *P = V + V_PARAMS;
    *out = NULL;
    if (!vehicle_road_rough(P))
        return 0;
    road_spec spec;
    road_grid grid;
    vehicle_road_spec(P, &spec);
    double W = (N_CB + 1) * P[P_B] + N_CB * P[P_BZ];
    int e = road_make_grid(&spec, W, &grid);
    if (e) {
        snprintf(msg, n, "the road's grid cannot be made (%s): parameters not checked by vehicle_setup?",
                 road_error_key(e));
        return VEHICLE_EPARAM;
    }
    double *track = malloc((size_t)grid.n * sizeof *track);
    if (!track) {
        snprintf(msg, n, "out of memory for the road profile (%d grid points)", grid.n);
        return VEHICLE_EPARAM;
    }
    e = road_generate(&spec, &grid, track, NULL);
    if (!e) /* x0 as road.py's RoadGrid.x0: -n_before dx; both tracks the one profile */
        *out = vehicle_road_new(P[P_r0], -(double)grid.n_before * grid.dx, grid.dx, grid.n, track, track, msg, n);
    else
        snprintf(msg, n, "the road profile cannot be generated (%s)", road_error_key(e));
    free(track);
    return *out ? 0 : VEHICLE_EPARAM;
}

/* ---------------------------------------------------------------------------- the native FMU's slot */
typedef struct {
    VehicleRoad *road;
} RoadSlot;

int vehicle_slot_open(void **d, char *msg, size_t n)
{
    *d = calloc(1, sizeof(RoadSlot));
    if (!*d) {
        snprintf(msg, n, "out of memory");
        return 1;
    }
    return 0;
}

void vehicle_slot_close(void *d)
{
    if (d)
        vehicle_road_free(((RoadSlot *)d)->road);
    free(d);
}

int vehicle_slot_setup(double *V, void *d, char *msg, size_t n)
{
    RoadSlot *slot = d;
    vehicle_road_free(slot->road);
    slot->road = NULL;
    int rc = vehicle_setup(V, NULL, msg, n);
    return rc ? rc : vehicle_road_of_params(V, &slot->road, msg, n);
}

const VehicleRoad *vehicle_slot_road(const void *d)
{
    return d ? ((const RoadSlot *)d)->road : NULL;
}
