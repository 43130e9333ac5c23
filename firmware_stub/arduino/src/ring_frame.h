/* MAVLink v2 framing of the profile's two messages, through mavgen's pack functions. */
#ifndef RING_FRAME_H
#define RING_FRAME_H

#include <stdint.h>

#include "ring_echo.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Largest frame these functions write (MAVLINK_MAX_PACKET_LEN). */
#define RING_FRAME_MAX 280

typedef struct {
    uint8_t system_id;
    uint8_t component_id;
    uint16_t min_cm;
    uint16_t max_cm;
    float fov_rad;
} ring_frame_ids;

/* Mounting of one sensor: the FRD quaternion of a yaw of -bearing (bearing CCW). */
typedef struct {
    float q[4]; /* w, x, y, z */
} ring_mount;

/* The mount of a sensor facing `bearing_deg` counter-clockwise from forward. */
ring_mount ring_mount_at(float bearing_deg);

/* Bearing of sensor `index` of `count` evenly spaced ones, degrees CCW in (-180, 180]. */
float ring_default_bearing_deg(uint8_t index, uint8_t count);

/* HEARTBEAT into `buf` (at least RING_FRAME_MAX bytes); returns the frame length. */
uint16_t ring_frame_heartbeat(uint8_t *buf, const ring_frame_ids *ids);

/* DISTANCE_SENSOR of sensor `id` into `buf`; returns the frame length. */
uint16_t ring_frame_distance(uint8_t *buf, const ring_frame_ids *ids, uint32_t time_boot_ms,
                             uint8_t id, const ring_mount *mount, ring_reading reading);

#ifdef __cplusplus
}
#endif

#endif
