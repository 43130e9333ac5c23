#include "variables.h"

#include <math.h>
#include <stdio.h>

static const ChairRealVariable REAL_VARIABLES[] = {
#define REAL_ROW(field, vr, causality, variability, start, min, max, unit, desc)                   \
    { vr, #field, causality, variability, min, max, offsetof(ChairModel, field) },
    CHAIR_REAL_VARIABLES(REAL_ROW)
#undef REAL_ROW
};
static const size_t N_REAL = sizeof REAL_VARIABLES / sizeof REAL_VARIABLES[0];

static const ChairBooleanVariable BOOLEAN_VARIABLES[] = {
#define BOOL_ROW(field, vr, causality, variability, start, desc)                                   \
    { vr, #field, causality, variability, offsetof(ChairModel, field) },
    CHAIR_BOOLEAN_VARIABLES(BOOL_ROW)
#undef BOOL_ROW
};
static const size_t N_BOOLEAN = sizeof BOOLEAN_VARIABLES / sizeof BOOLEAN_VARIABLES[0];

const char *const CHAIR_PHASE_NAMES[] = { "instantiated", "initialization mode", "step mode",
                                          "terminated" };

const ChairRealVariable *chair_find_real(unsigned vr)
{
    for (size_t i = 0; i < N_REAL; i++) {
        if (REAL_VARIABLES[i].vr == vr) {
            return &REAL_VARIABLES[i];
        }
    }
    return NULL;
}

const ChairBooleanVariable *chair_find_boolean(unsigned vr)
{
    for (size_t i = 0; i < N_BOOLEAN; i++) {
        if (BOOLEAN_VARIABLES[i].vr == vr) {
            return &BOOLEAN_VARIABLES[i];
        }
    }
    return NULL;
}

double *chair_real_field(ChairModel *m, const ChairRealVariable *var)
{
    return (double *)((char *)m + var->offset);
}

bool *chair_boolean_field(ChairModel *m, const ChairBooleanVariable *var)
{
    return (bool *)((char *)m + var->offset);
}

bool chair_may_set(const char *name, int causality, int variability, ChairPhase phase, char *why,
                   size_t why_size)
{
    if (causality == C_OUTPUT || causality == C_INDEPENDENT) {
        snprintf(why, why_size, "'%s' is %s and cannot be set", name,
                 causality == C_OUTPUT ? "an output" : "the independent variable");
        return false;
    }
    if (phase == PHASE_TERMINATED) {
        snprintf(why, why_size, "'%s' cannot be set after terminate; reset the instance first",
                 name);
        return false;
    }
    if (variability == V_FIXED && phase == PHASE_STEP) {
        snprintf(why, why_size,
                 "'%s' is a fixed parameter and can only be set before the end of "
                 "initialization (or after a reset)",
                 name);
        return false;
    }
    return true;
}

bool chair_real_value_ok(const ChairRealVariable *var, double value, char *why, size_t why_size)
{
    if (!isfinite(value)) {
        snprintf(why, why_size, "'%s' must be a finite number, got %g", var->name, value);
        return false;
    }
    if (value < var->min || value > var->max) {
        snprintf(why, why_size, "'%s' = %g is outside its range [%g, %g]", var->name, value,
                 var->min, var->max);
        return false;
    }
    return true;
}

void chair_after_set(ChairModel *m, ChairPhase phase, double start_time)
{
    if (phase != PHASE_STEP) {
        /* Before the first step the pose follows the initial-pose parameters. */
        chair_reset_state(m, start_time);
    } else {
        chair_update_outputs(m);
    }
}
