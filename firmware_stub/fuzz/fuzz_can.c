/* libFuzzer: arbitrary CAN traffic into a controller that is running with
 * good sensor and odometry data and an obstacle ahead, so every branch of
 * the command path is reachable. Input: records of
 *   [id_lo] [id_hi | 0x80 flagged] [len] [8 data bytes] [dt_ms]
 * (12 bytes each). Every emitted frame must satisfy the invariants. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "fuzz_common.h"
#include "sensor_rx.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void seed_sensors(controller_t *ctl, uint32_t now, uint16_t ahead_cm)
{
    static uint8_t buf[1024];
    size_t n = 0;
    mavlink_message_t msg;
    mavlink_msg_heartbeat_pack_chan(1, 158, MAVLINK_COMM_1, &msg, MAV_TYPE_ONBOARD_CONTROLLER,
                                    MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE);
    n += mavlink_msg_to_send_buffer(buf + n, &msg);
    for (uint8_t i = 0; i < 12; ++i) {
        const float yaw = -(float)i * 0.5235988f;
        const float q[4] = { cosf(yaw / 2.0f), 0.0f, 0.0f, sinf(yaw / 2.0f) };
        mavlink_msg_distance_sensor_pack_chan(
            1, 158, MAVLINK_COMM_1, &msg, now, 4, 280, i == 0 ? ahead_cm : (uint16_t)(120 + 10 * i),
            MAV_DISTANCE_SENSOR_ULTRASOUND, i, MAV_SENSOR_ROTATION_CUSTOM, 255, 0.785f, 0.0f, q,
            100);
        n += mavlink_msg_to_send_buffer(buf + n, &msg);
    }
    controller_on_serial(ctl, buf, n, now);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static controller_t ctl;
    const controller_config_t config = controller_default_config();
    uint32_t now = 1000;
    controller_init(&ctl, &config, now);
    seed_sensors(&ctl, now, size > 0 ? (uint16_t)(data[0] * 2u) : 100u);
    can_tx_frame_t out[CONTROLLER_MAX_TX];
    for (size_t off = 1; off + 12 <= size; off += 12) {
        const uint8_t *rec = data + off;
        const uint32_t id = (uint32_t)rec[0] | ((uint32_t)(rec[1] & 0x07u) << 8);
        const bool flagged = (rec[1] & 0x80u) != 0;
        const uint8_t len = (uint8_t)(rec[2] % 9u);
        now += rec[11] % 32u;
        if ((now / 40u) % 2u == 0u) {
            seed_sensors(&ctl, now, (uint16_t)(rec[3] * 2u));
        }
        fuzz_check_outputs(&ctl, out, controller_on_can(&ctl, id, flagged, rec + 3, len, now, out));
        fuzz_check_outputs(&ctl, out, controller_poll(&ctl, now, out));
    }
    return 0;
}
