/* Firing schedule of the ring: groups of sensors that do not hear each other take turns,
 * each owning an equal slot of the scan period. Pure logic on a wrapping microsecond
 * clock; the caller does the I/O the returned events ask for. */
#ifndef RING_SCHED_H
#define RING_SCHED_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint8_t sensor_count;    /* 1..RING_MAX_SENSORS */
    uint8_t group_count;     /* 1..sensor_count; sensor i fires with group i % group_count */
    uint32_t scan_period_us; /* one full round of all groups */
    uint32_t guard_us;       /* listening ends this long before the next slot */
} ring_sched_config;

typedef enum {
    RING_SCHED_IDLE = 0, /* nothing to do yet */
    RING_SCHED_TRIGGER,  /* fire the group's sensors now */
    RING_SCHED_COLLECT,  /* the group's listening window is over: read its echoes */
    RING_SCHED_SCAN_DONE /* every group has been collected: publish the scan */
} ring_sched_event;

typedef enum {
    RING_SCHED_OK = 0,
    RING_SCHED_BAD_SENSOR_COUNT,
    RING_SCHED_BAD_GROUP_COUNT,
    RING_SCHED_BAD_TIMING /* slot (period / groups) not longer than the guard */
} ring_sched_status;

typedef struct {
    ring_sched_config cfg;
    uint32_t slot_us;
    uint32_t scan_start_us; /* due time of the current scan's first trigger */
    uint32_t next_due_us;   /* due time of the next trigger */
    uint32_t listen_end_us; /* end of the current group's window */
    uint8_t group;          /* group being (or next to be) fired */
    uint8_t listening;
    uint8_t scan_done_pending;
    uint32_t scans;         /* scans completed */
    uint32_t late_triggers; /* stalls: triggers more than guard_us after their due time */
    uint32_t resyncs;       /* scans restarted because the caller fell a whole slot behind */
} ring_sched;

/* Sets up `s` so that group 0 fires at `now_us`. Returns RING_SCHED_OK or what is wrong. */
ring_sched_status ring_sched_init(ring_sched *s, const ring_sched_config *cfg, uint32_t now_us);

/* Sensors of `group` as a bit mask (bit i = sensor i). */
uint16_t ring_sched_group_mask(const ring_sched *s, uint8_t group);

/* Advances to `now_us` and returns at most one event; `*group` is the group it concerns.
 * Never blocks. Call it at least every guard_us: a trigger up to guard_us late shortens
 * that group's window by the lateness; a later one counts as a stall (late_triggers) and
 * shifts the rest of the scan. */
ring_sched_event ring_sched_poll(ring_sched *s, uint32_t now_us, uint8_t *group);

/* Microseconds until the next trigger is due (0 if due now): the time a caller may spend
 * on other work without delaying it. */
uint32_t ring_sched_idle_us(const ring_sched *s, uint32_t now_us);

/* Start of the current scan (its first trigger's due time), for time-stamping it. */
uint32_t ring_sched_scan_start_us(const ring_sched *s);

#ifdef __cplusplus
}
#endif

#endif
