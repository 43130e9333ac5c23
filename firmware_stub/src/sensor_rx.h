/* The ultrasonic ring's MAVLink v2 stream (docs/contracts/ultrasonic-mavlink.md), parsed byte by
 * byte with the C headers pymavlink's mavgen writes at build time. Caller
 * supplied parser buffers, no globals, no heap. */
#ifndef WHEELCHAIR_SENSOR_RX_H
#define WHEELCHAIR_SENSOR_RX_H

#include <stddef.h>
#include <stdint.h>

#include "sensor_table.h"
#include "supervisor.h"

/* mavgen's headers are large; only the parser state types leak out here. */
#include "common/mavlink.h"

typedef struct {
    uint32_t frames_ok;      /* frames with a good CRC */
    uint32_t frames_bad_crc; /* framing found, CRC (or CRC-extra) wrong */
    uint32_t heartbeats;
    uint32_t distance_readings; /* DISTANCE_SENSOR stored in the table */
    uint32_t distance_rejected; /* id out of range or orientation unusable */
    uint32_t other_messages;    /* valid frames we do not use */
} sensor_rx_stats_t;

typedef struct {
    mavlink_message_t partial; /* the frame being assembled */
    mavlink_status_t status;
    mavlink_message_t complete; /* scratch for a finished frame */
    mavlink_status_t complete_status;
    sensor_rx_stats_t stats;
} sensor_rx_t;

void sensor_rx_init(sensor_rx_t *rx);

/* Feeds raw serial bytes; stores readings in *table and marks *heartbeat
 * on each HEARTBEAT, both stamped now_ms. Any byte sequence is safe. */
void sensor_rx_feed(sensor_rx_t *rx, const uint8_t *bytes, size_t count, uint32_t now_ms,
                    sensor_table_t *table, freshness_t *heartbeat);

/* Bearing, degrees counter-clockwise from forward, of a DISTANCE_SENSOR's
 * orientation: MAV_SENSOR_ROTATION_CUSTOM uses the quaternion's yaw (FRD,
 * clockwise positive, hence negated); YAW_0..YAW_315 use their fixed yaw.
 * Returns false for orientations that do not look horizontally, and for a
 * quaternion that is not finite or not close to unit length. */
bool sensor_rx_bearing_deg(uint8_t orientation, const float quaternion[4], float *bearing_deg);

#endif
