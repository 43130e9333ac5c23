/* The ring board's application: schedule the sensors, turn echoes into readings, stream
 * them as the MAVLink profile. Non-blocking: ring_app_step does a little and returns. */
#ifndef RING_APP_H
#define RING_APP_H

#include <stdint.h>

#include "ring_config.h"
#include "ring_echo.h"
#include "ring_frame.h"
#include "ring_sched.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    ring_sched_config sched;
    ring_frame_ids ids;
    uint32_t heartbeat_period_ms;
    float bearing_deg[RING_MAX_SENSORS]; /* CCW from forward */
} ring_app_config;

typedef struct {
    ring_app_config cfg;
    ring_sched sched;
    ring_mount mount[RING_MAX_SENSORS];
    ring_reading filling[RING_MAX_SENSORS]; /* the scan being measured */
    ring_reading sending[RING_MAX_SENSORS]; /* the last complete scan, being transmitted */
    uint32_t sending_time_ms;
    uint32_t filling_time_ms;
    uint16_t to_send; /* sensors of `sending` not yet framed */
    uint8_t heartbeat_due;
    uint32_t next_heartbeat_ms;
    /* Milliseconds since boot, kept from microsecond deltas so it survives the 71-minute
     * wrap of the microsecond clock. */
    uint32_t boot_ms;
    uint32_t last_us;
    uint32_t us_remainder;
    /* The frame being written out, possibly over several steps. */
    uint8_t frame[RING_FRAME_MAX];
    uint16_t frame_len;
    uint16_t frame_sent;
    uint32_t scans_superseded; /* scans replaced before they were fully sent (link too slow) */
    uint32_t frames_sent;
} ring_app;

/* The defaults of ring_config.h and docs/contracts/ultrasonic-mavlink.md: 12 sensors at
 * i x 30 deg, 3 groups. */
void ring_app_default_config(ring_app_config *cfg);

/* Sets up `app` from `cfg` with the clock at `now_us`; returns RING_SCHED_OK or the
 * schedule's complaint about the configuration. */
ring_sched_status ring_app_init(ring_app *app, const ring_app_config *cfg, uint32_t now_us);

/* One pass of the main loop: reads hal_micros, fires and collects sensors, writes what the
 * UART can take. */
void ring_app_step(ring_app *app);

#ifdef __cplusplus
}
#endif

#endif
