/* ancfkit FMI 2.0 Co-Simulation API: a thin translation layer over fmu_core.c.
 *
 * This file owns only what is FMI 2 specific: the fmi2* signatures and types, which call is
 * allowed in which state, the memory and logger callbacks, and the status functions
 * fmi2GetBooleanStatus(fmi2Terminated) / fmi2GetRealStatus(fmi2LastSuccessfulTime) that
 * importers (fmpy) read after fmi2Discard. The instance logic is in fmu_core.c.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

#define ST(x) ((fmi2Status)(x))

static void log_adapter(const CoreHost* host, const char* instance, int status,
                        const char* category, const char* message) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)host->logger;
    logger((fmi2ComponentEnvironment)host->env, instance, (fmi2Status)status, category, message);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    CoreHost host;
    const char* name = instanceName ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: GUID does not match this binary (" MODEL_GUID ")");
        return NULL;
    }
    host.alloc = functions->allocateMemory;
    host.free = functions->freeMemory;
    host.log = log_adapter;
    host.env = functions->componentEnvironment;
    host.logger = (void (*)(void))functions->logger;
    return (fmi2Component)core_new(&host, name, loggingOn);
}

void fmi2FreeInstance(fmi2Component comp) { core_free((Instance*)comp); }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2SetDebugLogging", M_ANY)) return fmi2Error;
    return ST(core_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn, nCategories,
                                     categories));
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance* c = (Instance*)comp;
    /* The integration tolerance is the parameter newton_tolerance plus max_step; the
     * importer's relative tolerance has no meaning for a fixed-step method and is ignored. */
    (void)toleranceDefined;
    (void)tolerance;
    if (!core_allowed(c, "fmi2SetupExperiment", M_INST)) return fmi2Error;
    return ST(core_setup_experiment(c, "fmi2SetupExperiment", startTime, stopTimeDefined,
                                    stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2EnterInitializationMode", M_INST)) return fmi2Error;
    return ST(core_enter_initialization(c, "fmi2EnterInitializationMode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2ExitInitializationMode", M_INIT)) return fmi2Error;
    return ST(core_exit_initialization(c, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2Terminate", M_STEP | M_FAIL)) return fmi2Error;
    return ST(core_terminate(c, "fmi2Terminate"));
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2Reset", M_ANY)) return fmi2Error;
    return ST(core_reset(c, "fmi2Reset"));
}

/* ---------------------------------------------------------------- get / set */

#define GET_MODES (M_INIT | M_STEP | M_FAIL | M_TERM)
#define SET_MODES (M_INST | M_INIT | M_STEP)

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2GetReal", GET_MODES)) return fmi2Error;
    return ST(core_get_float(c, "fmi2GetReal", vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2SetReal", SET_MODES)) return fmi2Error;
    return ST(core_set_float(c, "fmi2SetReal", vr, nvr, value));
}

/* At most this many Integers per call are converted on the stack (chunked beyond). */
#define INT_CHUNK 64

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Instance* c = (Instance*)comp;
    long long buf[INT_CHUNK];
    size_t k, j, m;
    if (!core_allowed(c, "fmi2GetInteger", GET_MODES)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL))
        return ST(core_get_int(c, "fmi2GetInteger", vr, nvr, NULL));
    for (k = 0; k < nvr; k += m) {
        m = nvr - k < INT_CHUNK ? nvr - k : INT_CHUNK;
        if (core_get_int(c, "fmi2GetInteger", vr + k, m, buf) != CORE_OK) return fmi2Error;
        for (j = 0; j < m; ++j) value[k + j] = (fmi2Integer)buf[j];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Instance* c = (Instance*)comp;
    long long* buf;
    size_t k;
    int status;
    if (!core_allowed(c, "fmi2SetInteger", SET_MODES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || value == NULL) return ST(core_set_int(c, "fmi2SetInteger", vr, nvr, NULL));
    /* all values at once: a rejected call changes nothing */
    buf = (long long*)malloc(nvr * sizeof(long long));
    if (buf == NULL) {
        CORE_LOG_ERROR(c, "fmi2SetInteger: out of memory");
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) buf[k] = value[k];
    status = core_set_int(c, "fmi2SetInteger", vr, nvr, buf);
    free(buf);
    return ST(status);
}

/* No Boolean or String variables: any value reference is unknown. */
fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2GetBoolean", GET_MODES)) return fmi2Error;
    return ST(core_no_variables(c, "fmi2GetBoolean", vr, nvr, value));
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2SetBoolean", SET_MODES)) return fmi2Error;
    return ST(core_no_variables(c, "fmi2SetBoolean", vr, nvr, value));
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2GetString", GET_MODES)) return fmi2Error;
    return ST(core_no_variables(c, "fmi2GetString", vr, nvr, value));
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2SetString", SET_MODES)) return fmi2Error;
    return ST(core_no_variables(c, "fmi2SetString", vr, nvr, value));
}

/* ---------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2GetFMUstate", M_ANY)) return fmi2Error;
    return ST(core_get_state(c, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2SetFMUstate", M_ANY)) return fmi2Error;
    return ST(core_set_state(c, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2FreeFMUstate", M_ANY)) return fmi2Error;
    return ST(core_free_state(c, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t* size) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2SerializedFMUstateSize", M_ANY)) return fmi2Error;
    return ST(core_serialized_size(c, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2SerializeFMUstate", M_ANY)) return fmi2Error;
    return ST(core_serialize(c, "fmi2SerializeFMUstate", FMUstate,
                             (unsigned char*)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2DeSerializeFMUstate", M_ANY)) return fmi2Error;
    return ST(core_deserialize(c, "fmi2DeSerializeFMUstate",
                               (const unsigned char*)serializedState, size, FMUstate));
}

/* Partial derivatives of outputs with respect to inputs at the current point (CasADi forward
 * mode of the output function): in initialization mode and after a step. */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2GetDirectionalDerivative", M_INIT | M_STEP | M_FAIL))
        return fmi2Error;
    return ST(core_directional_derivative(c, "fmi2GetDirectionalDerivative", vUnknown_ref,
                                          nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown));
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) CORE_LOG_ERROR(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) CORE_LOG_ERROR(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance* c = (Instance*)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c != NULL && core_mode(c) == MODE_STEP_FAILED)
        return ST(core_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
    if (!core_allowed(c, "fmi2DoStep", M_STEP)) return fmi2Error;
    return ST(core_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (c) CORE_LOG_ERROR(c, "fmi2CancelStep: doStep is synchronous, nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status* value) {
    Instance* c = (Instance*)comp;
    (void)s;
    (void)value;
    if (!core_allowed(c, "fmi2GetStatus", M_ANY)) return fmi2Error;
    /* Only meaningful for asynchronous doStep, which this FMU does not do. */
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real* value) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2GetRealStatus", M_ANY)) return fmi2Error;
    if (value == NULL) {
        CORE_LOG_ERROR(c, "fmi2GetRealStatus: value is NULL");
        return fmi2Error;
    }
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = core_last_successful_time(c);
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer* value) {
    Instance* c = (Instance*)comp;
    (void)s;
    (void)value;
    if (!core_allowed(c, "fmi2GetIntegerStatus", M_ANY)) return fmi2Error;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean* value) {
    Instance* c = (Instance*)comp;
    if (!core_allowed(c, "fmi2GetBooleanStatus", M_ANY)) return fmi2Error;
    if (value == NULL) {
        CORE_LOG_ERROR(c, "fmi2GetBooleanStatus: value is NULL");
        return fmi2Error;
    }
    if (s != fmi2Terminated) return fmi2Discard;
    *value = core_terminated(c) ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String* value) {
    Instance* c = (Instance*)comp;
    (void)s;
    (void)value;
    if (!core_allowed(c, "fmi2GetStringStatus", M_ANY)) return fmi2Error;
    return fmi2Discard;
}
