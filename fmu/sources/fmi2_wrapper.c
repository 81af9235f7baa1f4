/* FMI 2.0 Co-Simulation wrapper of a truth FMU's instance (fmu_instance.h; OrbitTruth or SmallBodyTruth, named
 * by the plant's ORBIT_MODEL_IDENTIFIER). 3-vectors are scalarised: element k (0-based) of variable id has value
 * reference ORBIT_FMI2_ELEMENTS_PER_ID * id + k. */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "orbit_instance.h"

typedef struct {
    fmi2CallbackFunctions callbacks;
    OrbitInstance *orbit;
} Fmi2Wrapper;

static void forward_log(void *wrapper_data, OrbitStatus status, const char *category, const char *message)
{
    const Fmi2Wrapper *w = (const Fmi2Wrapper *)wrapper_data;
    if (w && w->callbacks.logger)
        w->callbacks.logger(w->callbacks.componentEnvironment,
                            w->orbit ? w->orbit->instance_name : ORBIT_MODEL_IDENTIFIER, (fmi2Status)status,
                            category, "%s", message);
}

#define ORBIT(c) (((Fmi2Wrapper *)(c))->orbit)
#define VR_ID(vr) ((vr) / ORBIT_FMI2_ELEMENTS_PER_ID)
#define VR_ELEMENT(vr) ((int)((vr) % ORBIT_FMI2_ELEMENTS_PER_ID))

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
    (void)c; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi2OK; /* errors are always logged */
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation; (void)visible; (void)loggingOn;
    if (!functions || !functions->logger)
        return NULL;
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          ORBIT_MODEL_IDENTIFIER " supports Co-Simulation only");
        return NULL;
    }
    if (fmuGUID && strcmp(fmuGUID, ORBIT_INSTANTIATION_TOKEN) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "GUID does not match this binary's modelDescription.xml");
        return NULL;
    }
    Fmi2Wrapper *w = (Fmi2Wrapper *)calloc(1, sizeof(Fmi2Wrapper));
    if (!w)
        return NULL;
    w->callbacks = *functions;
    w->orbit = orbit_instance_new(instanceName, forward_log, w);
    if (!w->orbit) {
        free(w);
        return NULL;
    }
    return w;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c)
        return;
    orbit_instance_free(ORBIT(c));
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ORBIT(c)->time = startTime; /* taken over by fmi2EnterInitializationMode */
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return (fmi2Status)orbit_enter_initialization(ORBIT(c), ORBIT(c)->time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return (fmi2Status)orbit_exit_initialization(ORBIT(c));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return (fmi2Status)orbit_terminate(ORBIT(c));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    orbit_instance_reset(ORBIT(c));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        const OrbitStatus s = orbit_get_real(ORBIT(c), VR_ID(vr[i]), VR_ELEMENT(vr[i]), &value[i]);
        if (s != ORBIT_OK)
            return (fmi2Status)s;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        const OrbitStatus s = orbit_set_real(ORBIT(c), VR_ID(vr[i]), VR_ELEMENT(vr[i]), value[i]);
        if (s != ORBIT_OK)
            return (fmi2Status)s;
    }
    return fmi2OK;
}

static fmi2Status get_ints(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, int value[],
                           OrbitVariableType type)
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        const OrbitStatus s = orbit_get_int(ORBIT(c), VR_ID(vr[i]), VR_ELEMENT(vr[i]), type, &value[i]);
        if (s != ORBIT_OK)
            return (fmi2Status)s;
    }
    return fmi2OK;
}

static fmi2Status set_ints(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const int value[],
                           OrbitVariableType type)
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        const OrbitStatus s = orbit_set_int(ORBIT(c), VR_ID(vr[i]), VR_ELEMENT(vr[i]), type, value[i]);
        if (s != ORBIT_OK)
            return (fmi2Status)s;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_ints(c, vr, nvr, value, ORBIT_INT32);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_ints(c, vr, nvr, value, ORBIT_INT32);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_ints(c, vr, nvr, value, ORBIT_BOOLEAN);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_ints(c, vr, nvr, value, ORBIT_BOOLEAN);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)orbit_do_step(ORBIT(c), currentCommunicationPoint, communicationStepSize);
}

/* --- not provided --------------------------------------------------------------------------------- */

static fmi2Status unsupported(fmi2Component c, const char *function)
{
    if (!c)
        return fmi2Error;
    return (fmi2Status)orbit_fail(ORBIT(c), ORBIT_ERROR, "%s is not supported by " ORBIT_MODEL_IDENTIFIER,
                                  function);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2GetString");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2SetString");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    (void)FMUstate; (void)serializedState; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    (void)serializedState; (void)size; (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s == fmi2LastSuccessfulTime && value) {
        *value = ORBIT(c)->time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (s == fmi2Terminated && value) {
        *value = ORBIT(c)->mode == ORBIT_MODE_ERROR ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
