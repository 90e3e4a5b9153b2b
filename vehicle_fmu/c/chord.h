/* Circle geometry of the tread (vehicle_fmu/chord.py): where a line lies above the circle cap, the
 * elementary integrals over it, the flat-ground tread force.  No FMI here. */
#ifndef VEHICLE_CHORD_H
#define VEHICLE_CHORD_H

/* line_span: where the line A + g xi lies above h(xi): iv = (lo, hi) and 1, or 0 (None) */
int chord_line_span(double r0, double A, double g, double iv[2]);
/* _line_interval: where the line A + g xi lies above h(xi) = r0 - sqrt(r0^2 - xi^2), |xi| <= r0:
 * iv = (lo, hi, dlo/dA, dhi/dA) and 1, or 0 (None) */
int chord_line_interval(double r0, double A, double g, double iv[4]);
/* line_cap_max: the largest value on [lo, hi] of the line base + g (xi - origin) minus the cap */
double chord_line_cap_max(double r0, double base, double g, double origin, double lo, double hi);
/* line_contact: res = (length of {xi in [lo, hi]: A + g xi > h(xi)}, its derivative by A) and 1, or 0 */
int chord_line_contact(double r0, double A, double g, double lo, double hi, double res[2]);
/* _S: integral of sqrt(r0^2 - xi^2) from 0 to x (r2 = r0^2) */
double chord_S(double r2, double r0, double x);
/* S_of: chord_S with sq = sqrt(r2 - x^2) known (the same bits) */
double chord_S_of(double r2, double r0, double x, double sq);
/* _T: integral of xi sqrt(r0^2 - xi^2) from 0 to x, minus its value at 0 */
double chord_T(double r2, double x);
/* half_chord */
double chord_half(double r0, double e);
/* _flat_tread: flat-ground tread force per unit K_tr, F(f) / K_tr, and dF/df / K_tr (variable patch) */
void chord_flat_tread(double r0, double f, double *F, double *dF);

#endif
