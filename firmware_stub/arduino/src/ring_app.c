#include "ring_app.h"

#include <string.h>

#include "ring_hal.h"

void ring_app_default_config(ring_app_config *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->sched.sensor_count = RING_SENSOR_COUNT;
    cfg->sched.group_count = RING_GROUP_COUNT;
    cfg->sched.scan_period_us = RING_SCAN_PERIOD_US;
    cfg->sched.guard_us = RING_GUARD_US;
    cfg->ids.system_id = RING_SYSTEM_ID;
    cfg->ids.component_id = RING_COMPONENT_ID;
    cfg->ids.min_cm = RING_MIN_CM;
    cfg->ids.max_cm = RING_MAX_CM;
    cfg->ids.fov_rad = RING_FOV_RAD;
    cfg->heartbeat_period_ms = RING_HEARTBEAT_PERIOD_MS;
    for (uint8_t i = 0; i < RING_SENSOR_COUNT && i < RING_MAX_SENSORS; i++) {
        cfg->bearing_deg[i] = ring_default_bearing_deg(i, RING_SENSOR_COUNT);
    }
}

ring_sched_status ring_app_init(ring_app *app, const ring_app_config *cfg, uint32_t now_us)
{
    memset(app, 0, sizeof *app);
    app->cfg = *cfg;
    ring_sched_status status = ring_sched_init(&app->sched, &cfg->sched, now_us);
    if (status != RING_SCHED_OK) {
        return status;
    }
    for (uint8_t i = 0; i < cfg->sched.sensor_count; i++) {
        app->mount[i] = ring_mount_at(cfg->bearing_deg[i]);
        app->filling[i] = ring_echo_reading(RING_ECHO_NONE, 0, cfg->ids.min_cm, cfg->ids.max_cm);
    }
    app->last_us = now_us;
    /* A board announces itself first, then every heartbeat period. */
    app->heartbeat_due = 1;
    app->next_heartbeat_ms = cfg->heartbeat_period_ms;
    return RING_SCHED_OK;
}

static void advance_clock(ring_app *app, uint32_t now_us)
{
    app->us_remainder += now_us - app->last_us;
    app->last_us = now_us;
    app->boot_ms += app->us_remainder / 1000u;
    app->us_remainder %= 1000u;
}

static void run_schedule(ring_app *app, uint32_t now_us)
{
    uint8_t group = 0;
    switch (ring_sched_poll(&app->sched, now_us, &group)) {
    case RING_SCHED_TRIGGER:
        if (group == 0) {
            app->filling_time_ms = app->boot_ms;
        }
        hal_trigger(ring_sched_group_mask(&app->sched, group));
        break;
    case RING_SCHED_COLLECT: {
        uint16_t mask = ring_sched_group_mask(&app->sched, group);
        for (uint8_t i = 0; i < app->cfg.sched.sensor_count; i++) {
            if (mask & (1u << i)) {
                uint32_t width = 0;
                ring_echo_status status = hal_echo(i, &width);
                app->filling[i] =
                    ring_echo_reading(status, width, app->cfg.ids.min_cm, app->cfg.ids.max_cm);
            }
        }
        break;
    }
    case RING_SCHED_SCAN_DONE:
        /* The newest scan wins: a receiver wants current distances, not a backlog. */
        if (app->to_send != 0) {
            app->scans_superseded++;
        }
        memcpy(app->sending, app->filling, sizeof app->sending);
        app->sending_time_ms = app->filling_time_ms;
        app->to_send = (uint16_t)((1u << app->cfg.sched.sensor_count) - 1u);
        break;
    case RING_SCHED_IDLE:
        break;
    }
}

static void frame_next(ring_app *app)
{
    if (app->heartbeat_due) {
        app->heartbeat_due = 0;
        app->frame_len = ring_frame_heartbeat(app->frame, &app->cfg.ids);
    } else {
        uint8_t i = 0;
        while (!(app->to_send & (1u << i))) {
            i++;
        }
        app->to_send &= (uint16_t) ~(1u << i);
        app->frame_len = ring_frame_distance(app->frame, &app->cfg.ids, app->sending_time_ms, i,
                                             &app->mount[i], app->sending[i]);
    }
    app->frame_sent = 0;
}

static void transmit(ring_app *app, uint32_t now_us)
{
    if ((int32_t)(app->boot_ms - app->next_heartbeat_ms) >= 0) {
        app->heartbeat_due = 1;
        app->next_heartbeat_ms += app->cfg.heartbeat_period_ms;
    }
    if (app->frame_sent == app->frame_len) {
        if (!app->heartbeat_due && app->to_send == 0) {
            return;
        }
        /* At most one frame is built per step, and none just before a trigger: building
         * one is the slowest thing the loop does and would make the trigger late. */
        if (ring_sched_idle_us(&app->sched, now_us) < RING_PACK_BUDGET_US) {
            return;
        }
        frame_next(app);
    }
    uint16_t room = hal_serial_room();
    uint16_t left = (uint16_t)(app->frame_len - app->frame_sent);
    uint16_t n = room < left ? room : left;
    if (n == 0) {
        return;
    }
    hal_serial_write(app->frame + app->frame_sent, n);
    app->frame_sent = (uint16_t)(app->frame_sent + n);
    if (app->frame_sent == app->frame_len) {
        app->frames_sent++;
    }
}

void ring_app_step(ring_app *app)
{
    uint32_t now_us = hal_micros();
    advance_clock(app, now_us);
    run_schedule(app, now_us);
    transmit(app, now_us);
}
