/* The joint's reduced modal model for the native FMU (mbej_fmu/stepper.py ModalStepper in C): the basis
 * of one joint design read from the FMU's resources (mbej_fmu/basis_file.py writes it), the rows under
 * the wheels at any lateral path (Hermite shape functions), the exact steps of any length, the outputs
 * (under the wheels, at the monitor point, the weld moments and stresses, the bearing forces).
 *
 * An instance is one array of J_SIZE doubles (layout: mbej_fmu/layout.py, generated into
 * joint_generated.h: parameters, inputs, outputs, state) and a Joint (the basis and what the model
 * derives from the array: never part of an FMU state, remade when the array names other wheel paths,
 * another monitor point or step).  The steps and output rows are mbej_fmu/c/kernel.c's, the compiled
 * kernel of the Python stepper.  No FMI, no Python.  Functions return 0, or 1 with a message. */
#ifndef MBEJ_JOINT_H
#define MBEJ_JOINT_H

#include <stddef.h>

#include "joint_generated.h"

/* the basis of the FMU (resources/BASIS_FILE) read and checked against the instantiation token */
int joint_open(void **joint, const char *resources, const char *token, char *msg, size_t n);
void joint_close(void *joint);
/* a blank array of this layout; the start values of the FMU's design (after the table's) */
void joint_init(double *v, void *joint);
void joint_starts(double *v, void *joint);
/* 1 (and why) if the parameter of value reference vr may not take the value x: a fixed one */
int joint_set_check(const double *v, void *joint, unsigned vr, double x, char *msg, size_t n);
/* the parameters checked and the rows made for them and the wheel paths */
int joint_setup(double *v, void *joint, char *msg, size_t n);
/* rest at t = 0 (the static equilibrium of the self-weight), outputs zero */
int joint_reset(double *v, void *joint, char *msg, size_t n);
void joint_inputs_set(double *v, void *joint);
/* the outputs of the current state at the current wheel paths (a new path checked and applied) */
int joint_evaluate(double *v, void *joint, char *msg, size_t n);
/* n steps of dt and one of last (0 <= last < dt): exactly, under the forces held over them */
int joint_advance(double *v, void *joint, long n, double last, char *msg, size_t len);
/* the lazy outputs of the current state, of the groups asked for (mbej_fmu/layout.py LAZY_GROUP): 1 the
 * weld moments and stresses, 2 the bearing forces */
int joint_lazy(double *v, void *joint, int groups, char *msg, size_t n);
double joint_time(const double *v);
double joint_step(const double *v);
/* whether an array restored from bytes belongs to this basis and can be stepped */
int joint_state_check(const double *v, void *joint, char *msg, size_t n);

#endif
