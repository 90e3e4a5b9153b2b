/* The 7-DOF vehicle on four flexible-roller tires (docs/model.md §2-§5): setup from the parameters,
 * contact, Zhai steps of any length.  vehicle_fmu/assembly.py, python_backend.py and model.py in C.
 *
 * A vehicle is one array of V_SIZE doubles (layout: vehicle_fmu/layout.py, generated into
 * vehicle_generated.h); the caller owns it, so any number of vehicles share nothing.  Write the
 * parameters into V + V_PARAMS, call vehicle_setup, vehicle_reset; write beam inputs into V_BY,
 * V_BV and call vehicle_beams_set; vehicle_evaluate, vehicle_advance_span.  No FMI, no Python.
 *
 * The road profile under the decks (issue 28) is not in the array (its size is the road's): a
 * VehicleRoad, made by vehicle_road_new and freed by vehicle_road_free, is passed to the functions that
 * evaluate the contact (NULL: flat decks, today's code path).  It is a parameter, not state: saving and
 * restoring the array (an FMU state) leaves it alone, and one road may serve any number of vehicles.
 *
 * Return codes: 0, or one of: */
#ifndef VEHICLE_H
#define VEHICLE_H

#include <stddef.h>

#include "vehicle_generated.h"

#define VEHICLE_ENONFINITE 1 /* non-finite contact force (tire in V_ERR_TIRE, time in V_ERR_T) */
#define VEHICLE_ENOROOT 2    /* belt Newton did not converge (bracket V_ERR_LO..V_ERR_HI) */
#define VEHICLE_EPARAM 3     /* a parameter out of range (message names it and the range) */
#define VEHICLE_ECALIB 4     /* the tires cannot be calibrated (message says why) */
#define VEHICLE_EARG 5       /* an argument out of range (a step length) */

/* The road profile: elevation [m] of the left (FL, RL) and right (FR, RR) wheel tracks on the grid
 * z_j = x0 + j dx, j = 0 .. n-1, linear between grid points, 0 outside the grid and over the joint */
typedef struct {
    double x0, dx; /* first grid point, spacing [m] */
    long n;        /* grid points (>= 2) */
    double *track[2]; /* left, right: n values each (owned by the road) */
    double *slope[2]; /* their slopes per cell, (v[j+1] - v[j]) / dx: n - 1 values each */
    double inv_dx;    /* 1 / dx: the first guess of a grid cell (road_deck.c's road_cell) */
    double *grid;     /* the grid points x0 + j dx, j = 0 .. n - 1 (as the contact computed them) */
    int levels;       /* range-maximum levels, min(ROAD_LEVELS, floor(log2 n)) */
    double *sloped[2]; /* the cells before j with a slope != 0, j = 0 .. n - 1: n values each */
    int rough;         /* 1 if a cell of either track is sloped (a level road is the flat decks') */
    int same_tracks;   /* 1 if both tracks have the same values, bit for bit (vehicle.c's same_as_left) */
    double *upper[2][ROAD_LEVELS]; /* level k: the largest of v[j .. j + 2^(k+1) - 1], n - 2^(k+1) + 1 each
                                    * (ROAD_LEVELS: vehicle_fmu/layout.py) */
} VehicleRoad;

/* A copy of the profile (left, right: n values each) for tires of free radius r0; NULL and a message
 * naming the argument if a value is not finite, dx <= 0 or too fine (more than NRAMP_MAX pieces under a
 * tire: dx >= 2 r0 / (NRAMP_MAX - 4)), n < 2; NULL and "out of memory" if the allocation fails. */
VehicleRoad *vehicle_road_new(double r0, double x0, double dx, long n, const double *left, const double *right,
                              char *msg, size_t len);
void vehicle_road_free(VehicleRoad *road);

/* The road of the parameters (RoadParams, road_params.c): whether it is rough (a class, or custom with
 * Gd(n0) > 0); *out the profile of cosim_common/c/road.c (NULL for a flat road), to be freed with
 * vehicle_road_free; 0, or VEHICLE_EPARAM and a message (out of memory) */
int vehicle_road_rough(const double *P);
int vehicle_road_of_params(const double *V, VehicleRoad **out, char *msg, size_t n);
/* The native FMU's per-instance data (fmu_build/native_models.py's hooks): a slot for the road of the
 * parameters, made at instantiation, remade by vehicle_slot_setup (vehicle_setup, then the road) */
int vehicle_slot_open(void **d, char *msg, size_t n);
void vehicle_slot_close(void *d);
int vehicle_slot_setup(double *V, void *d, char *msg, size_t n);
const VehicleRoad *vehicle_slot_road(const void *d);

/* A blank array of this layout (zeros, the layout version) */
void vehicle_init(double *V);
/* Check the parameters (ranges, then the cross-field conditions) and derive every constant; on
 * VEHICLE_EPARAM *bad (may be NULL) is the parameter's index P_<name>.  msg receives the reason. */
int vehicle_setup(double *V, int *bad, char *msg, size_t n);
/* Static equilibrium on flat rigid ground at t = 0, beam inputs zero, contact evaluated */
int vehicle_reset(double *V, const VehicleRoad *road, char *msg, size_t n);
/* The beam inputs V_BY, V_BV were written at the current time */
void vehicle_beams_set(double *V);
/* The contact at the current time, if out of date */
int vehicle_evaluate(double *V, const VehicleRoad *road, char *msg, size_t n);
/* n internal steps of dt */
int vehicle_advance(double *V, const VehicleRoad *road, long n, char *msg, size_t len);
/* n steps of dt, then one of last (0 <= last <= dt), Zhai with the step ratio (PythonBackend.advance_span) */
int vehicle_advance_span(double *V, const VehicleRoad *road, long n, double last, char *msg, size_t len);
/* time since reset: n_steps dt + the compensated sum of the other steps [s] */
double vehicle_time(const double *V);
/* internal step [s] */
double vehicle_step(const double *V);
/* Whether an array restored from bytes (a deserialised FMU state) is one this model can step: its
 * structure (segments, beam indices, step) within the model's bounds; 1 and a message if not. */
int vehicle_state_check(const double *V, char *msg, size_t n);
/* the contact of the four tires and the accelerations at time t */
int vehicle_contact(double *V, const VehicleRoad *road, double t);
/* the message of a contact error code (after vehicle_contact, _evaluate, _advance) */
void vehicle_error_text(const double *V, int rc, char *msg, size_t n);
/* one tire: res = (F, f_b, a), row (5) its force on each centre beam (PythonBackend.tire) */
int vehicle_tire(double *V, const VehicleRoad *road, int w, double zk, double y_w, double ydot_w, const double *by, const double *bv,
                 double tau, double f_b_guess, double res[3], double *row);
/* the segments, gaps and road pieces under tire w at zk (PythonBackend.surface_of; road NULL: surface); c =
 * y_Ts - y_w keeps only the pieces the tread can reach (NAN: all within the patch):
 * segs NSEG_MAX x 4, tags NSEG_MAX, gaps NGAP_MAX x 8, gtags 2 NGAP_MAX, ramps NRAMP_MAX x 4 */
void vehicle_surface(const double *V, const VehicleRoad *road, int w, double zk, const double *by, const double *bv,
                     double tau, double c, int *nseg, double *segs, int *tags, int *ngap, double *gaps, int *gtags, int *nramp,
                     double *ramps);
/* a double as Python's repr() writes it (for messages identical to the Python checks') */
void vehicle_repr(double x, char *out, size_t n);

#endif
