/* Build-time configuration of the ultrasonic ring board (docs/contracts/ultrasonic-mavlink.md).
 * Every value can be overridden with -D on the compiler command line. */
#ifndef RING_CONFIG_H
#define RING_CONFIG_H

#ifndef RING_SENSOR_COUNT
#define RING_SENSOR_COUNT 12
#endif
/* Sensor i fires with group i % RING_GROUP_COUNT: 3 groups of 4 sensors 90 deg apart. */
#ifndef RING_GROUP_COUNT
#define RING_GROUP_COUNT 3
#endif
#ifndef RING_SCAN_PERIOD_US
#define RING_SCAN_PERIOD_US 50000UL
#endif
/* Listening for a group stops this long before the next group's trigger, leaving time to
 * read the echoes out before the next ping. */
#ifndef RING_GUARD_US
#define RING_GUARD_US 300UL
#endif
/* Framing one DISTANCE_SENSOR takes ~0.3 ms on a 16 MHz AVR (measured on simavr): no new
 * frame is started when a trigger is due sooner than this. */
#ifndef RING_PACK_BUDGET_US
#define RING_PACK_BUDGET_US 600UL
#endif
#ifndef RING_MIN_CM
#define RING_MIN_CM 4
#endif
#ifndef RING_MAX_CM
#define RING_MAX_CM 280
#endif
/* Speed of sound at 20 degC, m/s. */
#ifndef RING_SPEED_OF_SOUND
#define RING_SPEED_OF_SOUND 343UL
#endif
/* Beam width, radians (45 deg). */
#ifndef RING_FOV_RAD
#define RING_FOV_RAD 0.78539816f
#endif
#ifndef RING_HEARTBEAT_PERIOD_MS
#define RING_HEARTBEAT_PERIOD_MS 1000UL
#endif
#ifndef RING_SYSTEM_ID
#define RING_SYSTEM_ID 1
#endif
/* MAV_COMP_ID_PERIPHERAL */
#ifndef RING_COMPONENT_ID
#define RING_COMPONENT_ID 158
#endif
#ifndef RING_BAUD
#define RING_BAUD 230400UL
#endif

/* Sensor masks are 16 bits wide. */
#define RING_MAX_SENSORS 16

/* Checked here rather than at run time: a board has nowhere to report a bad build. */
#if RING_SENSOR_COUNT < 1 || RING_SENSOR_COUNT > RING_MAX_SENSORS
#error "RING_SENSOR_COUNT must be 1..16"
#endif
#if RING_GROUP_COUNT < 1 || RING_GROUP_COUNT > RING_SENSOR_COUNT
#error "RING_GROUP_COUNT must be 1..RING_SENSOR_COUNT"
#endif
#if (RING_SCAN_PERIOD_US / RING_GROUP_COUNT) <= RING_GUARD_US
#error "RING_SCAN_PERIOD_US / RING_GROUP_COUNT must exceed RING_GUARD_US"
#endif

#endif
