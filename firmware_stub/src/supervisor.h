/* Input freshness, fault bits and the controller state of CONTROLLER_STATUS.
 * Pure functions over timestamps; the paper does not cover lost inputs, a
 * deployable controller must (docs/design.md#reference-controller). */
#ifndef WHEELCHAIR_SUPERVISOR_H
#define WHEELCHAIR_SUPERVISOR_H

#include <stdbool.h>
#include <stdint.h>

#define SUPERVISOR_DEFAULT_JOYSTICK_TIMEOUT_MS  100u
#define SUPERVISOR_DEFAULT_ODOMETRY_TIMEOUT_MS  100u
#define SUPERVISOR_DEFAULT_SENSOR_TIMEOUT_MS    200u
#define SUPERVISOR_DEFAULT_HEARTBEAT_TIMEOUT_MS 3000u
/* How long fault bit4 stays set after the last rejected frame. */
#define SUPERVISOR_CRC_FAULT_HOLD_MS 1000u

/* CONTROLLER_STATUS.state values (DBC). */
typedef enum {
    CONTROLLER_STATE_INIT = 0,
    CONTROLLER_STATE_RUNNING = 1,
    CONTROLLER_STATE_SAFE_STOP = 2,
    CONTROLLER_STATE_FAULT = 3
} controller_state_t;

/* CONTROLLER_STATUS.faults bits (DBC). */
#define FAULT_SENSOR_STALE       0x01u
#define FAULT_JOYSTICK_STALE     0x02u
#define FAULT_ODOMETRY_STALE     0x04u
#define FAULT_SENSOR_BOARD_LOST  0x08u
#define FAULT_CRC_COUNTER_ERRORS 0x10u
#define FAULT_STOPPING_MASK      0x0Fu

typedef struct {
    uint32_t joystick_timeout_ms;
    uint32_t odometry_timeout_ms;
    uint32_t sensor_timeout_ms;
    uint32_t heartbeat_timeout_ms;
} supervisor_params_t;

/* When an input last arrived; before the first one, "last" is the start
 * time, so an input that never comes goes stale after its own timeout. */
typedef struct {
    bool seen;
    uint32_t last_ms;
} freshness_t;

void freshness_init(freshness_t *freshness, uint32_t start_ms);
void freshness_mark(freshness_t *freshness, uint32_t now_ms);
bool freshness_is_stale(const freshness_t *freshness, uint32_t now_ms, uint32_t timeout_ms);

typedef struct {
    bool joystick_stale;
    bool odometry_stale;
    bool sensor_stale;
    bool heartbeat_lost;
    bool all_seen;          /* joystick, odometry, sensors and heartbeat arrived at least once */
    bool rejected_recently; /* a CRC/counter reject within SUPERVISOR_CRC_FAULT_HOLD_MS */
    bool serial_failed;     /* the serial device itself failed (closed, I/O error) */
} supervisor_inputs_t;

/* Fault bits for CONTROLLER_STATUS. */
uint8_t supervisor_faults(const supervisor_inputs_t *inputs);

/* Init until every input has arrived once (unless one times out first);
 * fault while the serial device is gone; safe stop on any stale input;
 * running otherwise. Only running lets the user's demand through. */
controller_state_t supervisor_state(const supervisor_inputs_t *inputs);

#endif
