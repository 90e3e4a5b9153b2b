/* The FMI 3.0 co-simulation entry points: argument checks and conversions over fmu_core.c, nothing
 * else.  Scalar variables only (the FMI 2.0 FMU's names and value references), no event mode, no
 * early return, no intermediate update, no clocks: every other function is present and refuses with a
 * message.  The FMI headers are fmpy's (fmpy/c-code), included from there at build time. */
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

#define CHUNK 64 /* values converted per pass for Boolean and Int32 calls */

static void to_host(Instance *inst, Status status, const char *category, const char *message)
{
    fmi3LogMessageCallback f = (fmi3LogMessageCallback)inst->host_log;
    if (f)
        f(inst->env, (fmi3Status)status, category, message);
}

#define INST ((Instance *)instance)
#define CHECK_INSTANCE \
    if (!core_live(instance)) \
        return fmi3Error;

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)nCategories, (void)categories;
    CHECK_INSTANCE
    INST->logging_on = loggingOn;
    return fmi3OK;
}

static void *calloc_(size_t n, size_t size)
{
    return calloc(n, size);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)visible, (void)earlyReturnAllowed, (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       eventModeUsed ? "fmi3InstantiateCoSimulation: this FMU has no event mode (hasEventMode=false)"
                                     : "fmi3InstantiateCoSimulation: this FMU provides no intermediate update");
        return NULL;
    }
    return core_new(instanceName, instantiationToken, 3, instanceEnvironment, to_host, (void (*)(void))logMessage,
                    calloc_, free, loggingOn, resourcePath);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU implements co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU implements co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    core_free(INST);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    CHECK_INSTANCE
    const char *fn = "fmi3EnterInitializationMode";
    if (core_setup_experiment(INST, fn, startTime))
        return fmi3Error;
    return (fmi3Status)core_enter_init(INST, fn);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    CHECK_INSTANCE
    return (fmi3Status)core_exit_init(INST, "fmi3ExitInitializationMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    CHECK_INSTANCE
    return (fmi3Status)core_terminate(INST, "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    CHECK_INSTANCE
    return (fmi3Status)core_reset(INST, "fmi3Reset");
}

/* ---------------------------------------------------------------------------- values */
static int scalars(fmi3Instance instance, const char *fn, size_t nvr, size_t nValues)
{
    if (nvr != nValues) {
        core_log(INST, ST_ERROR, "%s: %lu values for %lu value references: every variable of this FMU is a scalar",
                 fn, (unsigned long)nValues, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

/* the independent variable "time" FMI 3.0 requires: the value reference after the table's rows */
#define TIME_VR N_VARIABLES

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    const char *fn = "fmi3GetFloat64";
    CHECK_INSTANCE
    if (!scalars(instance, fn, nvr, nValues))
        return fmi3Error;
    size_t k = 0;
    while (vr && k < nvr && vr[k] != TIME_VR)
        k++;
    if (k == nvr || !vr || !values) /* no "time": one call (which refuses NULL arrays, with a message) */
        return (fmi3Status)core_get(INST, fn, 'R', vr, nvr, values);
    Status worst = core_allowed(INST, fn, MODE_INIT | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED | MODE_ERROR);
    if (worst) {
        for (k = 0; k < nvr; k++)
            values[k] = 0.0;
        return (fmi3Status)worst;
    }
    for (k = 0; k < nvr; k++) { /* every value written, as core_get does (0.0 for a refused one) */
        Status s = ST_OK;
        if (vr[k] == TIME_VR)
            values[k] = INST->t0 + MODEL_TIME(INST->values);
        else
            s = core_get(INST, fn, 'R', vr + k, 1, values + k);
        worst = s > worst ? s : worst;
    }
    return (fmi3Status)worst;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    CHECK_INSTANCE
    if (!scalars(instance, "fmi3SetFloat64", nvr, nValues))
        return fmi3Error;
    return (fmi3Status)core_set(INST, "fmi3SetFloat64", 'R', vr, nvr, values);
}

/* Boolean, Int32 and the types without variables, through doubles */
static fmi3Status get_as(fmi3Instance instance, const char *fn, char type, const fmi3ValueReference vr[], size_t nvr,
                         void *values, size_t nValues)
{
    CHECK_INSTANCE
    if (!scalars(instance, fn, nvr, nValues))
        return fmi3Error;
    if (nvr && (!vr || !values)) {
        core_log(INST, ST_ERROR, "%s: NULL value references or values", fn);
        return fmi3Error;
    }
    Status worst = ST_OK;
    double buf[CHUNK];
    for (size_t k = 0; k < nvr; k += CHUNK) {
        size_t m = nvr - k < CHUNK ? nvr - k : CHUNK;
        Status s = core_get(INST, fn, type, vr + k, m, buf);
        worst = s > worst ? s : worst;
        for (size_t j = 0; j < m; j++) {
            if (type == 'B')
                ((fmi3Boolean *)values)[k + j] = buf[j] != 0.0;
            else if (type == 'I')
                ((fmi3Int32 *)values)[k + j] = (fmi3Int32)buf[j];
        }
    }
    return (fmi3Status)worst;
}

static fmi3Status set_as(fmi3Instance instance, const char *fn, char type, const fmi3ValueReference vr[], size_t nvr,
                         const void *values, size_t nValues)
{
    CHECK_INSTANCE
    if (!scalars(instance, fn, nvr, nValues))
        return fmi3Error;
    if (nvr && (!vr || !values)) {
        core_log(INST, ST_ERROR, "%s: NULL value references or values", fn);
        return fmi3Error;
    }
    Status worst = ST_OK;
    double buf[CHUNK];
    for (size_t k = 0; k < nvr; k += CHUNK) {
        size_t m = nvr - k < CHUNK ? nvr - k : CHUNK;
        for (size_t j = 0; j < m; j++)
            buf[j] = type == 'B' ? (double)(((const fmi3Boolean *)values)[k + j] != 0)
                   : type == 'I' ? (double)((const fmi3Int32 *)values)[k + j]
                                 : 0.0;
        Status s = core_set(INST, fn, type, vr + k, m, buf);
        worst = s > worst ? s : worst;
    }
    return (fmi3Status)worst;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    return get_as(instance, "fmi3GetBoolean", 'B', vr, nvr, values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    return set_as(instance, "fmi3SetBoolean", 'B', vr, nvr, values, nValues);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues)
{
    return get_as(instance, "fmi3GetInt32", 'I', vr, nvr, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues)
{
    return set_as(instance, "fmi3SetInt32", 'I', vr, nvr, values, nValues);
}

/* the types this FMU has no variables of: any value reference is refused ('-' matches no variable) */
#define NO_VARIABLES(T, CT)                                                                                          \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CT values[],             \
                          size_t nValues)                                                                            \
    {                                                                                                                \
        return get_as(instance, "fmi3Get" #T, '-', vr, nvr, values, nValues);                                        \
    }                                                                                                                \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const CT values[],       \
                          size_t nValues)                                                                            \
    {                                                                                                                \
        return set_as(instance, "fmi3Set" #T, '-', vr, nvr, values, nValues);                                        \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    return get_as(instance, "fmi3GetBinary", '-', vr, nvr, values, nValues);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    return set_as(instance, "fmi3SetBinary", '-', vr, nvr, values, nValues);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    return get_as(instance, "fmi3GetClock", '-', vr, nvr, values, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    return set_as(instance, "fmi3SetClock", '-', vr, nvr, values, nvr);
}

/* ---------------------------------------------------------------------------- FMU states */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    CHECK_INSTANCE
    return (fmi3Status)core_get_state(INST, (void **)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    CHECK_INSTANCE
    return (fmi3Status)core_set_state(INST, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    CHECK_INSTANCE
    return (fmi3Status)core_free_state(INST, (void **)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    (void)FMUState;
    CHECK_INSTANCE
    if (!size)
        return fmi3Error;
    *size = core_state_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    CHECK_INSTANCE
    return (fmi3Status)core_serialize(INST, FMUState, (unsigned char *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    CHECK_INSTANCE
    return (fmi3Status)core_deserialize(INST, (const unsigned char *)serializedState, size, (void **)FMUState);
}

/* ---------------------------------------------------------------------------- the step */
fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    CHECK_INSTANCE
    core_log(INST, ST_ERROR, "fmi3EnterStepMode: not allowed: without event mode the FMU is in Step Mode after "
             "fmi3ExitInitializationMode");
    return fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_INSTANCE
    Status s = core_do_step(INST, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded)
        *eventHandlingNeeded = false;
    if (terminateSimulation)
        *terminateSimulation = false;
    if (earlyReturn)
        *earlyReturn = false;
    if (lastSuccessfulTime)
        *lastSuccessfulTime = INST->t0 + MODEL_TIME(INST->values);
    return (fmi3Status)s;
}
