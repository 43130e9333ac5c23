/*
 * The variable table of config.h as data, shared by the FMI 2 and FMI 3
 * glue: look-up by value reference, the field a variable lives in, and the
 * rules for when a variable may be set and to what.
 */
#ifndef CHAIR_VARIABLES_H
#define CHAIR_VARIABLES_H

#include <stdbool.h>
#include <stddef.h>

#include "model.h"

typedef struct {
    unsigned vr;
    const char *name;
    int causality;
    int variability;
    double min;
    double max;
    size_t offset;
} ChairRealVariable;

typedef struct {
    unsigned vr;
    const char *name;
    int causality;
    int variability;
    size_t offset;
} ChairBooleanVariable;

/* Where the instance is in its life: what may be set depends on it. */
typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP, PHASE_TERMINATED } ChairPhase;

extern const char *const CHAIR_PHASE_NAMES[];

const ChairRealVariable *chair_find_real(unsigned vr);
const ChairBooleanVariable *chair_find_boolean(unsigned vr);
double *chair_real_field(ChairModel *m, const ChairRealVariable *var);
bool *chair_boolean_field(ChairModel *m, const ChairBooleanVariable *var);

/*
 * Whether a variable of this causality/variability may be set in `phase`.
 * On refusal writes the reason (naming the variable and the fix) to `why`.
 */
bool chair_may_set(const char *name, int causality, int variability, ChairPhase phase, char *why,
                   size_t why_size);

/* Whether `value` is acceptable for `var`; on refusal the reason goes to `why`. */
bool chair_real_value_ok(const ChairRealVariable *var, double value, char *why, size_t why_size);

/* After a successful set: keep the pose and derived outputs consistent. */
void chair_after_set(ChairModel *m, ChairPhase phase, double start_time);

#endif /* CHAIR_VARIABLES_H */
