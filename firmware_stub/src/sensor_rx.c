#include "sensor_rx.h"

#include <math.h>
#include <string.h>

#include "assist.h"

#define RAD_TO_DEG 57.29577951308232f

void sensor_rx_init(sensor_rx_t *rx)
{
    memset(rx, 0, sizeof *rx);
}

bool sensor_rx_bearing_deg(uint8_t orientation, const float quaternion[4], float *bearing_deg)
{
    if (orientation == MAV_SENSOR_ROTATION_CUSTOM) {
        const float w = quaternion[0];
        const float x = quaternion[1];
        const float y = quaternion[2];
        const float z = quaternion[3];
        const float norm2 = w * w + x * x + y * y + z * z;
        /* A zero quaternion is the spec's "invalid"; anything far from unit
         * length is corruption the CRC did not catch. */
        if (!isfinite(norm2) || norm2 < 0.8f || norm2 > 1.2f) {
            return false;
        }
        const float yaw = atan2f(2.0f * (w * z + x * y), 1.0f - 2.0f * (y * y + z * z));
        *bearing_deg = assist_wrap_deg(-yaw * RAD_TO_DEG);
        return true;
    }
    if (orientation <= MAV_SENSOR_ROTATION_YAW_315) {
        *bearing_deg = assist_wrap_deg(-45.0f * (float)orientation);
        return true;
    }
    return false;
}

static void handle_distance_sensor(sensor_rx_t *rx, const mavlink_message_t *msg, uint32_t now_ms,
                                   sensor_table_t *table)
{
    mavlink_distance_sensor_t reading;
    /* decode() zero-fills fields a truncated (MAVLink 2 trimmed) payload lacks. */
    mavlink_msg_distance_sensor_decode(msg, &reading);
    float quaternion[4]; /* copied out: the MAVLink struct is packed */
    memcpy(quaternion, reading.quaternion, sizeof quaternion);
    float bearing_deg = 0.0f;
    if (!sensor_rx_bearing_deg(reading.orientation, quaternion, &bearing_deg)) {
        rx->stats.distance_rejected++;
        return;
    }
    /* max_distance + 1 means nothing within range: the sensor is alive but
     * sees no obstacle. signal_quality 1 is the spec's invalid reading. */
    const bool in_range = reading.current_distance <= reading.max_distance;
    const bool valid = reading.signal_quality != 1u && in_range && reading.max_distance > 0u;
    uint16_t distance_cm = reading.current_distance;
    if (distance_cm < reading.min_distance) {
        /* Below the blind zone the true distance is unknown but small:
         * assume the obstacle is at the blind-zone edge. */
        distance_cm = reading.min_distance;
    }
    if (!sensor_table_update(table, reading.id, valid, (float)distance_cm / 100.0f, bearing_deg,
                             now_ms)) {
        rx->stats.distance_rejected++;
        return;
    }
    rx->stats.distance_readings++;
}

void sensor_rx_feed(sensor_rx_t *rx, const uint8_t *bytes, size_t count, uint32_t now_ms,
                    sensor_table_t *table, freshness_t *heartbeat)
{
    for (size_t i = 0; i < count; ++i) {
        const uint8_t framing = mavlink_frame_char_buffer(&rx->partial, &rx->status, bytes[i],
                                                          &rx->complete, &rx->complete_status);
        if (framing == MAVLINK_FRAMING_BAD_CRC || framing == MAVLINK_FRAMING_BAD_SIGNATURE) {
            rx->stats.frames_bad_crc++;
            continue;
        }
        if (framing != MAVLINK_FRAMING_OK) {
            continue;
        }
        rx->stats.frames_ok++;
        switch (rx->complete.msgid) {
        case MAVLINK_MSG_ID_HEARTBEAT:
            rx->stats.heartbeats++;
            freshness_mark(heartbeat, now_ms);
            break;
        case MAVLINK_MSG_ID_DISTANCE_SENSOR:
            handle_distance_sensor(rx, &rx->complete, now_ms, table);
            break;
        default:
            rx->stats.other_messages++;
            break;
        }
    }
}
