/*
 * FMI 3.0 Co-Simulation interface of the chair-dynamics model: the same
 * model, variable table and bad-input rules as the FMI 2 glue. Only
 * Co-Simulation without event mode is provided; every other FMI 3 function
 * is exported (the standard requires it) and refuses with fmi3Error and a
 * logged reason.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "variables.h"

typedef struct {
    ChairModel model;
    ChairPhase phase;
    double start_time;
} Snapshot;

typedef struct {
    Snapshot now;
    char *instance_name;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    bool logging_on;
} Instance;

static void log_message(const Instance *inst, fmi3Status status, const char *category,
                        const char *format, ...)
{
    if (inst == NULL || inst->log == NULL) {
        return;
    }
    if (status == fmi3OK && !inst->logging_on) {
        return;
    }
    char message[512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->log(inst->environment, status, category, message);
}

#define LOG_ERROR(inst, ...) log_message((inst), fmi3Error, "logStatusError", __VA_ARGS__)
#define LOG_EVENT(inst, ...) log_message((inst), fmi3OK, "logEvents", __VA_ARGS__)
#define MASK(p)              (1u << (p))

static bool in_phase(const Instance *inst, unsigned allowed_mask, const char *function)
{
    if ((allowed_mask >> inst->now.phase) & 1u) {
        return true;
    }
    LOG_ERROR(inst, "%s must not be called in %s", function, CHAIR_PHASE_NAMES[inst->now.phase]);
    return false;
}

static bool settable(const Instance *inst, const char *name, int causality, int variability,
                     const char *function)
{
    char why[256];
    if (chair_may_set(name, causality, variability, inst->now.phase, why, sizeof why)) {
        return true;
    }
    LOG_ERROR(inst, "%s: %s", function, why);
    return false;
}

/* The refusal for anything this FMU does not provide. */
static fmi3Status not_provided(fmi3Instance instance, const char *function, const char *reason)
{
    LOG_ERROR((const Instance *)instance, "%s: not provided by this FMU (%s)", function, reason);
    return fmi3Error;
}

/* ---------------------------------------------------------------- common */

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    Instance *inst = instance;
    if (inst == NULL) {
        return fmi3Error;
    }
    for (size_t i = 0; i < nCategories; i++) {
        if (categories[i] == NULL || (strcmp(categories[i], "logEvents") != 0 &&
                                      strcmp(categories[i], "logStatusError") != 0)) {
            LOG_ERROR(inst,
                      "fmi3SetDebugLogging: unknown log category '%s' (known: logEvents, "
                      "logStatusError)",
                      categories[i] == NULL ? "(null)" : categories[i]);
            return fmi3Error;
        }
    }
    inst->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    }
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    Instance probe; /* lets errors below be logged before allocation */
    memset(&probe, 0, sizeof probe);
    probe.environment = instanceEnvironment;
    probe.log = logMessage;
    if (instanceName == NULL || instanceName[0] == '\0') {
        LOG_ERROR(&probe, "fmi3InstantiateCoSimulation: instanceName must be a non-empty string");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        LOG_ERROR(&probe,
                  "fmi3InstantiateCoSimulation: instantiationToken '%s' does not match this "
                  "binary's '%s'; the modelDescription.xml and the binary come from different "
                  "builds",
                  instantiationToken == NULL ? "(null)" : instantiationToken, INSTANTIATION_TOKEN);
        return NULL;
    }
    if (eventModeUsed) {
        LOG_ERROR(&probe, "fmi3InstantiateCoSimulation: event mode is not supported "
                          "(hasEventMode is false); instantiate with eventModeUsed = false");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        LOG_ERROR(&probe, "fmi3InstantiateCoSimulation: intermediate variable access is not "
                          "provided; pass no required intermediate variables");
        return NULL;
    }
    const size_t name_len = strlen(instanceName) + 1;
    Instance *inst = calloc(1, sizeof *inst);
    char *name = malloc(name_len);
    if (inst == NULL || name == NULL) {
        LOG_ERROR(&probe, "fmi3InstantiateCoSimulation: out of memory");
        free(inst);
        free(name);
        return NULL;
    }
    memcpy(name, instanceName, name_len);
    inst->instance_name = name;
    inst->environment = instanceEnvironment;
    inst->log = logMessage;
    inst->logging_on = loggingOn;
    chair_set_defaults(&inst->now.model);
    inst->now.phase = PHASE_INSTANTIATED;
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *inst = instance;
    if (inst == NULL) {
        return;
    }
    free(inst->instance_name);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    Instance *inst = instance;
    if (inst == NULL || !in_phase(inst, MASK(PHASE_INSTANTIATED), "fmi3EnterInitializationMode")) {
        return fmi3Error;
    }
    if (!isfinite(startTime)) {
        LOG_ERROR(inst, "fmi3EnterInitializationMode: startTime must be finite, got %g", startTime);
        return fmi3Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        LOG_ERROR(inst, "fmi3EnterInitializationMode: stopTime %g is before startTime %g", stopTime,
                  startTime);
        return fmi3Error;
    }
    inst->now.start_time = startTime;
    inst->now.phase = PHASE_INITIALIZATION;
    chair_reset_state(&inst->now.model, startTime);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *inst = instance;
    if (inst == NULL || !in_phase(inst, MASK(PHASE_INITIALIZATION), "fmi3ExitInitializationMode")) {
        return fmi3Error;
    }
    chair_reset_state(&inst->now.model, inst->now.start_time);
    inst->now.phase = PHASE_STEP; /* no event mode: straight to step mode */
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return not_provided(instance, "fmi3EnterEventMode", "hasEventMode is false");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance *inst = instance;
    if (inst == NULL || !in_phase(inst, MASK(PHASE_STEP), "fmi3Terminate")) {
        return fmi3Error;
    }
    inst->now.phase = PHASE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *inst = instance;
    if (inst == NULL) {
        return fmi3Error;
    }
    chair_set_defaults(&inst->now.model);
    inst->now.phase = PHASE_INSTANTIATED;
    inst->now.start_time = 0.0;
    return fmi3OK;
}

/* ---------------------------------------------------------- get and set */

static bool scalar_arguments(const Instance *inst, const void *vrs, size_t nvr, const void *values,
                             size_t nValues, const char *function)
{
    if (nvr > 0 && (vrs == NULL || values == NULL)) {
        LOG_ERROR(inst, "%s: valueReferences and values must not be NULL", function);
        return false;
    }
    if (nValues != nvr) {
        LOG_ERROR(inst,
                  "%s: nValues (%u) must equal nValueReferences (%u): all variables are "
                  "scalars",
                  function, (unsigned)nValues, (unsigned)nvr);
        return false;
    }
    return true;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    Instance *inst = instance;
    if (inst == NULL || !scalar_arguments(inst, valueReferences, nValueReferences, values, nValues,
                                          "fmi3GetFloat64")) {
        return fmi3Error;
    }
    for (size_t i = 0; i < nValueReferences; i++) {
        const ChairRealVariable *var = chair_find_real(valueReferences[i]);
        if (var == NULL) {
            LOG_ERROR(inst,
                      "fmi3GetFloat64: unknown value reference %u (see "
                      "modelDescription.xml)",
                      valueReferences[i]);
            return fmi3Error;
        }
        values[i] = *chair_real_field(&inst->now.model, var);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = instance;
    if (inst == NULL || !scalar_arguments(inst, valueReferences, nValueReferences, values, nValues,
                                          "fmi3SetFloat64")) {
        return fmi3Error;
    }
    /* Check everything first so a refused call changes nothing. */
    for (size_t i = 0; i < nValueReferences; i++) {
        const ChairRealVariable *var = chair_find_real(valueReferences[i]);
        if (var == NULL) {
            LOG_ERROR(inst,
                      "fmi3SetFloat64: unknown value reference %u (see "
                      "modelDescription.xml)",
                      valueReferences[i]);
            return fmi3Error;
        }
        if (!settable(inst, var->name, var->causality, var->variability, "fmi3SetFloat64")) {
            return fmi3Error;
        }
        char why[256];
        if (!chair_real_value_ok(var, values[i], why, sizeof why)) {
            LOG_ERROR(inst, "fmi3SetFloat64: %s", why);
            return fmi3Error;
        }
    }
    for (size_t i = 0; i < nValueReferences; i++) {
        *chair_real_field(&inst->now.model, chair_find_real(valueReferences[i])) = values[i];
    }
    chair_after_set(&inst->now.model, inst->now.phase, inst->now.start_time);
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    Instance *inst = instance;
    if (inst == NULL || !scalar_arguments(inst, valueReferences, nValueReferences, values, nValues,
                                          "fmi3GetBoolean")) {
        return fmi3Error;
    }
    for (size_t i = 0; i < nValueReferences; i++) {
        const ChairBooleanVariable *var = chair_find_boolean(valueReferences[i]);
        if (var == NULL) {
            LOG_ERROR(inst,
                      "fmi3GetBoolean: unknown value reference %u (see "
                      "modelDescription.xml)",
                      valueReferences[i]);
            return fmi3Error;
        }
        values[i] = *chair_boolean_field(&inst->now.model, var);
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    Instance *inst = instance;
    if (inst == NULL || !scalar_arguments(inst, valueReferences, nValueReferences, values, nValues,
                                          "fmi3SetBoolean")) {
        return fmi3Error;
    }
    for (size_t i = 0; i < nValueReferences; i++) {
        const ChairBooleanVariable *var = chair_find_boolean(valueReferences[i]);
        if (var == NULL) {
            LOG_ERROR(inst,
                      "fmi3SetBoolean: unknown value reference %u (see "
                      "modelDescription.xml)",
                      valueReferences[i]);
            return fmi3Error;
        }
        if (!settable(inst, var->name, var->causality, var->variability, "fmi3SetBoolean")) {
            return fmi3Error;
        }
    }
    for (size_t i = 0; i < nValueReferences; i++) {
        *chair_boolean_field(&inst->now.model, chair_find_boolean(valueReferences[i])) = values[i];
    }
    chair_after_set(&inst->now.model, inst->now.phase, inst->now.start_time);
    return fmi3OK;
}

/* The model has no variables of these types: any value reference is unknown. */
#define NO_VARIABLES_OF_TYPE(function, value_type)                                                 \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                        size_t nValueReferences, value_type values[], size_t nValues)              \
    {                                                                                              \
        (void)values;                                                                              \
        (void)nValues;                                                                             \
        if (instance == NULL) {                                                                    \
            return fmi3Error;                                                                      \
        }                                                                                          \
        if (nValueReferences == 0) {                                                               \
            return fmi3OK;                                                                         \
        }                                                                                          \
        LOG_ERROR((const Instance *)instance,                                                      \
                  #function ": unknown value reference %u (the "                                   \
                            "model has only Float64 and Boolean variables)",                       \
                  valueReferences == NULL ? 0u : valueReferences[0]);                              \
        return fmi3Error;                                                                          \
    }

NO_VARIABLES_OF_TYPE(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES_OF_TYPE(fmi3GetInt8, fmi3Int8)
NO_VARIABLES_OF_TYPE(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES_OF_TYPE(fmi3GetInt16, fmi3Int16)
NO_VARIABLES_OF_TYPE(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES_OF_TYPE(fmi3GetInt32, fmi3Int32)
NO_VARIABLES_OF_TYPE(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES_OF_TYPE(fmi3GetInt64, fmi3Int64)
NO_VARIABLES_OF_TYPE(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES_OF_TYPE(fmi3GetString, fmi3String)
NO_VARIABLES_OF_TYPE(fmi3SetFloat32, const fmi3Float32)
NO_VARIABLES_OF_TYPE(fmi3SetInt8, const fmi3Int8)
NO_VARIABLES_OF_TYPE(fmi3SetUInt8, const fmi3UInt8)
NO_VARIABLES_OF_TYPE(fmi3SetInt16, const fmi3Int16)
NO_VARIABLES_OF_TYPE(fmi3SetUInt16, const fmi3UInt16)
NO_VARIABLES_OF_TYPE(fmi3SetInt32, const fmi3Int32)
NO_VARIABLES_OF_TYPE(fmi3SetUInt32, const fmi3UInt32)
NO_VARIABLES_OF_TYPE(fmi3SetInt64, const fmi3Int64)
NO_VARIABLES_OF_TYPE(fmi3SetUInt64, const fmi3UInt64)
NO_VARIABLES_OF_TYPE(fmi3SetString, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    (void)valueSizes;
    return fmi3GetUInt8(instance, valueReferences, nValueReferences, (fmi3UInt8 *)values, nValues);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    return fmi3SetUInt8(instance, valueReferences, nValueReferences, (const fmi3UInt8 *)values,
                        nValues);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences;
    (void)values;
    return nValueReferences == 0 ? fmi3OK : not_provided(instance, "fmi3GetClock", "no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences;
    (void)values;
    return nValueReferences == 0 ? fmi3OK : not_provided(instance, "fmi3SetClock", "no clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference;
    (void)nDependencies;
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies",
                        "outputs depend on all inputs and parameters");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return not_provided(instance, "fmi3GetVariableDependencies",
                        "outputs depend on all inputs and parameters");
}

/* ------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    Instance *inst = instance;
    if (inst == NULL) {
        return fmi3Error;
    }
    if (FMUState == NULL) {
        LOG_ERROR(inst, "fmi3GetFMUState: FMUState must not be NULL");
        return fmi3Error;
    }
    Snapshot *snap = *FMUState != NULL ? *FMUState : malloc(sizeof *snap);
    if (snap == NULL) {
        LOG_ERROR(inst, "fmi3GetFMUState: out of memory");
        return fmi3Error;
    }
    *snap = inst->now;
    *FMUState = snap;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    Instance *inst = instance;
    if (inst == NULL) {
        return fmi3Error;
    }
    if (FMUState == NULL) {
        LOG_ERROR(inst, "fmi3SetFMUState: FMUState must not be NULL");
        return fmi3Error;
    }
    inst->now = *(const Snapshot *)FMUState;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    if (instance == NULL) {
        return fmi3Error;
    }
    if (FMUState != NULL) {
        free(*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

#define SNAPSHOT_MAGIC 0x43484133u /* "CHA3" */

typedef struct {
    unsigned magic;
    unsigned size;
} SnapshotHeader;

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    (void)FMUState;
    if (instance == NULL || size == NULL) {
        return fmi3Error;
    }
    *size = sizeof(SnapshotHeader) + sizeof(Snapshot);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    Instance *inst = instance;
    if (inst == NULL) {
        return fmi3Error;
    }
    if (FMUState == NULL || serializedState == NULL ||
        size < sizeof(SnapshotHeader) + sizeof(Snapshot)) {
        LOG_ERROR(inst, "fmi3SerializeFMUState: need a state and a buffer of %u bytes",
                  (unsigned)(sizeof(SnapshotHeader) + sizeof(Snapshot)));
        return fmi3Error;
    }
    const SnapshotHeader header = { SNAPSHOT_MAGIC, (unsigned)sizeof(Snapshot) };
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, FMUState, sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    Instance *inst = instance;
    if (inst == NULL) {
        return fmi3Error;
    }
    SnapshotHeader header;
    if (serializedState == NULL || FMUState == NULL || size != sizeof header + sizeof(Snapshot)) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: expected %u bytes, got %u",
                  (unsigned)(sizeof header + sizeof(Snapshot)), (unsigned)size);
        return fmi3Error;
    }
    memcpy(&header, serializedState, sizeof header);
    Snapshot snap;
    memcpy(&snap, serializedState + sizeof header, sizeof snap);
    if (header.magic != SNAPSHOT_MAGIC || header.size != sizeof(Snapshot) ||
        snap.phase > PHASE_TERMINATED) {
        LOG_ERROR(inst, "fmi3DeserializeFMUState: not a state of this FMU build");
        return fmi3Error;
    }
    fmi3FMUState out = *FMUState;
    if (fmi3GetFMUState(instance, &out) != fmi3OK) {
        return fmi3Error;
    }
    *(Snapshot *)out = snap;
    *FMUState = out;
    return fmi3OK;
}

/* --------------------------------------------- not provided by this FMU */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetDirectionalDerivative", "no derivatives");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetAdjointDerivative", "no derivatives");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return not_provided(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return not_provided(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalDecimal", "no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalFraction", "no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return not_provided(instance, "fmi3GetShiftDecimal", "no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return not_provided(instance, "fmi3GetShiftFraction", "no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    return not_provided(instance, "fmi3SetIntervalDecimal", "no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return not_provided(instance, "fmi3SetIntervalFraction", "no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return not_provided(instance, "fmi3SetShiftDecimal", "no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return not_provided(instance, "fmi3SetShiftFraction", "no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return not_provided(instance, "fmi3EvaluateDiscreteStates", "hasEventMode is false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate;
    (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined;
    (void)nextEventTime;
    return not_provided(instance, "fmi3UpdateDiscreteStates", "hasEventMode is false");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return not_provided(instance, "fmi3EnterContinuousTimeMode", "Co-Simulation only");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    return not_provided(instance, "fmi3CompletedIntegratorStep", "Co-Simulation only");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return not_provided(instance, "fmi3SetTime", "Co-Simulation only");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates;
    (void)nContinuousStates;
    return not_provided(instance, "fmi3SetContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives;
    (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStateDerivatives", "Co-Simulation only");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    (void)eventIndicators;
    (void)nEventIndicators;
    return not_provided(instance, "fmi3GetEventIndicators", "Co-Simulation only");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates;
    (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals;
    (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNominalsOfContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return not_provided(instance, "fmi3GetNumberOfEventIndicators", "Co-Simulation only");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNumberOfContinuousStates", "Co-Simulation only");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return not_provided(instance, "fmi3EnterStepMode",
                        "no event mode: the instance is in step mode after initialization");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    return not_provided(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference;
    (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition", "Co-Simulation only");
}

/* -------------------------------------------------------- co-simulation */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *inst = instance;
    if (inst == NULL || !in_phase(inst, MASK(PHASE_STEP), "fmi3DoStep")) {
        return fmi3Error;
    }
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL) {
        LOG_ERROR(inst, "fmi3DoStep: the output arguments must not be NULL");
        return fmi3Error;
    }
    ChairModel *m = &inst->now.model;
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = m->time;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        LOG_ERROR(inst,
                  "fmi3DoStep: communicationStepSize must be a positive finite number, "
                  "got %g",
                  communicationStepSize);
        return fmi3Error;
    }
    const double tolerance = 1e-9 * fmax(1.0, fabs(m->time));
    if (!(fabs(currentCommunicationPoint - m->time) <= tolerance)) {
        LOG_ERROR(inst,
                  "fmi3DoStep: currentCommunicationPoint %.17g is not the instance's "
                  "time %.17g",
                  currentCommunicationPoint, m->time);
        return fmi3Error;
    }
    if (communicationStepSize / m->h_internal > 1e9) {
        LOG_ERROR(inst,
                  "fmi3DoStep: a step of %g s is more than 1e9 substeps of h_internal = "
                  "%g s; take shorter steps or raise h_internal",
                  communicationStepSize, m->h_internal);
        return fmi3Error;
    }
    const bool was_engaged = m->brake_engaged;
    const bool was_reversing = m->reversal_braking;
    chair_advance(m, communicationStepSize);
    *lastSuccessfulTime = m->time;
    if (m->brake_engaged != was_engaged) {
        LOG_EVENT(inst, "t = %g: holding brake %s", m->time,
                  m->brake_engaged ? "engaged" : "released");
    }
    if (m->reversal_braking != was_reversing) {
        LOG_EVENT(inst, "t = %g: reversal braking %s", m->time,
                  m->reversal_braking ? "started" : "ended");
    }
    return fmi3OK;
}
