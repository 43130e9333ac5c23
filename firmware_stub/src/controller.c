#include "controller.h"

#include <math.h>
#include <string.h>

controller_config_t controller_default_config(void)
{
    controller_config_t config;
    config.mode = CONTROLLER_MODE_ASSIST;
    config.assist.d_stop_m = ASSIST_DEFAULT_D_STOP_M;
    config.assist.d_max_m = ASSIST_DEFAULT_D_MAX_M;
    config.supervisor.joystick_timeout_ms = SUPERVISOR_DEFAULT_JOYSTICK_TIMEOUT_MS;
    config.supervisor.odometry_timeout_ms = SUPERVISOR_DEFAULT_ODOMETRY_TIMEOUT_MS;
    config.supervisor.sensor_timeout_ms = SUPERVISOR_DEFAULT_SENSOR_TIMEOUT_MS;
    config.supervisor.heartbeat_timeout_ms = SUPERVISOR_DEFAULT_HEARTBEAT_TIMEOUT_MS;
    return config;
}

void controller_init(controller_t *ctl, const controller_config_t *config, uint32_t now_ms)
{
    memset(ctl, 0, sizeof *ctl);
    ctl->config = *config;
    ctl->start_ms = now_ms;
    freshness_init(&ctl->joystick, now_ms);
    freshness_init(&ctl->odometry, now_ms);
    freshness_init(&ctl->heartbeat, now_ms);
    counter_guard_init(&ctl->joystick_guard);
    counter_guard_init(&ctl->odometry_guard);
    sensor_table_init(&ctl->sensors);
    sensor_rx_init(&ctl->mavlink);
    /* Make the first poll send a command and a status straight away. */
    ctl->last_command_ms = now_ms - CONTROLLER_COMMAND_PERIOD_MS;
    ctl->last_status_ms = now_ms - CONTROLLER_STATUS_PERIOD_MS;
    ctl->last_command.state = CONTROLLER_STATE_INIT;
}

supervisor_inputs_t controller_supervisor_inputs(const controller_t *ctl, uint32_t now_ms)
{
    const supervisor_params_t *p = &ctl->config.supervisor;
    supervisor_inputs_t in;
    in.joystick_stale = freshness_is_stale(&ctl->joystick, now_ms, p->joystick_timeout_ms);
    in.rejected_recently = ctl->rejected_ever &&
                           (uint32_t)(now_ms - ctl->last_reject_ms) <= SUPERVISOR_CRC_FAULT_HOLD_MS;
    if (ctl->config.mode == CONTROLLER_MODE_PASSTHROUGH) {
        in.odometry_stale = false;
        in.sensor_stale = false;
        in.heartbeat_lost = false;
        in.serial_failed = false;
        in.all_seen = ctl->joystick.seen;
        return in;
    }
    in.odometry_stale = freshness_is_stale(&ctl->odometry, now_ms, p->odometry_timeout_ms);
    in.heartbeat_lost = freshness_is_stale(&ctl->heartbeat, now_ms, p->heartbeat_timeout_ms);
    in.serial_failed = ctl->serial_failed;
    const bool sensors_seen = sensor_table_any_seen(&ctl->sensors);
    if (sensors_seen) {
        in.sensor_stale = sensor_table_any_stale(&ctl->sensors, now_ms, p->sensor_timeout_ms);
    } else {
        /* Before the first reading the ring gets its timeout from start-up,
         * as the other inputs do. */
        in.sensor_stale = (uint32_t)(now_ms - ctl->start_ms) > p->sensor_timeout_ms;
    }
    in.all_seen = ctl->joystick.seen && ctl->odometry.seen && ctl->heartbeat.seen && sensors_seen;
    return in;
}

controller_state_t controller_state(const controller_t *ctl, uint32_t now_ms)
{
    const supervisor_inputs_t in = controller_supervisor_inputs(ctl, now_ms);
    return supervisor_state(&in);
}

static void note_reject(controller_t *ctl, uint32_t now_ms)
{
    ctl->rejected_ever = true;
    ctl->last_reject_ms = now_ms;
}

/* The MOTOR_COMMAND for the current inputs, sent now. */
static void emit_command(controller_t *ctl, uint32_t now_ms, can_tx_frame_t *frame)
{
    const controller_state_t state = controller_state(ctl, now_ms);
    int16_t v_cmd = 0;
    int16_t w_cmd = 0;
    uint8_t flags = 0;
    if (state != CONTROLLER_STATE_RUNNING) {
        flags = MOTOR_FLAG_SAFE_STOP;
    } else if (ctl->config.mode == CONTROLLER_MODE_PASSTHROUGH) {
        v_cmd = ctl->demand.v_raw;
        w_cmd = ctl->demand.w_raw;
    } else {
        const nearest_obstacle_t nearest =
            sensor_table_nearest(&ctl->sensors, now_ms, ctl->config.supervisor.sensor_timeout_ms);
        assist_input_t in;
        in.v_d = (float)ctl->demand.v_raw * 0.001f;
        in.w_d = (float)ctl->demand.w_raw * 0.001f;
        in.v = (float)ctl->measured.v_raw * 0.001f;
        in.w = (float)ctl->measured.w_raw * 0.001f;
        in.has_obstacle = nearest.found;
        in.d_m = nearest.distance_m;
        in.theta_deg = nearest.bearing_deg;
        assist_output_t out;
        assist_compute(&ctl->config.assist, &in, &out);
        v_cmd = assist_apply_gain_raw(ctl->demand.v_raw, out.f_v);
        w_cmd = assist_apply_gain_raw(ctl->demand.w_raw, out.f_w);
        flags = (uint8_t)((out.longitudinal_active ? MOTOR_FLAG_LONGITUDINAL_ASSIST : 0u) |
                          (out.lateral_active ? MOTOR_FLAG_LATERAL_ASSIST : 0u));
    }
    can_build_motor_command(v_cmd, w_cmd, flags, ctl->motor_counter, frame);
    ctl->motor_counter = (uint8_t)(ctl->motor_counter + 1u);
    ctl->last_command_ms = now_ms;
    ctl->last_command.demand_v_raw = ctl->demand.v_raw;
    ctl->last_command.demand_w_raw = ctl->demand.w_raw;
    ctl->last_command.command_v_raw = v_cmd;
    ctl->last_command.command_w_raw = w_cmd;
    ctl->last_command.flags = flags;
    ctl->last_command.state = state;
    ctl->stats.motor_commands_sent++;
    if (flags & MOTOR_FLAG_SAFE_STOP) {
        ctl->stats.safe_stop_commands++;
    }
}

static void emit_status(controller_t *ctl, uint32_t now_ms, can_tx_frame_t *frame)
{
    const supervisor_inputs_t in = controller_supervisor_inputs(ctl, now_ms);
    uint16_t nearest_mm = 0xFFFFu;
    int16_t nearest_centideg = 0;
    if (ctl->config.mode != CONTROLLER_MODE_PASSTHROUGH) {
        const nearest_obstacle_t nearest =
            sensor_table_nearest(&ctl->sensors, now_ms, ctl->config.supervisor.sensor_timeout_ms);
        if (nearest.found) {
            const float mm = nearest.distance_m * 1000.0f + 0.5f;
            nearest_mm = mm >= 65534.0f ? 65534u : (uint16_t)mm;
            const float cdeg = assist_wrap_deg(nearest.bearing_deg) * 100.0f;
            nearest_centideg = (int16_t)lroundf(cdeg);
        }
    }
    can_build_controller_status((uint8_t)supervisor_state(&in), supervisor_faults(&in), nearest_mm,
                                nearest_centideg, ctl->status_counter, frame);
    ctl->status_counter = (uint8_t)(ctl->status_counter + 1u);
    ctl->last_status_ms = now_ms;
    ctl->stats.status_sent++;
}

size_t controller_on_can(controller_t *ctl, uint32_t id, bool flagged, const uint8_t *data,
                         uint8_t len, uint32_t now_ms, can_tx_frame_t out[CONTROLLER_MAX_TX])
{
    ctl->stats.can_frames++;
    if (flagged || (id != CAN_ID_JOYSTICK_DEMAND && id != CAN_ID_ODOMETRY)) {
        ctl->stats.can_ignored++;
        return 0;
    }
    velocity_raw_t value;
    const bool is_joystick = id == CAN_ID_JOYSTICK_DEMAND;
    const can_rx_verdict_t verdict =
        is_joystick ? can_rx_joystick_demand(data, len, &ctl->joystick_guard, &value)
                    : can_rx_odometry(data, len, &ctl->odometry_guard, &value);
    switch (verdict) {
    case CAN_RX_ACCEPTED:
        break;
    case CAN_RX_BAD_LENGTH:
        ctl->stats.can_bad_length++;
        return 0;
    case CAN_RX_BAD_CRC:
        ctl->stats.can_bad_crc++;
        note_reject(ctl, now_ms);
        return 0;
    case CAN_RX_REPEATED_COUNTER:
    default:
        ctl->stats.can_repeated_counter++;
        note_reject(ctl, now_ms);
        return 0;
    }
    if (!is_joystick) {
        ctl->measured = value;
        freshness_mark(&ctl->odometry, now_ms);
        ctl->stats.odometry_accepted++;
        return 0;
    }
    ctl->demand = value;
    freshness_mark(&ctl->joystick, now_ms);
    ctl->stats.joystick_accepted++;
    emit_command(ctl, now_ms, &out[0]);
    return 1;
}

void controller_on_serial(controller_t *ctl, const uint8_t *bytes, size_t count, uint32_t now_ms)
{
    sensor_rx_feed(&ctl->mavlink, bytes, count, now_ms, &ctl->sensors, &ctl->heartbeat);
}

void controller_set_serial_failed(controller_t *ctl, bool failed)
{
    ctl->serial_failed = failed;
}

size_t controller_poll(controller_t *ctl, uint32_t now_ms, can_tx_frame_t out[CONTROLLER_MAX_TX])
{
    size_t n = 0;
    if ((uint32_t)(now_ms - ctl->last_command_ms) >= CONTROLLER_COMMAND_PERIOD_MS) {
        emit_command(ctl, now_ms, &out[n++]);
    }
    if ((uint32_t)(now_ms - ctl->last_status_ms) >= CONTROLLER_STATUS_PERIOD_MS) {
        emit_status(ctl, now_ms, &out[n++]);
    }
    return n;
}

uint32_t controller_ms_until_due(const controller_t *ctl, uint32_t now_ms)
{
    const uint32_t since_command = (uint32_t)(now_ms - ctl->last_command_ms);
    const uint32_t since_status = (uint32_t)(now_ms - ctl->last_status_ms);
    const uint32_t to_command = since_command >= CONTROLLER_COMMAND_PERIOD_MS
                                    ? 0u
                                    : CONTROLLER_COMMAND_PERIOD_MS - since_command;
    const uint32_t to_status = since_status >= CONTROLLER_STATUS_PERIOD_MS
                                   ? 0u
                                   : CONTROLLER_STATUS_PERIOD_MS - since_status;
    return to_command < to_status ? to_command : to_status;
}
