/* The FMI 2.0 co-simulation entry points: argument checks and conversions over fmu_core.c, nothing
 * else (no physics, no model knowledge).  The FMI headers are fmpy's (fmpy/c-code), included from
 * there at build time. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

#define CHUNK 64 /* values converted per pass for Integer, Boolean and String calls */

/* FMI 2.0's logger is printf-like: a '%' in the text is doubled so that it prints as it is */
static void to_host(Instance *inst, Status status, const char *category, const char *message)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)inst->host_log;  /* copied at instantiation: FMI 2.0 does
                                                                       * not say the host's struct outlives it */
    char text[4096];
    size_t k = 0;
    for (const char *p = message; *p && k + 2 < sizeof text; p++) {
        if (*p == '%')
            text[k++] = '%';
        text[k++] = *p;
    }
    text[k] = 0;
    if (logger)
        logger(inst->env, inst->name, (fmi2Status)status, category, text);
}

#define INST ((Instance *)c)

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    if (!core_live(c))
        return fmi2Error;
    INST->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    if (!functions || !functions->logger)
        return NULL; /* FMI 2.0 requires the logger: nothing to report the refusal with */
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                          "logStatusError", "fmi2Instantiate: this FMU implements co-simulation only");
        return NULL;
    }
    char resources[4096];
    core_uri_to_path(fmuResourceLocation, resources, sizeof resources);
    return core_new(instanceName, fmuGUID, 2, functions->componentEnvironment, to_host,
                    (void (*)(void))functions->logger, functions->allocateMemory, functions->freeMemory,
                    loggingOn != fmi2False, resources);
}

void fmi2FreeInstance(fmi2Component c)
{
    core_free(INST);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!core_live(c))
        return fmi2Error;
    return (fmi2Status)core_setup_experiment(INST, "fmi2SetupExperiment", startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return core_live(c) ? (fmi2Status)core_enter_init(INST, "fmi2EnterInitializationMode") : fmi2Error;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return core_live(c) ? (fmi2Status)core_exit_init(INST, "fmi2ExitInitializationMode") : fmi2Error;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return core_live(c) ? (fmi2Status)core_terminate(INST, "fmi2Terminate") : fmi2Error;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    return core_live(c) ? (fmi2Status)core_reset(INST, "fmi2Reset") : fmi2Error;
}

/* ---------------------------------------------------------------------------- values */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return core_live(c) ? (fmi2Status)core_get(INST, "fmi2GetReal", 'R', vr, nvr, value) : fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return core_live(c) ? (fmi2Status)core_set(INST, "fmi2SetReal", 'R', vr, nvr, value) : fmi2Error;
}

static fmi2Status get_as(fmi2Component c, const char *fn, char type, const fmi2ValueReference vr[], size_t nvr,
                         void *values, int kind)
{
    if (!core_live(c))
        return fmi2Error;
    if (nvr && (!vr || !values)) {
        core_log(INST, ST_ERROR, "%s: NULL value references or values", fn);
        return fmi2Error;
    }
    Status worst = ST_OK;
    double buf[CHUNK];
    for (size_t k = 0; k < nvr || (k == 0 && nvr == 0); k += CHUNK) {
        size_t m = nvr - k < CHUNK ? nvr - k : CHUNK;
        Status s = core_get(INST, fn, type, vr ? vr + k : NULL, m, buf);
        worst = s > worst ? s : worst;
        for (size_t j = 0; j < m; j++) {
            if (kind == 'I')
                ((fmi2Integer *)values)[k + j] = (fmi2Integer)buf[j];
            else if (kind == 'B')
                ((fmi2Boolean *)values)[k + j] = buf[j] != 0.0 ? fmi2True : fmi2False;
            else
                ((fmi2String *)values)[k + j] = "";
        }
        if (!nvr)
            break;
    }
    return (fmi2Status)worst;
}

static fmi2Status set_as(fmi2Component c, const char *fn, char type, const fmi2ValueReference vr[], size_t nvr,
                         const void *values, int kind)
{
    if (!core_live(c))
        return fmi2Error;
    if (nvr && (!vr || !values)) {
        core_log(INST, ST_ERROR, "%s: NULL value references or values", fn);
        return fmi2Error;
    }
    Status worst = ST_OK;
    double buf[CHUNK];
    for (size_t k = 0; k < nvr || (k == 0 && nvr == 0); k += CHUNK) {
        size_t m = nvr - k < CHUNK ? nvr - k : CHUNK;
        for (size_t j = 0; j < m; j++)
            buf[j] = kind == 'I' ? (double)((const fmi2Integer *)values)[k + j]
                   : kind == 'B' ? (((const fmi2Boolean *)values)[k + j] != fmi2False)
                                 : 0.0;
        Status s = core_set(INST, fn, type, vr ? vr + k : NULL, m, buf);
        worst = s > worst ? s : worst;
        if (!nvr)
            break;
    }
    return (fmi2Status)worst;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_as(c, "fmi2GetInteger", 'I', vr, nvr, value, 'I');
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_as(c, "fmi2GetBoolean", 'B', vr, nvr, value, 'B');
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    return get_as(c, "fmi2GetString", 'S', vr, nvr, value, 'S');
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_as(c, "fmi2SetInteger", 'I', vr, nvr, value, 'I');
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_as(c, "fmi2SetBoolean", 'B', vr, nvr, value, 'B');
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    return set_as(c, "fmi2SetString", 'S', vr, nvr, value, 'S');
}

/* ---------------------------------------------------------------------------- FMU states */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return core_live(c) ? (fmi2Status)core_get_state(INST, (void **)FMUstate) : fmi2Error;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    return core_live(c) ? (fmi2Status)core_set_state(INST, FMUstate) : fmi2Error;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return core_live(c) ? (fmi2Status)core_free_state(INST, (void **)FMUstate) : fmi2Error;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    if (!c || !size)
        return fmi2Error;
    *size = core_state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    return core_live(c) ? (fmi2Status)core_serialize(INST, FMUstate, (unsigned char *)serializedState, size) : fmi2Error;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    return core_live(c) ? (fmi2Status)core_deserialize(INST, (const unsigned char *)serializedState, size, (void **)FMUstate)
             : fmi2Error;
}

/* ---------------------------------------------------------------------------- not supported */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return core_live(c) ? (fmi2Status)core_unsupported(INST, "fmi2GetDirectionalDerivative") : fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return core_live(c) ? (fmi2Status)core_unsupported(INST, "fmi2SetRealInputDerivatives") : fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return core_live(c) ? (fmi2Status)core_unsupported(INST, "fmi2GetRealOutputDerivatives") : fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return core_live(c) ? (fmi2Status)core_unsupported(INST, "fmi2CancelStep (steps are synchronous)") : fmi2Error;
}

/* ---------------------------------------------------------------------------- the step */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    return core_live(c) ? (fmi2Status)core_do_step(INST, "fmi2DoStep", currentCommunicationPoint, communicationStepSize)
             : fmi2Error;
}

static fmi2Status no_status(fmi2Component c, const char *fn)
{
    if (!core_live(c))
        return fmi2Error;
    core_log(INST, ST_DISCARD, "%s: no such status: steps are synchronous (never fmi2Pending)", fn);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s, (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (c && s == fmi2LastSuccessfulTime && value) {
        *value = INST->t0 + MODEL_TIME(INST->values);
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s, (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (c && s == fmi2Terminated && value) {
        *value = fmi2False; /* the FMU never asks to end the simulation */
        return fmi2OK;
    }
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s, (void)value;
    return no_status(c, "fmi2GetStringStatus");
}

/* ---------------------------------------------------------------------------- Model Exchange */
/* present (an importer may resolve every function of fmi2Functions.h), refused: co-simulation only */
#define ME_ONLY(name, args, ...)                                                     \
    fmi2Status name args                                                             \
    {                                                                                \
        (void)0, __VA_ARGS__;                                                        \
        return core_live(c) ? (fmi2Status)core_unsupported(INST, #name " (co-simulation only)") : fmi2Error; \
    }

ME_ONLY(fmi2EnterEventMode, (fmi2Component c), (void)0)
ME_ONLY(fmi2NewDiscreteStates, (fmi2Component c, fmi2EventInfo *fmi2eventInfo), (void)fmi2eventInfo)
ME_ONLY(fmi2EnterContinuousTimeMode, (fmi2Component c), (void)0)
ME_ONLY(fmi2CompletedIntegratorStep,
        (fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint, fmi2Boolean *enterEventMode,
         fmi2Boolean *terminateSimulation),
        (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation)
ME_ONLY(fmi2SetTime, (fmi2Component c, fmi2Real time), (void)time)
ME_ONLY(fmi2SetContinuousStates, (fmi2Component c, const fmi2Real x[], size_t nx), (void)x, (void)nx)
ME_ONLY(fmi2GetDerivatives, (fmi2Component c, fmi2Real derivatives[], size_t nx), (void)derivatives, (void)nx)
ME_ONLY(fmi2GetEventIndicators, (fmi2Component c, fmi2Real eventIndicators[], size_t ni), (void)eventIndicators,
        (void)ni)
ME_ONLY(fmi2GetContinuousStates, (fmi2Component c, fmi2Real x[], size_t nx), (void)x, (void)nx)
ME_ONLY(fmi2GetNominalsOfContinuousStates, (fmi2Component c, fmi2Real x_nominal[], size_t nx), (void)x_nominal,
        (void)nx)
