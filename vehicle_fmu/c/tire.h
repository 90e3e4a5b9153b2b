/* The flexible-roller tire (docs/model.md §3): contact on a piecewise-flat surface and calibration.
 * The C form of vehicle_fmu/chord.py, tread.py and tire.py, operation for operation.  No FMI here.
 *
 * A tire is an array of TIRE_N doubles indexed by T_<NAME> (vehicle_fmu/layout.py TIRE_FIELDS,
 * generated into vehicle_generated.h).  Segments: nseg x (lo, hi, w, wdot) in patch coordinates;
 * gaps: ngap x (lo, hi, za, zb, wa, va, wb, vb) (see FlexibleRollerTire._tread_force); road pieces (ramps):
 * nramp x (lo, hi, wa, g), at most NRAMP_MAX (vehicle_fmu/layout.py). */
#ifndef VEHICLE_TIRE_H
#define VEHICLE_TIRE_H

#include <stddef.h>

#include "vehicle_generated.h"

#define NGAP_MAX (NSEG_MAX - 1)

/* ramp_prep (tread_road.c): what the tread force needs of the road pieces independent of the compression,
 * once per contact: a row of TIRE_PREP_N per piece (tread_road.py's rows), then M and top: TIRE_PREP_N nramp + 2
 * doubles */
#define TIRE_PREP_N 7
#define TIRE_PREP_SIZE (TIRE_PREP_N * NRAMP_MAX + 2)
void tire_ramp_prep(double r0, int nramp, const double *ramps, double *prep);
/* road_load (tread_road.c): *Q, *dQ with the road pieces' loads added, d = c - f_b, dDelta/dt = e0 (the
 * deck at rest), loaded where Delta > emin */
void tire_road_load(const double *tire, double d, double e0, double emin, int nramp, const double *ramps,
                    const double *prep, double *Q, double *dQ);

/* _tread_force: res = (F, dF_dd, f, a, df_dd, da_dd); out/dout (nseg), gout/dgout (2 ngap); ramps: nramp x
 * (lo, hi, wa, g), sloped road pieces on the decks (elevation wa + g (xi - lo), at rest); prep: their
 * ramp_prep (NULL: computed here) */
void tire_tread_force(const double *tire, double c, double ydot_w, int nseg, const double *segs, int ngap,
                      const double *gaps, int nramp, const double *ramps, double *prep, double res[6], double *out,
                      double *dout, double *gout, double *dgout);

/* FlexibleRollerTire.contact: res = (F, f_b, a) and 0, or on failure res = (lo, hi, x) and TIRE_ENOROOT */
#define TIRE_ENOROOT 2
int tire_contact(const double *tire, double y_w, double ydot_w, int nseg, const double *segs, int ngap,
                 const double *gaps, int nramp, const double *ramps, double f_b_guess, double res[3], double *out,
                 double *gout);

/* FlexibleRollerTire.__init__: the calibrated constants of a tire with static load F_static, lumped
 * stiffness K_T and damping C_T, radius r0, static half-length a_s and the switches.  Returns 0, or
 * TIRE_EPARAM (a_s gives a tread softer than K_T: *bad_param = P_a_s, rule in msg) or TIRE_ECALIB
 * (a root search failed: msg says why, as scipy's brentq would). */
#define TIRE_EPARAM 3
#define TIRE_ECALIB 4
int tire_calibrate(double *tire, double F_static, double K_T, double C_T, double r0, double a_s, int belt,
                   int patch_variable, double bridging, int patch_supported, int *bad_param, char *msg, size_t n);

#endif
