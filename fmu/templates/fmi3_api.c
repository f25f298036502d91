/* ancfkit FMI 3.0 Co-Simulation API: a thin translation layer over fmu_core.c.
 *
 * This file owns only what is FMI 3 specific: the fmi3* signatures and types, which call is
 * allowed in which state, the logger callback (memory comes from calloc/free, FMI 3 passes
 * no allocator), the extra time variable (causality independent), and fmi3DoStep's outputs
 * (eventHandlingNeeded and earlyReturn always false; terminateSimulation and
 * lastSuccessfulTime after fmi3Discard). No event mode, clocks, configuration mode, Model
 * Exchange or Scheduled Execution: those functions exist (importers resolve every symbol)
 * and answer fmi3Error. The instance logic is in fmu_core.c.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

#define ST(x) ((fmi3Status)(x))
#define GET_MODES (M_INIT | M_STEP | M_FAIL | M_TERM)
#define SET_MODES (M_INST | M_INIT | M_STEP)

static void log_adapter(const CoreHost* host, const char* instance, int status,
                        const char* category, const char* message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)host->logger;
    (void)instance; /* FMI 3 loggers know their instance through the environment */
    logger((fmi3InstanceEnvironment)host->env, (fmi3Status)status, category, message);
}

static fmi3Status unsupported(fmi3Instance instance, const char* function, const char* why) {
    Instance* c = (Instance*)instance;
    if (c) CORE_LOG_ERROR(c, "%s: not supported (%s)", function, why);
    return fmi3Error;
}

/* Scalar variables only: nValues must equal nValueReferences. */
static int scalar_count(Instance* c, const char* function, size_t nvr, size_t n_values) {
    if (nvr != n_values) {
        CORE_LOG_ERROR(c, "%s: nValues = %u differs from nValueReferences = %u (all variables "
                       "are scalars)", function, (unsigned)n_values, (unsigned)nvr);
        return 0;
    }
    return 1;
}

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3SetDebugLogging", M_ANY)) return fmi3Error;
    return ST(core_set_debug_logging(c, "fmi3SetDebugLogging", loggingOn, nCategories,
                                     categories));
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    CoreHost host;
    (void)resourcePath; (void)visible; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    /* earlyReturnAllowed: this FMU never returns early. eventModeUsed: hasEventMode is false,
     * so the importer never enters event mode; nothing to do either way. */
    (void)earlyReturnAllowed; (void)eventModeUsed;
    if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_GUID) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: instantiationToken does not match this "
                       "binary (" MODEL_GUID ")");
        return NULL;
    }
    host.alloc = calloc;
    host.free = free;
    host.log = log_adapter;
    host.env = instanceEnvironment;
    host.logger = (void (*)(void))logMessage;
    return (fmi3Instance)core_new(&host, instanceName, loggingOn);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { core_free((Instance*)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance* c = (Instance*)instance;
    int status;
    /* fixed-step: the importer's tolerance is ignored (newton_tolerance and max_step rule) */
    (void)toleranceDefined;
    (void)tolerance;
    if (!core_allowed(c, "fmi3EnterInitializationMode", M_INST)) return fmi3Error;
    status = core_setup_experiment(c, "fmi3EnterInitializationMode", startTime, stopTimeDefined,
                                   stopTime);
    if (status != CORE_OK) return ST(status);
    return ST(core_enter_initialization(c, "fmi3EnterInitializationMode"));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3ExitInitializationMode", M_INIT)) return fmi3Error;
    return ST(core_exit_initialization(c, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterEventMode", "hasEventMode=false");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3Terminate", M_STEP | M_FAIL)) return fmi3Error;
    return ST(core_terminate(c, "fmi3Terminate"));
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3Reset", M_ANY)) return fmi3Error;
    return ST(core_reset(c, "fmi3Reset"));
}

/* ---------------------------------------------------------------- get / set */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3GetFloat64", GET_MODES)) return fmi3Error;
    if (!scalar_count(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    return ST(core_get_float(c, "fmi3GetFloat64", valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3SetFloat64", SET_MODES)) return fmi3Error;
    if (!scalar_count(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    return ST(core_set_float(c, "fmi3SetFloat64", valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    Instance* c = (Instance*)instance;
    long long v;
    size_t k;
    if (!core_allowed(c, "fmi3GetInt32", GET_MODES)) return fmi3Error;
    if (!scalar_count(c, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences > 0 && (valueReferences == NULL || values == NULL))
        return ST(core_get_int(c, "fmi3GetInt32", valueReferences, nValueReferences, NULL));
    for (k = 0; k < nValueReferences; ++k) {
        if (core_get_int(c, "fmi3GetInt32", valueReferences + k, 1, &v) != CORE_OK)
            return fmi3Error;
        values[k] = (fmi3Int32)v;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    Instance* c = (Instance*)instance;
    long long* buf;
    size_t k;
    int status;
    if (!core_allowed(c, "fmi3SetInt32", SET_MODES)) return fmi3Error;
    if (!scalar_count(c, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    if (valueReferences == NULL || values == NULL)
        return ST(core_set_int(c, "fmi3SetInt32", valueReferences, nValueReferences, NULL));
    /* all values at once: a rejected call changes nothing */
    buf = (long long*)malloc(nValueReferences * sizeof(long long));
    if (buf == NULL) {
        CORE_LOG_ERROR(c, "fmi3SetInt32: out of memory");
        return fmi3Error;
    }
    for (k = 0; k < nValueReferences; ++k) buf[k] = values[k];
    status = core_set_int(c, "fmi3SetInt32", valueReferences, nValueReferences, buf);
    free(buf);
    return ST(status);
}

/* Types without variables: any value reference is unknown. */
#define NO_VARIABLES_GET(NAME, T)                                                              \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                    size_t nValueReferences, T values[], size_t nValues) {                     \
        Instance* c = (Instance*)instance;                                                     \
        (void)nValues;                                                                         \
        if (!core_allowed(c, #NAME, GET_MODES)) return fmi3Error;                              \
        return ST(core_no_variables(c, #NAME, valueReferences, nValueReferences, values));     \
    }
#define NO_VARIABLES_SET(NAME, T)                                                              \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                    size_t nValueReferences, const T values[], size_t nValues) {               \
        Instance* c = (Instance*)instance;                                                     \
        (void)nValues;                                                                         \
        if (!core_allowed(c, #NAME, SET_MODES)) return fmi3Error;                              \
        return ST(core_no_variables(c, #NAME, valueReferences, nValueReferences, values));     \
    }

NO_VARIABLES_GET(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES_GET(fmi3GetInt8, fmi3Int8)
NO_VARIABLES_GET(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES_GET(fmi3GetInt16, fmi3Int16)
NO_VARIABLES_GET(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES_GET(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES_GET(fmi3GetInt64, fmi3Int64)
NO_VARIABLES_GET(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES_GET(fmi3GetBoolean, fmi3Boolean)
NO_VARIABLES_GET(fmi3GetString, fmi3String)
NO_VARIABLES_SET(fmi3SetFloat32, fmi3Float32)
NO_VARIABLES_SET(fmi3SetInt8, fmi3Int8)
NO_VARIABLES_SET(fmi3SetUInt8, fmi3UInt8)
NO_VARIABLES_SET(fmi3SetInt16, fmi3Int16)
NO_VARIABLES_SET(fmi3SetUInt16, fmi3UInt16)
NO_VARIABLES_SET(fmi3SetUInt32, fmi3UInt32)
NO_VARIABLES_SET(fmi3SetInt64, fmi3Int64)
NO_VARIABLES_SET(fmi3SetUInt64, fmi3UInt64)
NO_VARIABLES_SET(fmi3SetBoolean, fmi3Boolean)
NO_VARIABLES_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    Instance* c = (Instance*)instance;
    (void)valueSizes; (void)nValues;
    if (!core_allowed(c, "fmi3GetBinary", GET_MODES)) return fmi3Error;
    return ST(core_no_variables(c, "fmi3GetBinary", valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    Instance* c = (Instance*)instance;
    (void)valueSizes; (void)nValues;
    if (!core_allowed(c, "fmi3SetBinary", SET_MODES)) return fmi3Error;
    return ST(core_no_variables(c, "fmi3SetBinary", valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3GetClock", M_ANY)) return fmi3Error;
    return ST(core_no_variables(c, "fmi3GetClock", valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3SetClock", M_ANY)) return fmi3Error;
    return ST(core_no_variables(c, "fmi3SetClock", valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "dependencies are not declared");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies", "dependencies are not declared");
}

/* ---------------------------------------------------------------- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3GetFMUState", M_ANY)) return fmi3Error;
    return ST(core_get_state(c, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3SetFMUState", M_ANY)) return fmi3Error;
    return ST(core_set_state(c, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3FreeFMUState", M_ANY)) return fmi3Error;
    return ST(core_free_state(c, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t* size) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3SerializedFMUStateSize", M_ANY)) return fmi3Error;
    return ST(core_serialized_size(c, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3SerializeFMUState", M_ANY)) return fmi3Error;
    return ST(core_serialize(c, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState* FMUState) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3DeserializeFMUState", M_ANY)) return fmi3Error;
    return ST(core_deserialize(c, "fmi3DeserializeFMUState", serializedState, size, FMUState));
}

/* ---------------------------------------------------------------- derivatives */

/* Partial derivatives of outputs with respect to inputs at the current point (CasADi forward
 * mode of the output function), in initialization and step mode. */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    Instance* c = (Instance*)instance;
    if (!core_allowed(c, "fmi3GetDirectionalDerivative", M_INIT | M_STEP | M_FAIL))
        return fmi3Error;
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        CORE_LOG_ERROR(c, "fmi3GetDirectionalDerivative: nSeed = %u, nSensitivity = %u must "
                       "equal nKnowns = %u, nUnknowns = %u (scalar variables)", (unsigned)nSeed,
                       (unsigned)nSensitivity, (unsigned)nKnowns, (unsigned)nUnknowns);
        return fmi3Error;
    }
    return ST(core_directional_derivative(c, "fmi3GetDirectionalDerivative", unknowns, nUnknowns,
                                          knowns, nKnowns, seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives=false");
}

/* ---------------------------------------------------------------- unsupported modes */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)n; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", "no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", "no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 shifts[]) {
    (void)vr; (void)n; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", "no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", "no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)n; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", "no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", "no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)n; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", "no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", "no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates", "no event mode");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", "no event mode");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterContinuousTimeMode", "Co-Simulation only");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode,
                                       fmi3Boolean* terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", "Co-Simulation only");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return unsupported(instance, "fmi3SetTime", "Co-Simulation only");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", "Co-Simulation only");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", "Co-Simulation only");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", "Co-Simulation only");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", "Co-Simulation only");
}

/* ---------------------------------------------------------------- co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode", "no event mode: exitInitializationMode "
                       "enters step mode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder=0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    Instance* c = (Instance*)instance;
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c == NULL) return fmi3Error;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL) {
        CORE_LOG_ERROR(c, "fmi3DoStep: an output argument is NULL");
        return fmi3Error;
    }
    if (core_mode(c) != MODE_STEP_FAILED && !core_allowed(c, "fmi3DoStep", M_STEP))
        return fmi3Error;
    status = core_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = core_terminated(c) ? fmi3True : fmi3False;
    *lastSuccessfulTime = core_last_successful_time(c);
    return ST(status);
}
