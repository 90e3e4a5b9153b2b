/* The step of the generic FMI layer (fmu_core.c): a communication step split into steps of the
 * model's dt and a shorter last one, checked before and after. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

/* ---------------------------------------------------------------------------- the step */
/* Python's float floor division h // dt (CPython's float_floor_div) */
static double floordiv(double vx, double wx)
{
    double mod = fmod(vx, wx);
    double div = (vx - mod) / wx;
    if (mod) {
        if ((wx < 0) != (mod < 0))
            div -= 1.0;
    }
    double fl;
    if (div) {
        fl = floor(div);
        if (div - fl > 0.5)
            fl += 1.0;
    } else {
        fl = copysign(0.0, vx / wx);
    }
    return fl;
}

/* TableSlave._split: h = n steps of dt, then last (0 <= last < dt) */
static void split(double h, double dt, long *n_out, double *last_out)
{
    double r = nearbyint(h / dt); /* Python's round: half to even (the default rounding mode) */
    if (r >= 1 && fabs(r * dt - h) <= STEP_TOL * h) {
        *n_out = (long)r;
        *last_out = 0.0;
        return;
    }
    double n = floordiv(h, dt);
    double last = h - n * dt;
    if (last >= dt) { /* h // dt rounded down one too many */
        n = n + 1;
        last = h - n * dt;
    }
    *n_out = (long)n;
    *last_out = last > 0.0 ? last : 0.0;
}

Status core_do_step(Instance *inst, const char *fn, double t, double h)
{
    char msg[1024] = "", a[32], b[32], what[128];
    if (core_allowed(inst, fn, MODE_STEP))
        return ST_ERROR;
    if (inst->failed) {
        core_log(inst, ST_ERROR, "%s: the step from t = %s s refused: %s; restore an earlier FMU state first", fn,
                 core_num(a, sizeof a, t), inst->reason);
        return ST_ERROR;
    }
    if (!(h > 0.0 && isfinite(h))) {
        core_log(inst, ST_ERROR, "%s: communication step %s s refused: it must be a positive finite number", fn,
                 core_num(a, sizeof a, h));
        return ST_ERROR;
    }
    double own = inst->t0 + MODEL_TIME(inst->values);
    double scale = fabs(own) > h ? fabs(own) : h;
    if (!(fabs(t - own) <= STEP_TOL * scale)) {
        core_log(inst, ST_ERROR, "%s: a step from t = %s s refused: the FMU is at t = %s s", fn, core_num(a, sizeof a, t),
                 core_num(b, sizeof b, own));
        return ST_ERROR;
    }
    if (!(h >= STEP_TOL * MODEL_STEP(inst->values)) || own + h == own) {
        /* shorter than the tolerance the communication times are matched with: it cannot advance the
         * clock the host keeps (and a step ratio of 1e-300 would break the next integration step) */
        core_log(inst, ST_ERROR, "%s: communication step %s s refused: too short to advance the FMU from t = %s s "
                 "(at least %g of the internal step %s s)", fn, core_num(a, sizeof a, h), core_num(b, sizeof b, own), STEP_TOL,
                 core_num(what, sizeof what, MODEL_STEP(inst->values)));
        return ST_ERROR;
    }
    if (!(h / MODEL_STEP(inst->values) < 1e9)) { /* (the step count is a long: 32 bits on Windows) */
        core_log(inst, ST_ERROR, "%s: communication step %s s refused: more than 1e9 internal steps of %s s", fn,
                 core_num(a, sizeof a, h), core_num(b, sizeof b, MODEL_STEP(inst->values)));
        return ST_ERROR;
    }
    long n;
    double last;
    split(h, MODEL_STEP(inst->values), &n, &last);
    /* every step takes the inputs as they are at its start, applied at this time once: the result depends
     * on their values, not on whether a host set them again or read the outputs in between (the vehicle
     * extrapolates its beam inputs from the time they were applied, issue 29) */
    if (inst->dirty || !(inst->applied_at == MODEL_TIME(inst->values))) {
        MODEL_INPUTS_SET(inst->values, inst->model);
        inst->applied_at = MODEL_TIME(inst->values);
    }
    inst->dirty = 0;
    int rc = MODEL_ADVANCE(inst->values, inst->model, n, last, msg, sizeof msg);
    if (!rc)
        rc = MODEL_EVALUATE(inst->values, inst->model, msg, sizeof msg);
    what[0] = 0;
    if (rc || !core_outputs_finite(inst)) /* the text only where a message says it (core_num() costs ~20 us) */
        snprintf(what, sizeof what, "the step from t = %s s, h = %s s", core_num(a, sizeof a, t), core_num(b, sizeof b, h));
    if (rc) {
        core_fail(inst, fn, what, msg, 1);
        inst->mode = MODE_STEP_FAILED;
        return ST_DISCARD;
    }
    if (!core_publish(inst, fn, what)) {
        inst->failed = 1;
        snprintf(inst->reason, sizeof inst->reason, "%s gave non-finite outputs", what);
        inst->mode = MODE_STEP_FAILED;
        return ST_DISCARD;
    }
    return ST_OK;
}

