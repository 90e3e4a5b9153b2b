/* The FMI-version-independent core of a native co-simulation FMU (fmu_core.h; the step: fmu_step.c,
 * the states: fmu_states.c).  It does what cosim_common/fmi_slave.py (TableSlave) does for the pythonfmu
 * FMUs, call for call, so both FMUs of a model give the same numbers, and what pythonfmu could not (an
 * error from ExitInitializationMode, refused writes, wrong calls).  No physics, no data outside an instance. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FMU_CORE_VARIABLES /* the table of variables is compiled here */
#include "fmu_core.h"

/* the model's optional hooks (fmu_core.h) */
#ifndef MODEL_STARTS
#define MODEL_STARTS(v, d) ((void)0)
#endif
#ifndef MODEL_CLOSE
#define MODEL_CLOSE(d) ((void)0)
#endif

/* ---------------------------------------------------------------------------- life cycle */
static void start_values(Instance *inst)
{
    MODEL_INIT(inst->values, inst->model);
    for (int k = 0; k < N_VARIABLES; k++) {
        const Variable *v = &VARIABLES[k];
        if (v->causality == 'p' || v->causality == 'i')
            inst->values[v->offset] = v->start;
    }
    MODEL_STARTS(inst->values, inst->model); /* start values of the model's own (an FMU made for a design) */
    memset(inst->published, 0, sizeof inst->published);
    inst->built = inst->dirty = inst->failed = 0;
    inst->lazy_stale = LAZY_ALL;
    inst->applied_at = NAN;
    inst->reason[0] = 0;
    inst->t0 = 0.0;
    inst->mode = MODE_INSTANTIATED;
}

Instance *core_new(const char *name, const char *token, int fmi_version, void *env, LogFn log, void (*host_log)(void),
                   void *(*alloc)(size_t, size_t), void (*dealloc)(void *), int logging_on, const char *resources)
{
    /* a stand-in, to log before there is an instance */
    static const Instance blank;
    Instance tmp = blank;
    snprintf(tmp.name, sizeof tmp.name, "%s", name && *name ? name : "?");
    tmp.env = env;
    tmp.log = log;
    tmp.host_log = host_log;
    tmp.fmi_version = fmi_version;
    const char *fn = fmi_version == 2 ? "fmi2Instantiate" : "fmi3InstantiateCoSimulation";
    if (!name || !*name) {
        core_log(&tmp, ST_ERROR, "%s: the instance name is NULL or empty", fn);
        return NULL;
    }
#ifndef MODEL_OWN_TOKEN
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        core_log(&tmp, ST_ERROR, "%s: the %s '%s' is not this FMU's ('%s'): the model description and the binary "
                 "do not belong together", fn, fmi_version == 2 ? "GUID" : "instantiation token",
                 token ? token : "(NULL)", INSTANTIATION_TOKEN);
        return NULL;
    }
#endif
    if (!alloc || !dealloc) {
        core_log(&tmp, ST_ERROR, "%s: allocateMemory or freeMemory of the callback functions is NULL", fn);
        return NULL;
    }
    Instance *inst = alloc(1, sizeof(Instance));
    if (!inst) {
        core_log(&tmp, ST_ERROR, "%s: out of memory (%lu bytes)", fn, (unsigned long)sizeof(Instance));
        return NULL;
    }
    memcpy(inst, &tmp, sizeof tmp);
    inst->alloc = alloc;
    inst->dealloc = dealloc;
    inst->logging_on = logging_on;
    inst->model = NULL;
#ifdef MODEL_OPEN
    {
        char msg[1024] = "";
        if (MODEL_OPEN(&inst->model, resources ? resources : "", token ? token : "", msg, sizeof msg)) {
            core_log(&tmp, ST_ERROR, "%s: %s", fn, msg);
            dealloc(inst);
            return NULL;
        }
    }
#else
    (void)resources;
#endif
    start_values(inst);
    if (!core_live_add(inst)) {
        core_log(&tmp, ST_ERROR, "%s: more than %d instances of this FMU alive in one process", fn, CORE_LIVE_SLOTS);
        MODEL_CLOSE(inst->model);
        dealloc(inst);
        return NULL;
    }
    return inst;
}

void core_free(Instance *inst)
{
    /* only the caller that takes the instance out of the table frees it: freed twice, or not ours, nothing */
    if (!inst || !core_live_remove(inst))
        return;
    MODEL_CLOSE(inst->model);
    inst->model = NULL;
    inst->dealloc(inst);
}

Status core_allowed(Instance *inst, const char *fn, int mask)
{
    if (!core_live(inst))
        return ST_ERROR; /* nothing to log with: the wrapper says so where it can */
    if (!(inst->mode & mask)) {
        core_log(inst, ST_ERROR, "%s: not allowed in %s", fn, core_mode_name(inst->mode));
        return ST_ERROR;
    }
    return ST_OK;
}

Status core_setup_experiment(Instance *inst, const char *fn, double t0)
{
    if (core_allowed(inst, fn, MODE_INSTANTIATED))
        return ST_ERROR;
    if (!isfinite(t0)) {
        core_log(inst, ST_ERROR, "%s: start time %g s refused: it must be a finite number", fn, t0);
        return ST_ERROR;
    }
    inst->t0 = t0;
    return ST_OK;
}

Status core_enter_init(Instance *inst, const char *fn)
{
    if (core_allowed(inst, fn, MODE_INSTANTIATED))
        return ST_ERROR;
    inst->mode = MODE_INIT;
    return ST_OK;
}

Status core_terminate(Instance *inst, const char *fn)
{
    if (core_allowed(inst, fn, MODE_STEP | MODE_STEP_FAILED))
        return ST_ERROR;
    inst->mode = MODE_TERMINATED;
    return ST_OK;
}

Status core_reset(Instance *inst, const char *fn)
{
    if (core_allowed(inst, fn, MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED |
                                   MODE_ERROR))
        return ST_ERROR;
    start_values(inst);
    return ST_OK;
}

/* ---------------------------------------------------------------------------- model calls */
static int params_changed(const Instance *inst)
{
    for (int k = 0; k < N_VARIABLES; k++) {
        const Variable *v = &VARIABLES[k];
        if (v->parameter >= 0 && memcmp(&inst->values[v->offset], &inst->built_params[v->parameter], sizeof(double)))
            return 1;
    }
    return 0;
}

/* every (non-lazy) output finite */
int core_outputs_finite(const Instance *inst)
{
    for (int k = 0; k < N_VARIABLES; k++) {
        const Variable *v = &VARIABLES[k];
        if (v->causality == 'o' && !v->lazy && !isfinite(inst->values[v->offset]))
            return 0;
    }
    return 1;
}

/* the outputs (and calculated parameters) into published, if every output is finite */
int core_publish(Instance *inst, const char *fn, const char *when)
{
    int bad = 0;
    char names[256] = "";
    for (int k = 0; k < N_VARIABLES; k++) {
        const Variable *v = &VARIABLES[k];
        if (v->causality == 'o' && !v->lazy && !isfinite(inst->values[v->offset])) {
            if (bad++ < 5)
                snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s", bad > 1 ? ", " : "", v->name);
        }
    }
    if (bad) {
        core_log(inst, ST_ERROR, "%s: %s gave non-finite outputs (%d, e.g. %s); the last finite outputs are kept",
                 fn, when, bad, names);
        return 0;
    }
    for (int k = 0; k < N_VARIABLES; k++) {
        const Variable *v = &VARIABLES[k];
        if (v->published >= 0 && !v->lazy)
            inst->published[v->published] = inst->values[v->offset];
    }
    inst->lazy_stale = LAZY_ALL;
    return 1;
}

/* the lazy outputs of the current state into published (MODEL_LAZY), those of the stale groups of vr[]'s
 * lazy variables; 0, or 1 with the reason logged (the last finite values are kept) */
static int lazy_outputs(Instance *inst, const char *fn, const unsigned vr[], size_t n)
{
#ifdef MODEL_LAZY
    if (!inst->lazy_stale || !inst->built)
        return 0;
    int wants = 0;
    for (size_t k = 0; k < n; k++)
        if (vr[k] < N_VARIABLES)
            wants |= VARIABLES[vr[k]].lazy;
    int need = wants & inst->lazy_stale;
    if (!need)
        return 0;
    char msg[1024] = "";
    if (MODEL_LAZY(inst->values, inst->model, need, msg, sizeof msg)) {
        core_log(inst, ST_ERROR, "%s: %s; the last finite values are kept", fn, msg);
        return 1;
    }
    for (int k = 0; k < N_VARIABLES; k++) {
        const Variable *v = &VARIABLES[k];
        if ((v->lazy & need) && !isfinite(inst->values[v->offset])) {
            core_log(inst, ST_ERROR, "%s: %s is not finite; the last finite values are kept", fn, v->name);
            return 1;
        }
    }
    for (int k = 0; k < N_VARIABLES; k++) {
        const Variable *v = &VARIABLES[k];
        if ((v->lazy & need) && v->published >= 0)
            inst->published[v->published] = inst->values[v->offset];
    }
    inst->lazy_stale &= ~need;
#else
    (void)inst, (void)fn, (void)vr, (void)n;
#endif
    return 0;
}

/* a failure: logged, remembered (later steps are refused with it) */
void core_fail(Instance *inst, const char *fn, const char *what, const char *why, int kept)
{
    snprintf(inst->reason, sizeof inst->reason, "%s failed: %s", what, why);
    core_log(inst, ST_ERROR, "%s: %s%s", fn, inst->reason, kept ? "; the last finite outputs are kept" : "");
    inst->failed = 1;
}

/* TableSlave._initialise: the model for the current parameters (set up only if not for these
 * already), reset to t0 (the inputs kept), outputs published; ST_ERROR with the reason logged */
static Status initialise(Instance *inst, const char *fn)
{
    char msg[1024] = "";
    double inputs[N_VARIABLES];
    inst->failed = 0;
    inst->reason[0] = 0;
    if (!inst->built || params_changed(inst)) {
        inst->built = 0;
        if (MODEL_SETUP(inst->values, inst->model, msg, sizeof msg)) {
            core_fail(inst, fn, "initialisation", msg, 0);
            return ST_ERROR;
        }
        for (int k = 0; k < N_VARIABLES; k++)
            if (VARIABLES[k].parameter >= 0)
                inst->built_params[VARIABLES[k].parameter] = inst->values[VARIABLES[k].offset];
        inst->built = 1;
    }
    for (int k = 0; k < N_VARIABLES; k++)
        if (VARIABLES[k].causality == 'i')
            inputs[k] = inst->values[VARIABLES[k].offset];
    int rc = MODEL_RESET(inst->values, inst->model, msg, sizeof msg);
    for (int k = 0; k < N_VARIABLES; k++)
        if (VARIABLES[k].causality == 'i')
            inst->values[VARIABLES[k].offset] = inputs[k];
    if (rc) {
        core_fail(inst, fn, "initialisation", msg, 0);
        return ST_ERROR;
    }
    if (!core_publish(inst, fn, "initialisation")) {
        core_fail(inst, fn, "initialisation", "non-finite outputs", 0);
        return ST_ERROR;
    }
    inst->dirty = 1; /* the inputs are applied at the next get or step, as TableSlave does */
    return ST_OK;
}

Status core_exit_init(Instance *inst, const char *fn)
{
    if (core_allowed(inst, fn, MODE_INIT))
        return ST_ERROR;
    if (initialise(inst, fn)) {
        inst->mode = MODE_ERROR;
        return ST_ERROR;
    }
    inst->mode = MODE_STEP;
    return ST_OK;
}

/* direct feedthrough: the new inputs evaluated at the current time */
static Status refresh(Instance *inst, const char *fn)
{
    char msg[1024] = "", t[32], what[96];
    inst->dirty = 0;
    MODEL_INPUTS_SET(inst->values, inst->model);
    inst->applied_at = MODEL_TIME(inst->values);
    if (MODEL_EVALUATE(inst->values, inst->model, msg, sizeof msg)) {
        snprintf(what, sizeof what, "evaluating the new inputs at t = %s s",
                 core_num(t, sizeof t, inst->t0 + MODEL_TIME(inst->values)));
        core_fail(inst, fn, what, msg, 1);
        return ST_ERROR;
    }
    if (!core_publish(inst, fn, "evaluating the new inputs")) {
        inst->failed = 1;
        snprintf(inst->reason, sizeof inst->reason, "evaluating the new inputs gave non-finite outputs");
        return ST_ERROR;
    }
    return ST_OK;
}

static const char *type_name(Instance *inst, char type)
{
    switch (type) {
    case 'R': return inst->fmi_version == 2 ? "Real" : "Float64";
    case 'B': return "Boolean";
    case 'I': return inst->fmi_version == 2 ? "Integer" : "Int32";
    case 'S': return "String";
    default: return "variable of the requested type";
    }
}

static int check_vr(Instance *inst, const char *fn, char type, unsigned vr)
{
    if (vr >= N_VARIABLES) {
        core_log(inst, ST_ERROR, "%s: value reference %u is not a variable of this FMU (0..%d)", fn, vr,
                 N_VARIABLES - 1);
        return 0;
    }
    if (VARIABLES[vr].type != type) {
        core_log(inst, ST_ERROR, "%s: value reference %u (%s) is not a %s variable", fn, vr, VARIABLES[vr].name,
                 type_name(inst, type));
        return 0;
    }
    return 1;
}

Status core_get(Instance *inst, const char *fn, char type, const unsigned vr[], size_t n, double out[])
{
    if (core_allowed(inst, fn, MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED |
                                   MODE_ERROR))
        return ST_ERROR;
    if (n && (!vr || !out)) {
        core_log(inst, ST_ERROR, "%s: NULL value references or values", fn);
        return ST_ERROR;
    }
    Status status = ST_OK;
    if (inst->mode == MODE_INIT) {
        /* outputs read in Initialization Mode are the ones initialisation gives */
        int wants = 0;
        for (size_t k = 0; k < n; k++)
            if (vr[k] < N_VARIABLES && VARIABLES[vr[k]].published >= 0)
                wants = 1;
        if (wants && (!inst->built || params_changed(inst)) && initialise(inst, fn))
            status = ST_ERROR;
    }
    if (type == 'R' && inst->dirty && inst->built && !inst->failed && (inst->mode & (MODE_INIT | MODE_STEP))
        && refresh(inst, fn))
        status = ST_ERROR;
    if (type == 'R' && inst->mode != MODE_INSTANTIATED && !inst->failed && lazy_outputs(inst, fn, vr, n))
        status = ST_ERROR;
    for (size_t k = 0; k < n; k++) {
        if (!check_vr(inst, fn, type, vr[k])) {
            out[k] = 0.0;
            status = ST_ERROR;
            continue;
        }
        const Variable *v = &VARIABLES[vr[k]];
        if (v->published >= 0) {
            if (inst->mode == MODE_INSTANTIATED) {
                core_log(inst, ST_ERROR, "%s: %s has no value before initialisation", fn, v->name);
                status = ST_ERROR;
            }
            out[k] = inst->published[v->published];
        } else {
            out[k] = inst->values[v->offset];
        }
    }
    return status;
}

Status core_set(Instance *inst, const char *fn, char type, const unsigned vr[], size_t n, const double in[])
{
    char a[32], b[32];
    if (core_allowed(inst, fn, MODE_INSTANTIATED | MODE_INIT | MODE_STEP))
        return ST_ERROR;
    if (n && (!vr || !in)) {
        core_log(inst, ST_ERROR, "%s: NULL value references or values", fn);
        return ST_ERROR;
    }
    Status status = ST_OK;
    for (size_t k = 0; k < n; k++) {
        if (!check_vr(inst, fn, type, vr[k])) {
            status = ST_ERROR;
            continue;
        }
        const Variable *v = &VARIABLES[vr[k]];
        double x = type == 'B' ? (in[k] != 0.0 ? 1.0 : 0.0) : in[k];
        if (v->causality == 'i') {
            /* only a new value is news (it makes the outputs read next be evaluated again): a result
             * depends on the inputs' values, not on how often a host sets them (issue 29: a host
             * setting unchanged values every step moved the vehicle's trajectory by 7.7e-12) */
            if (memcmp(&inst->values[v->offset], &x, sizeof x) != 0) {
                inst->values[v->offset] = x;
                inst->dirty = 1;
            }
        } else if (v->causality == 'p') {
#ifdef MODEL_SET_CHECK
            char why[1024] = "";
            if ((inst->mode & (MODE_INSTANTIATED | MODE_INIT)) &&
                MODEL_SET_CHECK(inst->values, inst->model, vr[k], x, why, sizeof why)) {
                core_log(inst, ST_ERROR, "%s: %s", fn, why);
                status = ST_ERROR;
                continue;
            }
#endif
            if (inst->mode & (MODE_INSTANTIATED | MODE_INIT)) {
                inst->values[v->offset] = x;
            } else {
                core_log(inst, ST_ERROR, "%s: parameter %s is fixed: it cannot be set after initialisation (to %s); "
                         "refused, it keeps the value the model runs with, %s", fn, v->name, core_num(a, sizeof a, x),
                         core_num(b, sizeof b, inst->values[v->offset]));
                status = ST_ERROR;
            }
        } else {
            core_log(inst, ST_ERROR, "%s: %s is %s: it cannot be set (to %s); refused", fn, v->name,
                     v->causality == 'o' ? "an output" : "a calculated parameter", core_num(a, sizeof a, x));
            status = ST_ERROR;
        }
    }
    return status;
}

Status core_unsupported(Instance *inst, const char *fn)
{
    core_log(inst, ST_ERROR, "%s: not supported by this FMU (a co-simulation FMU without event mode, clocks, "
             "derivatives or arrays)", fn);
    return ST_ERROR;
}
