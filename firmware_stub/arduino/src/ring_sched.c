#include "ring_sched.h"

#include "ring_config.h"

/* Wrapping-clock comparison: true once `now` has reached `t` (valid within 2^31 us). */
static int reached(uint32_t now, uint32_t t)
{
    return (int32_t)(now - t) >= 0;
}

ring_sched_status ring_sched_init(ring_sched *s, const ring_sched_config *cfg, uint32_t now_us)
{
    if (cfg->sensor_count == 0 || cfg->sensor_count > RING_MAX_SENSORS) {
        return RING_SCHED_BAD_SENSOR_COUNT;
    }
    if (cfg->group_count == 0 || cfg->group_count > cfg->sensor_count) {
        return RING_SCHED_BAD_GROUP_COUNT;
    }
    if (cfg->scan_period_us / cfg->group_count <= cfg->guard_us) {
        return RING_SCHED_BAD_TIMING;
    }
    s->cfg = *cfg;
    s->slot_us = cfg->scan_period_us / cfg->group_count;
    s->scan_start_us = now_us;
    s->next_due_us = now_us;
    s->listen_end_us = now_us;
    s->group = 0;
    s->listening = 0;
    s->scan_done_pending = 0;
    s->scans = 0;
    s->late_triggers = 0;
    s->resyncs = 0;
    return RING_SCHED_OK;
}

uint16_t ring_sched_group_mask(const ring_sched *s, uint8_t group)
{
    uint16_t mask = 0;
    for (uint8_t i = group; i < s->cfg.sensor_count; i += s->cfg.group_count) {
        mask |= (uint16_t)(1u << i);
    }
    return mask;
}

uint32_t ring_sched_idle_us(const ring_sched *s, uint32_t now_us)
{
    if (s->scan_done_pending) {
        return 0; /* the next poll has work */
    }
    /* While listening, the next trigger follows the window end by the guard. */
    uint32_t next = s->listening ? s->listen_end_us + s->cfg.guard_us : s->next_due_us;
    return reached(now_us, next) ? 0u : next - now_us;
}

uint32_t ring_sched_scan_start_us(const ring_sched *s)
{
    return s->scan_start_us;
}

ring_sched_event ring_sched_poll(ring_sched *s, uint32_t now_us, uint8_t *group)
{
    if (s->scan_done_pending) {
        s->scan_done_pending = 0;
        s->scans++;
        *group = 0;
        /* The next scan starts one period after this one, unless the caller has fallen a
         * whole slot behind (stalled loop): then start afresh rather than fire a burst of
         * late groups whose windows would all be cut short. */
        s->scan_start_us += s->cfg.scan_period_us;
        if (reached(now_us, s->scan_start_us + s->slot_us)) {
            s->scan_start_us = now_us;
            s->resyncs++;
        }
        s->next_due_us = s->scan_start_us;
        return RING_SCHED_SCAN_DONE;
    }
    if (!s->listening) {
        if (!reached(now_us, s->next_due_us)) {
            return RING_SCHED_IDLE;
        }
        uint32_t late = now_us - s->next_due_us;
        if (late > s->cfg.guard_us) {
            /* A stall: move the rest of the scan back so this group still gets a whole
             * window. Small lateness (one poll period) only trims the window, which keeps
             * the 50 ms grid exact instead of letting it drift by a poll period per slot. */
            s->late_triggers++;
            s->scan_start_us += late;
            s->next_due_us = now_us;
        }
        s->listen_end_us = s->next_due_us + s->slot_us - s->cfg.guard_us;
        s->listening = 1;
        *group = s->group;
        return RING_SCHED_TRIGGER;
    }
    if (!reached(now_us, s->listen_end_us)) {
        return RING_SCHED_IDLE;
    }
    s->listening = 0;
    *group = s->group;
    s->group++;
    if (s->group == s->cfg.group_count) {
        s->group = 0;
        s->scan_done_pending = 1;
    } else {
        s->next_due_us = s->scan_start_us + (uint32_t)s->group * s->slot_us;
    }
    return RING_SCHED_COLLECT;
}
