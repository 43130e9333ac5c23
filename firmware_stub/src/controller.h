/* The whole reference DUT without its I/O: feeds on CAN payloads, serial
 * bytes and the clock, and produces the frames to send. The Linux runtime,
 * the C tests and the fuzzers all drive this same object. No heap. */
#ifndef WHEELCHAIR_CONTROLLER_H
#define WHEELCHAIR_CONTROLLER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "assist.h"
#include "can_codec.h"
#include "sensor_rx.h"
#include "sensor_table.h"
#include "supervisor.h"

/* MOTOR_COMMAND goes out at least this often (docs/contracts/can.md). */
#define CONTROLLER_COMMAND_PERIOD_MS 20u
/* CONTROLLER_STATUS period (docs/contracts/can.md). */
#define CONTROLLER_STATUS_PERIOD_MS 100u
/* Most frames one call can emit. */
#define CONTROLLER_MAX_TX 2u

typedef enum {
    /* The paper's controller with the safe-stop supervisor. */
    CONTROLLER_MODE_ASSIST = 0,
    /* Test DUT: forwards the demand unchanged, ignores sensors and
     * odometry; stops only when the joystick itself goes stale. */
    CONTROLLER_MODE_PASSTHROUGH = 1
} controller_mode_t;

typedef struct {
    controller_mode_t mode;
    assist_params_t assist;
    supervisor_params_t supervisor;
} controller_config_t;

typedef struct {
    uint32_t can_frames;  /* every frame handed to controller_on_can */
    uint32_t can_ignored; /* other IDs, extended/RTR/error frames */
    uint32_t can_bad_length;
    uint32_t can_bad_crc;
    uint32_t can_repeated_counter;
    uint32_t joystick_accepted;
    uint32_t odometry_accepted;
    uint32_t motor_commands_sent;
    uint32_t status_sent;
    uint32_t safe_stop_commands; /* commands sent with the safe-stop flag */
} controller_stats_t;

/* What the last MOTOR_COMMAND said and why; for tests and logging. */
typedef struct {
    int16_t demand_v_raw;
    int16_t demand_w_raw;
    int16_t command_v_raw;
    int16_t command_w_raw;
    uint8_t flags;
    controller_state_t state;
} controller_last_command_t;

typedef struct {
    controller_config_t config;
    uint32_t start_ms;
    freshness_t joystick;
    freshness_t odometry;
    freshness_t heartbeat;
    counter_guard_t joystick_guard;
    counter_guard_t odometry_guard;
    velocity_raw_t demand;
    velocity_raw_t measured;
    sensor_table_t sensors;
    sensor_rx_t mavlink;
    bool serial_failed;
    bool rejected_ever;
    uint32_t last_reject_ms;
    uint8_t motor_counter;
    uint8_t status_counter;
    uint32_t last_command_ms;
    uint32_t last_status_ms;
    controller_last_command_t last_command;
    controller_stats_t stats;
} controller_t;

/* Default configuration: assist mode, the documented defaults
 * (docs/design.md#reference-controller). */
controller_config_t controller_default_config(void);

void controller_init(controller_t *ctl, const controller_config_t *config, uint32_t now_ms);

/* One received CAN frame. flagged is true for extended, RTR and error
 * frames (never ours). Writes at most one frame (the MOTOR_COMMAND
 * answering a valid JOYSTICK_DEMAND) to out and returns how many. */
size_t controller_on_can(controller_t *ctl, uint32_t id, bool flagged, const uint8_t *data,
                         uint8_t len, uint32_t now_ms, can_tx_frame_t out[CONTROLLER_MAX_TX]);

/* Bytes read from the ultrasonic serial port. */
void controller_on_serial(controller_t *ctl, const uint8_t *bytes, size_t count, uint32_t now_ms);

/* The serial device failed (true) or was reopened (false). */
void controller_set_serial_failed(controller_t *ctl, bool failed);

/* Emits what the clock makes due: a MOTOR_COMMAND when none went out for
 * CONTROLLER_COMMAND_PERIOD_MS, a CONTROLLER_STATUS every
 * CONTROLLER_STATUS_PERIOD_MS. Returns the number of frames written. */
size_t controller_poll(controller_t *ctl, uint32_t now_ms, can_tx_frame_t out[CONTROLLER_MAX_TX]);

/* Milliseconds until controller_poll has something to do (0: now). */
uint32_t controller_ms_until_due(const controller_t *ctl, uint32_t now_ms);

/* The supervisor's view right now (state and fault bits). */
supervisor_inputs_t controller_supervisor_inputs(const controller_t *ctl, uint32_t now_ms);
controller_state_t controller_state(const controller_t *ctl, uint32_t now_ms);

#endif
