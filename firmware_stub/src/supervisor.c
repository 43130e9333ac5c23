#include "supervisor.h"

void freshness_init(freshness_t *freshness, uint32_t start_ms)
{
    freshness->seen = false;
    freshness->last_ms = start_ms;
}

void freshness_mark(freshness_t *freshness, uint32_t now_ms)
{
    freshness->seen = true;
    freshness->last_ms = now_ms;
}

bool freshness_is_stale(const freshness_t *freshness, uint32_t now_ms, uint32_t timeout_ms)
{
    return (uint32_t)(now_ms - freshness->last_ms) > timeout_ms;
}

uint8_t supervisor_faults(const supervisor_inputs_t *inputs)
{
    uint8_t faults = 0;
    if (inputs->sensor_stale) {
        faults |= FAULT_SENSOR_STALE;
    }
    if (inputs->joystick_stale) {
        faults |= FAULT_JOYSTICK_STALE;
    }
    if (inputs->odometry_stale) {
        faults |= FAULT_ODOMETRY_STALE;
    }
    if (inputs->heartbeat_lost || inputs->serial_failed) {
        faults |= FAULT_SENSOR_BOARD_LOST;
    }
    if (inputs->rejected_recently) {
        faults |= FAULT_CRC_COUNTER_ERRORS;
    }
    return faults;
}

controller_state_t supervisor_state(const supervisor_inputs_t *inputs)
{
    if (inputs->serial_failed) {
        return CONTROLLER_STATE_FAULT;
    }
    if ((supervisor_faults(inputs) & FAULT_STOPPING_MASK) != 0) {
        return CONTROLLER_STATE_SAFE_STOP;
    }
    if (!inputs->all_seen) {
        return CONTROLLER_STATE_INIT;
    }
    return CONTROLLER_STATE_RUNNING;
}
