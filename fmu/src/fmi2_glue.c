/*
 * FMI 2.0 Co-Simulation interface of the chair-dynamics model.
 *
 * Bad input (unknown value reference, non-finite or out-of-range value,
 * non-positive step, call in the wrong state) returns fmi2Error with a logged
 * message and leaves the instance exactly as it was, so a master may carry on
 * (or restore a saved FMU state, as the standard suggests).
 */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "variables.h"

typedef struct {
    ChairModel model;
    ChairPhase state;
    double start_time;
} Snapshot;

typedef struct {
    Snapshot now;
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    bool logging_on;
} Instance;

static void log_message(const Instance *inst, fmi2Status status, const char *category,
                        const char *format, ...)
{
    if (inst == NULL || inst->callbacks.logger == NULL) {
        return;
    }
    if (status == fmi2OK && !inst->logging_on) {
        return;
    }
    char message[512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    /* Loggers treat the message as a format string: no stray conversions. */
    for (char *c = message; *c != '\0'; c++) {
        if (*c == '%') {
            *c = '#';
        }
    }
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->instance_name, status,
                           category, message);
}

#define LOG_ERROR(inst, ...) log_message((inst), fmi2Error, "logStatusError", __VA_ARGS__)
#define LOG_EVENT(inst, ...) log_message((inst), fmi2OK, "logEvents", __VA_ARGS__)

/* Whether a variable may be set now; logs the reason if not. */
static bool settable(const Instance *inst, const char *name, int causality, int variability,
                     const char *function)
{
    char why[256];
    if (chair_may_set(name, causality, variability, inst->now.state, why, sizeof why)) {
        return true;
    }
    LOG_ERROR(inst, "%s: %s", function, why);
    return false;
}

static bool in_state(const Instance *inst, unsigned allowed_mask, const char *function)
{
    if ((allowed_mask >> inst->now.state) & 1u) {
        return true;
    }
    LOG_ERROR(inst, "%s must not be called in %s", function, CHAIR_PHASE_NAMES[inst->now.state]);
    return false;
}

#define MASK(s)   (1u << (s))
#define ANY_STATE 0xFu

/* ---------------------------------------------------------------- common */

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
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nCategories; i++) {
        if (categories[i] == NULL || (strcmp(categories[i], "logEvents") != 0 &&
                                      strcmp(categories[i], "logStatusError") != 0)) {
            LOG_ERROR(inst,
                      "fmi2SetDebugLogging: unknown log category '%s' (known: logEvents, "
                      "logStatusError)",
                      categories[i] == NULL ? "(null)" : categories[i]);
            return fmi2Error;
        }
    }
    inst->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) {
        return NULL;
    }
    Instance probe; /* lets errors below be logged before allocation */
    memset(&probe, 0, sizeof probe);
    probe.callbacks = *functions;
    probe.instance_name = (char *)(instanceName != NULL ? instanceName : "?");
    if (instanceName == NULL || instanceName[0] == '\0') {
        LOG_ERROR(&probe, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        LOG_ERROR(&probe, "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        LOG_ERROR(&probe,
                  "fmi2Instantiate: GUID '%s' does not match this binary's '%s'; the "
                  "modelDescription.xml and the binary come from different builds",
                  fmuGUID == NULL ? "(null)" : fmuGUID, INSTANTIATION_TOKEN);
        return NULL;
    }
    const size_t name_len = strlen(instanceName) + 1;
    Instance *inst;
    char *name;
    if (functions->allocateMemory != NULL && functions->freeMemory != NULL) {
        inst = functions->allocateMemory(1, sizeof *inst);
        name = functions->allocateMemory(1, name_len);
    } else {
        inst = calloc(1, sizeof *inst);
        name = calloc(1, name_len);
    }
    if (inst == NULL || name == NULL) {
        LOG_ERROR(&probe, "fmi2Instantiate: out of memory");
        if (functions->freeMemory != NULL && functions->allocateMemory != NULL) {
            functions->freeMemory(inst);
            functions->freeMemory(name);
        } else {
            free(inst);
            free(name);
        }
        return NULL;
    }
    memcpy(name, instanceName, name_len);
    inst->instance_name = name;
    inst->callbacks = *functions;
    inst->logging_on = loggingOn != fmi2False;
    chair_set_defaults(&inst->now.model);
    inst->now.state = PHASE_INSTANTIATED;
    inst->now.start_time = 0.0;
    return inst;
}

static void release(const fmi2CallbackFunctions *callbacks, void *p)
{
    if (callbacks->allocateMemory != NULL && callbacks->freeMemory != NULL) {
        callbacks->freeMemory(p);
    } else {
        free(p);
    }
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return;
    }
    const fmi2CallbackFunctions callbacks = inst->callbacks;
    release(&callbacks, inst->instance_name);
    release(&callbacks, inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    Instance *inst = (Instance *)c;
    if (inst == NULL || !in_state(inst, MASK(PHASE_INSTANTIATED), "fmi2SetupExperiment")) {
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        LOG_ERROR(inst, "fmi2SetupExperiment: startTime must be finite, got %g", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        LOG_ERROR(inst, "fmi2SetupExperiment: stopTime %g is before startTime %g", stopTime,
                  startTime);
        return fmi2Error;
    }
    inst->now.start_time = startTime;
    inst->now.model.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || !in_state(inst, MASK(PHASE_INSTANTIATED), "fmi2EnterInitializationMode")) {
        return fmi2Error;
    }
    inst->now.state = PHASE_INITIALIZATION;
    chair_reset_state(&inst->now.model, inst->now.start_time);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || !in_state(inst, MASK(PHASE_INITIALIZATION), "fmi2ExitInitializationMode")) {
        return fmi2Error;
    }
    chair_reset_state(&inst->now.model, inst->now.start_time);
    inst->now.state = PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || !in_state(inst, MASK(PHASE_STEP), "fmi2Terminate")) {
        return fmi2Error;
    }
    inst->now.state = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    chair_set_defaults(&inst->now.model);
    inst->now.state = PHASE_INSTANTIATED;
    inst->now.start_time = 0.0;
    return fmi2OK;
}

/* ---------------------------------------------------------- get and set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(inst, "fmi2GetReal: vr and value must not be NULL");
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        const ChairRealVariable *var = chair_find_real(vr[i]);
        if (var == NULL) {
            LOG_ERROR(inst, "fmi2GetReal: unknown value reference %u (see modelDescription.xml)",
                      vr[i]);
            return fmi2Error;
        }
        value[i] = *chair_real_field(&inst->now.model, var);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(inst, "fmi2SetReal: vr and value must not be NULL");
        return fmi2Error;
    }
    /* Check everything first so a refused call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        const ChairRealVariable *var = chair_find_real(vr[i]);
        if (var == NULL) {
            LOG_ERROR(inst, "fmi2SetReal: unknown value reference %u (see modelDescription.xml)",
                      vr[i]);
            return fmi2Error;
        }
        if (!settable(inst, var->name, var->causality, var->variability, "fmi2SetReal")) {
            return fmi2Error;
        }
        char why[256];
        if (!chair_real_value_ok(var, value[i], why, sizeof why)) {
            LOG_ERROR(inst, "fmi2SetReal: %s", why);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        *chair_real_field(&inst->now.model, chair_find_real(vr[i])) = value[i];
    }
    chair_after_set(&inst->now.model, inst->now.state, inst->now.start_time);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    (void)value;
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (nvr > 0) {
        LOG_ERROR(inst,
                  "fmi2GetInteger: unknown value reference %u (the model has no Integer "
                  "variables)",
                  vr == NULL ? 0u : vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    return fmi2GetInteger(c, vr, nvr, (fmi2Integer *)value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(inst, "fmi2GetBoolean: vr and value must not be NULL");
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        const ChairBooleanVariable *var = chair_find_boolean(vr[i]);
        if (var == NULL) {
            LOG_ERROR(inst, "fmi2GetBoolean: unknown value reference %u (see modelDescription.xml)",
                      vr[i]);
            return fmi2Error;
        }
        value[i] = *chair_boolean_field(&inst->now.model, var) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(inst, "fmi2SetBoolean: vr and value must not be NULL");
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        const ChairBooleanVariable *var = chair_find_boolean(vr[i]);
        if (var == NULL) {
            LOG_ERROR(inst, "fmi2SetBoolean: unknown value reference %u (see modelDescription.xml)",
                      vr[i]);
            return fmi2Error;
        }
        if (!settable(inst, var->name, var->causality, var->variability, "fmi2SetBoolean")) {
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        *chair_boolean_field(&inst->now.model, chair_find_boolean(vr[i])) = value[i] != fmi2False;
    }
    chair_after_set(&inst->now.model, inst->now.state, inst->now.start_time);
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)value;
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (nvr > 0) {
        LOG_ERROR(inst,
                  "fmi2GetString: unknown value reference %u (the model has no String "
                  "variables)",
                  vr == NULL ? 0u : vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    return fmi2GetString(c, vr, nvr, (fmi2String *)value);
}

/* ------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (FMUstate == NULL) {
        LOG_ERROR(inst, "fmi2GetFMUstate: FMUstate must not be NULL");
        return fmi2Error;
    }
    Snapshot *snap = *FMUstate;
    if (snap == NULL) {
        snap = inst->callbacks.allocateMemory != NULL && inst->callbacks.freeMemory != NULL
                   ? inst->callbacks.allocateMemory(1, sizeof *snap)
                   : calloc(1, sizeof *snap);
        if (snap == NULL) {
            LOG_ERROR(inst, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    *snap = inst->now;
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (FMUstate == NULL) {
        LOG_ERROR(inst, "fmi2SetFMUstate: FMUstate must not be NULL");
        return fmi2Error;
    }
    inst->now = *(const Snapshot *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (FMUstate != NULL && *FMUstate != NULL) {
        release(&inst->callbacks, *FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

/* Serialized layout: magic, size of the snapshot, the snapshot bytes. */
#define SNAPSHOT_MAGIC 0x43484149u /* "CHAI" */

typedef struct {
    unsigned magic;
    unsigned size;
} SnapshotHeader;

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    Instance *inst = (Instance *)c;
    if (inst == NULL || size == NULL) {
        return fmi2Error;
    }
    *size = sizeof(SnapshotHeader) + sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    if (FMUstate == NULL || serializedState == NULL ||
        size < sizeof(SnapshotHeader) + sizeof(Snapshot)) {
        LOG_ERROR(inst, "fmi2SerializeFMUstate: need a state and a buffer of %u bytes",
                  (unsigned)(sizeof(SnapshotHeader) + sizeof(Snapshot)));
        return fmi2Error;
    }
    const SnapshotHeader header = { SNAPSHOT_MAGIC, (unsigned)sizeof(Snapshot) };
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return fmi2Error;
    }
    SnapshotHeader header;
    if (serializedState == NULL || FMUstate == NULL || size != sizeof header + sizeof(Snapshot)) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: expected %u bytes, got %u",
                  (unsigned)(sizeof header + sizeof(Snapshot)), (unsigned)size);
        return fmi2Error;
    }
    memcpy(&header, serializedState, sizeof header);
    if (header.magic != SNAPSHOT_MAGIC || header.size != sizeof(Snapshot)) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: not a state of this FMU build");
        return fmi2Error;
    }
    Snapshot snap;
    memcpy(&snap, serializedState + sizeof header, sizeof snap);
    if (snap.state > PHASE_TERMINATED) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: corrupt state");
        return fmi2Error;
    }
    fmi2FMUstate out = *FMUstate;
    if (fmi2GetFMUstate(c, &out) != fmi2OK) {
        return fmi2Error;
    }
    *(Snapshot *)out = snap;
    *FMUstate = out;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    LOG_ERROR((Instance *)c, "fmi2GetDirectionalDerivative: not provided by this FMU");
    return fmi2Error;
}

/* -------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    LOG_ERROR((Instance *)c, "fmi2SetRealInputDerivatives: inputs are held constant over a step "
                             "(canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    LOG_ERROR((Instance *)c,
              "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *inst = (Instance *)c;
    if (inst == NULL || !in_state(inst, MASK(PHASE_STEP), "fmi2DoStep")) {
        return fmi2Error;
    }
    ChairModel *m = &inst->now.model;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        LOG_ERROR(inst,
                  "fmi2DoStep: communicationStepSize must be a positive finite number, "
                  "got %g",
                  communicationStepSize);
        return fmi2Error;
    }
    const double tolerance = 1e-9 * fmax(1.0, fabs(m->time));
    if (!(fabs(currentCommunicationPoint - m->time) <= tolerance)) {
        LOG_ERROR(inst,
                  "fmi2DoStep: currentCommunicationPoint %.17g is not the instance's "
                  "time %.17g",
                  currentCommunicationPoint, m->time);
        return fmi2Error;
    }
    if (communicationStepSize / m->h_internal > 1e9) {
        LOG_ERROR(inst,
                  "fmi2DoStep: a step of %g s is more than 1e9 substeps of h_internal = "
                  "%g s; take shorter steps or raise h_internal",
                  communicationStepSize, m->h_internal);
        return fmi2Error;
    }
    const bool was_engaged = m->brake_engaged;
    const bool was_reversing = m->reversal_braking;
    chair_advance(m, communicationStepSize);
    if (m->brake_engaged != was_engaged) {
        LOG_EVENT(inst, "t = %g: holding brake %s", m->time,
                  m->brake_engaged ? "engaged" : "released");
    }
    if (m->reversal_braking != was_reversing) {
        LOG_EVENT(inst, "t = %g: reversal braking %s", m->time,
                  m->reversal_braking ? "started" : "ended");
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    LOG_ERROR((Instance *)c,
              "fmi2CancelStep: fmi2DoStep never returns fmi2Pending, nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    LOG_ERROR((Instance *)c,
              "fmi2GetStatus: no asynchronous status (fmi2DoStep never returns fmi2Pending)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || value == NULL) {
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->now.model.time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || value == NULL) {
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = fmi2False; /* the model never asks to stop */
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
