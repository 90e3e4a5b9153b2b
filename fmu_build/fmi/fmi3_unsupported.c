/* The FMI 3.0 functions a co-simulation FMU of ours does not have (event mode, directional derivatives,
 * configuration mode, clocks, model exchange): each present, each refusing with a message
 * (fmi3_functions.c has the rest). */
#include <stdio.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

#define INST ((Instance *)instance)
#define CHECK_INSTANCE \
    if (!core_live(instance)) \
        return fmi3Error;

/* ---------------------------------------------------------------------------- not supported */
#define UNSUPPORTED(name, args, ...)                  \
    fmi3Status name args                              \
    {                                                 \
        (void)0, __VA_ARGS__;                         \
        CHECK_INSTANCE                                \
        return (fmi3Status)core_unsupported(INST, #name); \
    }

UNSUPPORTED(fmi3EnterEventMode, (fmi3Instance instance), (void)0)
UNSUPPORTED(fmi3GetNumberOfVariableDependencies,
            (fmi3Instance instance, fmi3ValueReference valueReference, size_t *nDependencies),
            (void)valueReference, (void)nDependencies)
UNSUPPORTED(fmi3GetVariableDependencies,
            (fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
             fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
             fmi3DependencyKind dependencyKinds[], size_t nDependencies),
            (void)dependent, (void)elementIndicesOfDependent, (void)independents, (void)elementIndicesOfIndependents,
            (void)dependencyKinds, (void)nDependencies)
UNSUPPORTED(fmi3GetDirectionalDerivative,
            (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
             const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
             fmi3Float64 sensitivity[], size_t nSensitivity),
            (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity,
            (void)nSensitivity)
UNSUPPORTED(fmi3GetAdjointDerivative,
            (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
             const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
             fmi3Float64 sensitivity[], size_t nSensitivity),
            (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity,
            (void)nSensitivity)
UNSUPPORTED(fmi3EnterConfigurationMode, (fmi3Instance instance), (void)0)
UNSUPPORTED(fmi3ExitConfigurationMode, (fmi3Instance instance), (void)0)
UNSUPPORTED(fmi3GetIntervalDecimal,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
             fmi3IntervalQualifier qualifiers[]),
            (void)vr, (void)nvr, (void)intervals, (void)qualifiers)
UNSUPPORTED(fmi3GetIntervalFraction,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
             fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]),
            (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers)
UNSUPPORTED(fmi3GetShiftDecimal,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]),
            (void)vr, (void)nvr, (void)shifts)
UNSUPPORTED(fmi3GetShiftFraction,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
             fmi3UInt64 resolutions[]),
            (void)vr, (void)nvr, (void)counters, (void)resolutions)
UNSUPPORTED(fmi3SetIntervalDecimal,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 intervals[]),
            (void)vr, (void)nvr, (void)intervals)
UNSUPPORTED(fmi3SetIntervalFraction,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
             const fmi3UInt64 resolutions[]),
            (void)vr, (void)nvr, (void)counters, (void)resolutions)
UNSUPPORTED(fmi3SetShiftDecimal,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]),
            (void)vr, (void)nvr, (void)shifts)
UNSUPPORTED(fmi3SetShiftFraction,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
             const fmi3UInt64 resolutions[]),
            (void)vr, (void)nvr, (void)counters, (void)resolutions)
UNSUPPORTED(fmi3EvaluateDiscreteStates, (fmi3Instance instance), (void)0)
UNSUPPORTED(fmi3UpdateDiscreteStates,
            (fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,
             fmi3Boolean *nominalsOfContinuousStatesChanged, fmi3Boolean *valuesOfContinuousStatesChanged,
             fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime),
            (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged,
            (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime)
UNSUPPORTED(fmi3EnterContinuousTimeMode, (fmi3Instance instance), (void)0)
UNSUPPORTED(fmi3CompletedIntegratorStep,
            (fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *enterEventMode,
             fmi3Boolean *terminateSimulation),
            (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation)
UNSUPPORTED(fmi3SetTime, (fmi3Instance instance, fmi3Float64 time), (void)time)
UNSUPPORTED(fmi3SetContinuousStates,
            (fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates),
            (void)continuousStates, (void)nContinuousStates)
UNSUPPORTED(fmi3GetContinuousStateDerivatives,
            (fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates),
            (void)derivatives, (void)nContinuousStates)
UNSUPPORTED(fmi3GetEventIndicators, (fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators),
            (void)eventIndicators, (void)nEventIndicators)
UNSUPPORTED(fmi3GetContinuousStates, (fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates),
            (void)continuousStates, (void)nContinuousStates)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates,
            (fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates),
            (void)nominals, (void)nContinuousStates)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, (fmi3Instance instance, size_t *nEventIndicators),
            (void)nEventIndicators)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, (fmi3Instance instance, size_t *nContinuousStates),
            (void)nContinuousStates)
UNSUPPORTED(fmi3GetOutputDerivatives,
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
             fmi3Float64 values[], size_t nValues),
            (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues)
UNSUPPORTED(fmi3ActivateModelPartition,
            (fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime),
            (void)clockReference, (void)activationTime)
