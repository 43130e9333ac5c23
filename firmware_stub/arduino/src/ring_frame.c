#include "ring_frame.h"

#include <math.h>

#include "ring_mavlink.h"

#define RING_DEG_TO_RAD 0.017453292519943295f

/* The library assembles a frame in a mavlink_message_t before serialising it; one shared
 * scratch message keeps it off the (small) AVR stack. */
static mavlink_message_t scratch;

ring_mount ring_mount_at(float bearing_deg)
{
    /* MAVLink's body frame is FRD: yaw is clockwise-positive, so yaw = -bearing. */
    float half_yaw = -bearing_deg * RING_DEG_TO_RAD / 2.0f;
    ring_mount m;
    m.q[0] = cosf(half_yaw);
    m.q[1] = 0.0f;
    m.q[2] = 0.0f;
    m.q[3] = sinf(half_yaw);
    return m;
}

float ring_default_bearing_deg(uint8_t index, uint8_t count)
{
    float deg = 360.0f * (float)index / (float)count;
    return deg > 180.0f ? deg - 360.0f : deg;
}

uint16_t ring_frame_heartbeat(uint8_t *buf, const ring_frame_ids *ids)
{
    mavlink_msg_heartbeat_pack_chan(ids->system_id, ids->component_id, MAVLINK_COMM_0, &scratch,
                                    MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0,
                                    MAV_STATE_ACTIVE);
    return mavlink_msg_to_send_buffer(buf, &scratch);
}

uint16_t ring_frame_distance(uint8_t *buf, const ring_frame_ids *ids, uint32_t time_boot_ms,
                             uint8_t id, const ring_mount *mount, ring_reading reading)
{
    mavlink_msg_distance_sensor_pack_chan(
        ids->system_id, ids->component_id, MAVLINK_COMM_0, &scratch, time_boot_ms, ids->min_cm,
        ids->max_cm, reading.distance_cm, MAV_DISTANCE_SENSOR_ULTRASOUND, id,
        MAV_SENSOR_ROTATION_CUSTOM, UINT8_MAX /* covariance unknown */, ids->fov_rad,
        ids->fov_rad /* conical beam */, mount->q, reading.quality);
    return mavlink_msg_to_send_buffer(buf, &scratch);
}
