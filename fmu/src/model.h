/*
 * Chair dynamics: the state of one instance and the functions that advance
 * it. Independent of FMI so it can be reasoned about (and tested) on its own.
 */
#ifndef CHAIR_MODEL_H
#define CHAIR_MODEL_H

#include <stdbool.h>

#include "config.h"

typedef struct {
#define CHAIR_REAL_FIELD(field, vr, causality, variability, start, min, max, unit, desc)           \
    double field;
    CHAIR_REAL_VARIABLES(CHAIR_REAL_FIELD)
#undef CHAIR_REAL_FIELD
#define CHAIR_BOOL_FIELD(field, vr, causality, variability, start, desc) bool field;
    CHAIR_BOOLEAN_VARIABLES(CHAIR_BOOL_FIELD)
#undef CHAIR_BOOL_FIELD
} ChairModel;

/* Every variable to its start value; the pose to (x0, y0, heading0), at rest. */
void chair_set_defaults(ChairModel *m);

/* The state (pose, velocities, brake) to its initial value at time t0. */
void chair_reset_state(ChairModel *m, double t0);

/* Advance by h > 0 seconds with the current inputs (caller validated h). */
void chair_advance(ChairModel *m, double h);

/* Recompute the derived outputs (wheel speeds) from the state. */
void chair_update_outputs(ChairModel *m);

#endif /* CHAIR_MODEL_H */
