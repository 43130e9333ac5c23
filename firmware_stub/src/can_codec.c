#include "can_codec.h"

#include "crc8.h"

void counter_guard_init(counter_guard_t *guard)
{
    guard->has_last = false;
    guard->last = 0;
}

/* Length, CRC and counter checks shared by both inbound frames; the caller
 * has already unpacked the counter and CRC signals with generated code. */
static can_rx_verdict_t check_frame(const uint8_t *data, uint8_t counter, uint8_t crc,
                                    counter_guard_t *guard)
{
    if (crc8_sae_j1850(data, 7) != crc) {
        return CAN_RX_BAD_CRC;
    }
    if (guard->has_last && guard->last == counter) {
        return CAN_RX_REPEATED_COUNTER;
    }
    guard->has_last = true;
    guard->last = counter;
    return CAN_RX_ACCEPTED;
}

can_rx_verdict_t can_rx_joystick_demand(const uint8_t *data, uint8_t len, counter_guard_t *guard,
                                        velocity_raw_t *out)
{
    struct wheelchair_joystick_demand_t msg;
    if (len != WHEELCHAIR_JOYSTICK_DEMAND_LENGTH ||
        wheelchair_joystick_demand_unpack(&msg, data, len) != 0) {
        return CAN_RX_BAD_LENGTH;
    }
    const can_rx_verdict_t verdict = check_frame(data, msg.counter, msg.crc, guard);
    if (verdict == CAN_RX_ACCEPTED) {
        out->v_raw = msg.v_d;
        out->w_raw = msg.w_d;
    }
    return verdict;
}

can_rx_verdict_t can_rx_odometry(const uint8_t *data, uint8_t len, counter_guard_t *guard,
                                 velocity_raw_t *out)
{
    struct wheelchair_odometry_t msg;
    if (len != WHEELCHAIR_ODOMETRY_LENGTH || wheelchair_odometry_unpack(&msg, data, len) != 0) {
        return CAN_RX_BAD_LENGTH;
    }
    const can_rx_verdict_t verdict = check_frame(data, msg.counter, msg.crc, guard);
    if (verdict == CAN_RX_ACCEPTED) {
        out->v_raw = msg.v;
        out->w_raw = msg.w;
    }
    return verdict;
}

void can_build_motor_command(int16_t v_cmd_raw, int16_t w_cmd_raw, uint8_t flags, uint8_t counter,
                             can_tx_frame_t *frame)
{
    struct wheelchair_motor_command_t msg;
    wheelchair_motor_command_init(&msg);
    msg.v_cmd = v_cmd_raw;
    msg.w_cmd = w_cmd_raw;
    msg.longitudinal_assist = (flags & MOTOR_FLAG_LONGITUDINAL_ASSIST) ? 1u : 0u;
    msg.lateral_assist = (flags & MOTOR_FLAG_LATERAL_ASSIST) ? 1u : 0u;
    msg.safe_stop = (flags & MOTOR_FLAG_SAFE_STOP) ? 1u : 0u;
    msg.counter = counter;
    msg.crc = 0;
    frame->id = CAN_ID_MOTOR_COMMAND;
    frame->len = WHEELCHAIR_MOTOR_COMMAND_LENGTH;
    /* Pack once to get bytes 0..6, then again with the CRC over them. */
    (void)wheelchair_motor_command_pack(frame->data, &msg, sizeof frame->data);
    msg.crc = crc8_sae_j1850(frame->data, 7);
    (void)wheelchair_motor_command_pack(frame->data, &msg, sizeof frame->data);
}

void can_build_controller_status(uint8_t state, uint8_t faults, uint16_t nearest_mm,
                                 int16_t nearest_centideg, uint8_t counter, can_tx_frame_t *frame)
{
    struct wheelchair_controller_status_t msg;
    wheelchair_controller_status_init(&msg);
    msg.state = state;
    msg.fault_sensor_stale = (faults & 0x01u) ? 1u : 0u;
    msg.fault_joystick_stale = (faults & 0x02u) ? 1u : 0u;
    msg.fault_odometry_stale = (faults & 0x04u) ? 1u : 0u;
    msg.fault_sensor_board_lost = (faults & 0x08u) ? 1u : 0u;
    msg.fault_crc_counter_errors = (faults & 0x10u) ? 1u : 0u;
    msg.nearest_d = nearest_mm;
    msg.nearest_theta = nearest_centideg;
    msg.counter = counter;
    msg.crc = 0;
    frame->id = CAN_ID_CONTROLLER_STATUS;
    frame->len = WHEELCHAIR_CONTROLLER_STATUS_LENGTH;
    (void)wheelchair_controller_status_pack(frame->data, &msg, sizeof frame->data);
    msg.crc = crc8_sae_j1850(frame->data, 7);
    (void)wheelchair_controller_status_pack(frame->data, &msg, sizeof frame->data);
}
