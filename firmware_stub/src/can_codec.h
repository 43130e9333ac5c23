/* The wheelchair CAN contract (src/hilbench/protocol/wheelchair.dbc) on top of the
 * pack/unpack code that `cantools generate_c_source` writes at build time:
 * validity checks (length, CRC, alive counter) and frame builders. */
#ifndef WHEELCHAIR_CAN_CODEC_H
#define WHEELCHAIR_CAN_CODEC_H

#include <stdbool.h>
#include <stdint.h>

#include "wheelchair.h"

#define CAN_ID_JOYSTICK_DEMAND   WHEELCHAIR_JOYSTICK_DEMAND_FRAME_ID
#define CAN_ID_ODOMETRY          WHEELCHAIR_ODOMETRY_FRAME_ID
#define CAN_ID_MOTOR_COMMAND     WHEELCHAIR_MOTOR_COMMAND_FRAME_ID
#define CAN_ID_CONTROLLER_STATUS WHEELCHAIR_CONTROLLER_STATUS_FRAME_ID
#define CAN_FRAME_LEN            8u

/* MOTOR_COMMAND.flags bits (docs/contracts/can.md). */
#define MOTOR_FLAG_LONGITUDINAL_ASSIST 0x01u
#define MOTOR_FLAG_LATERAL_ASSIST      0x02u
#define MOTOR_FLAG_SAFE_STOP           0x04u

typedef enum {
    CAN_RX_ACCEPTED = 0,
    CAN_RX_BAD_LENGTH,
    CAN_RX_BAD_CRC,
    CAN_RX_REPEATED_COUNTER
} can_rx_verdict_t;

/* Remembers the last accepted alive counter of one frame ID. */
typedef struct {
    bool has_last;
    uint8_t last;
} counter_guard_t;

/* A velocity pair as on the wire: int16, 0.001 m/s and 0.001 rad/s. */
typedef struct {
    int16_t v_raw;
    int16_t w_raw;
} velocity_raw_t;

typedef struct {
    uint32_t id;
    uint8_t len;
    uint8_t data[8];
} can_tx_frame_t;

void counter_guard_init(counter_guard_t *guard);

/* Checks a JOYSTICK_DEMAND payload and decodes it into *out. The guard
 * advances only on acceptance. */
can_rx_verdict_t can_rx_joystick_demand(const uint8_t *data, uint8_t len, counter_guard_t *guard,
                                        velocity_raw_t *out);

/* Same for ODOMETRY. */
can_rx_verdict_t can_rx_odometry(const uint8_t *data, uint8_t len, counter_guard_t *guard,
                                 velocity_raw_t *out);

/* Builds a MOTOR_COMMAND frame with its counter and CRC. */
void can_build_motor_command(int16_t v_cmd_raw, int16_t w_cmd_raw, uint8_t flags, uint8_t counter,
                             can_tx_frame_t *frame);

/* Builds a CONTROLLER_STATUS frame. nearest_mm 0xFFFF means none. */
void can_build_controller_status(uint8_t state, uint8_t faults, uint16_t nearest_mm,
                                 int16_t nearest_centideg, uint8_t counter, can_tx_frame_t *frame);

#endif
