/* FMI 3.0 Co-Simulation wrapper of a truth FMU's instance (fmu_instance.h; OrbitTruth or SmallBodyTruth, named
 * by the plant's ORBIT_MODEL_IDENTIFIER). Arrays are addressed by one value reference each (the variable id);
 * nValues counts the elements. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "orbit_instance.h"

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    OrbitInstance *orbit;
} Fmi3Wrapper;

static void forward_log(void *wrapper_data, OrbitStatus status, const char *category, const char *message)
{
    const Fmi3Wrapper *w = (const Fmi3Wrapper *)wrapper_data;
    if (w && w->log_message)
        w->log_message(w->environment, (fmi3Status)status, category, message);
}

#define ORBIT(instance) (((Fmi3Wrapper *)(instance))->orbit)

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi3OK; /* errors are always logged; there is nothing else to log */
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
    (void)resourcePath; (void)visible; (void)loggingOn; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (instantiationToken && strcmp(instantiationToken, ORBIT_INSTANTIATION_TOKEN) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "instantiationToken does not match this binary's modelDescription.xml");
        return NULL;
    }
    Fmi3Wrapper *w = (Fmi3Wrapper *)calloc(1, sizeof(Fmi3Wrapper));
    if (!w)
        return NULL;
    w->environment = instanceEnvironment;
    w->log_message = logMessage;
    w->orbit = orbit_instance_new(instanceName, forward_log, w);
    if (!w->orbit) {
        free(w);
        return NULL;
    }
    return w;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   ORBIT_MODEL_IDENTIFIER " supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   ORBIT_MODEL_IDENTIFIER " supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (!instance)
        return;
    orbit_instance_free(ORBIT(instance));
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi3Status)orbit_enter_initialization(ORBIT(instance), startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return (fmi3Status)orbit_exit_initialization(ORBIT(instance));
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    return (fmi3Status)orbit_terminate(ORBIT(instance));
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    orbit_instance_reset(ORBIT(instance));
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    OrbitInstance *orbit = ORBIT(instance);
    (void)noSetFMUStatePriorToCurrentPoint;
    const OrbitStatus status = orbit_do_step(orbit, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded)
        *eventHandlingNeeded = fmi3False;
    if (terminateSimulation)
        *terminateSimulation = status >= ORBIT_ERROR ? fmi3True : fmi3False;
    if (earlyReturn)
        *earlyReturn = fmi3False;
    if (lastSuccessfulTime)
        *lastSuccessfulTime = orbit->time;
    return (fmi3Status)status;
}

/* --- getters and setters of the supported types -------------------------------------------------- */

static fmi3Status count_error(OrbitInstance *orbit, size_t expected, size_t given)
{
    return (fmi3Status)orbit_fail(orbit, ORBIT_ERROR, "nValues is %zu but the value references hold %zu elements",
                                  given, expected);
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    OrbitInstance *orbit = ORBIT(instance);
    size_t i, k = 0;
    for (i = 0; i < nvr; i++) {
        const int size = orbit_variable_size(vr[i]);
        int e;
        if (size == 0 || k + (size_t)size > nValues)
            return size == 0 ? (fmi3Status)orbit_fail(orbit, ORBIT_ERROR, "unknown value reference %u", vr[i])
                             : count_error(orbit, k + size, nValues);
        for (e = 0; e < size; e++) {
            const OrbitStatus s = orbit_get_real(orbit, vr[i], e, &values[k++]);
            if (s != ORBIT_OK)
                return (fmi3Status)s;
        }
    }
    return k == nValues ? fmi3OK : count_error(orbit, k, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    OrbitInstance *orbit = ORBIT(instance);
    size_t i, k = 0;
    for (i = 0; i < nvr; i++) {
        const int size = orbit_variable_size(vr[i]);
        int e;
        if (size == 0 || k + (size_t)size > nValues)
            return size == 0 ? (fmi3Status)orbit_fail(orbit, ORBIT_ERROR, "unknown value reference %u", vr[i])
                             : count_error(orbit, k + size, nValues);
        for (e = 0; e < size; e++) {
            const OrbitStatus s = orbit_set_real(orbit, vr[i], e, values[k++]);
            if (s != ORBIT_OK)
                return (fmi3Status)s;
        }
    }
    return k == nValues ? fmi3OK : count_error(orbit, k, nValues);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues)
{
    OrbitInstance *orbit = ORBIT(instance);
    size_t i;
    if (nvr != nValues)
        return count_error(orbit, nvr, nValues);
    for (i = 0; i < nvr; i++) {
        int value = 0;
        const OrbitStatus s = orbit_get_int(orbit, vr[i], 0, ORBIT_INT32, &value);
        if (s != ORBIT_OK)
            return (fmi3Status)s;
        values[i] = value;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues)
{
    OrbitInstance *orbit = ORBIT(instance);
    size_t i;
    if (nvr != nValues)
        return count_error(orbit, nvr, nValues);
    for (i = 0; i < nvr; i++) {
        const OrbitStatus s = orbit_set_int(orbit, vr[i], 0, ORBIT_INT32, values[i]);
        if (s != ORBIT_OK)
            return (fmi3Status)s;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    OrbitInstance *orbit = ORBIT(instance);
    size_t i;
    if (nvr != nValues)
        return count_error(orbit, nvr, nValues);
    for (i = 0; i < nvr; i++) {
        int value = 0;
        const OrbitStatus s = orbit_get_int(orbit, vr[i], 0, ORBIT_BOOLEAN, &value);
        if (s != ORBIT_OK)
            return (fmi3Status)s;
        values[i] = value ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    OrbitInstance *orbit = ORBIT(instance);
    size_t i;
    if (nvr != nValues)
        return count_error(orbit, nvr, nValues);
    for (i = 0; i < nvr; i++) {
        const OrbitStatus s = orbit_set_int(orbit, vr[i], 0, ORBIT_BOOLEAN, values[i] ? 1 : 0);
        if (s != ORBIT_OK)
            return (fmi3Status)s;
    }
    return fmi3OK;
}

/* --- interface parts this FMU does not provide ---------------------------------------------------- */

static fmi3Status unsupported(fmi3Instance instance, const char *function)
{
    if (!instance)
        return fmi3Error;
    return (fmi3Status)orbit_fail(ORBIT(instance), ORBIT_ERROR, "%s is not supported by " ORBIT_MODEL_IDENTIFIER,
                                  function);
}

#define UNSUPPORTED_GETTER(name, type)                                                                      \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, type values[],        \
                    size_t nValues)                                                                         \
    {                                                                                                       \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                                   \
        return unsupported(instance, #name);                                                                \
    }
#define UNSUPPORTED_SETTER(name, type)                                                                      \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const type values[],  \
                    size_t nValues)                                                                         \
    {                                                                                                       \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                                   \
        return unsupported(instance, #name);                                                                \
    }

UNSUPPORTED_GETTER(fmi3GetFloat32, fmi3Float32)
UNSUPPORTED_GETTER(fmi3GetInt8, fmi3Int8)
UNSUPPORTED_GETTER(fmi3GetUInt8, fmi3UInt8)
UNSUPPORTED_GETTER(fmi3GetInt16, fmi3Int16)
UNSUPPORTED_GETTER(fmi3GetUInt16, fmi3UInt16)
UNSUPPORTED_GETTER(fmi3GetUInt32, fmi3UInt32)
UNSUPPORTED_GETTER(fmi3GetInt64, fmi3Int64)
UNSUPPORTED_GETTER(fmi3GetUInt64, fmi3UInt64)
UNSUPPORTED_GETTER(fmi3GetString, fmi3String)
UNSUPPORTED_SETTER(fmi3SetFloat32, fmi3Float32)
UNSUPPORTED_SETTER(fmi3SetInt8, fmi3Int8)
UNSUPPORTED_SETTER(fmi3SetUInt8, fmi3UInt8)
UNSUPPORTED_SETTER(fmi3SetInt16, fmi3Int16)
UNSUPPORTED_SETTER(fmi3SetUInt16, fmi3UInt16)
UNSUPPORTED_SETTER(fmi3SetUInt32, fmi3UInt32)
UNSUPPORTED_SETTER(fmi3SetInt64, fmi3Int64)
UNSUPPORTED_SETTER(fmi3SetUInt64, fmi3UInt64)
UNSUPPORTED_SETTER(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3SetClock");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterEventMode");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3SetFMUState");
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3FreeFMUState");
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    (void)FMUState; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    (void)FMUState; (void)serializedState; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    (void)serializedState; (void)size; (void)FMUState;
    return unsupported(instance, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterStepMode"); /* step mode follows initialization directly */
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}
