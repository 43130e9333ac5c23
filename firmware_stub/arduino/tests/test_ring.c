/* Host tests of the ring board's framing and scheduling (make test). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hal_sim.h"
#include "ring_app.h"
#include "ring_echo.h"
#include "ring_frame.h"
#include "ring_hal.h"
#include "ring_mavlink.h"
#include "ring_sched.h"

static int failures;
static int checks;

#define CHECK(cond)                                                                                \
    do {                                                                                           \
        checks++;                                                                                  \
        if (!(cond)) {                                                                             \
            failures++;                                                                            \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);               \
        }                                                                                          \
    } while (0)

#define CHECK_EQ(a, b)                                                                             \
    do {                                                                                           \
        long long va_ = (long long)(a), vb_ = (long long)(b);                                      \
        checks++;                                                                                  \
        if (va_ != vb_) {                                                                          \
            failures++;                                                                            \
            fprintf(stderr, "%s:%d: CHECK_EQ failed: %s == %lld, %s == %lld\n", __FILE__,          \
                    __LINE__, #a, va_, #b, vb_);                                                   \
        }                                                                                          \
    } while (0)

static ring_sched_config default_sched(void)
{
    ring_sched_config c = { RING_SENSOR_COUNT, RING_GROUP_COUNT, RING_SCAN_PERIOD_US,
                            RING_GUARD_US };
    return c;
}

/* Echo width in us for a target at `cm`, at the firmware's speed of sound. */
static uint32_t width_for_cm(uint32_t cm)
{
    return (cm * 20000u + RING_SPEED_OF_SOUND / 2) / RING_SPEED_OF_SOUND;
}

static void test_echo_reading(void)
{
    for (uint32_t cm = RING_MIN_CM; cm <= RING_MAX_CM; cm++) {
        ring_reading r = ring_echo_reading(RING_ECHO_DONE, width_for_cm(cm), 4, 280);
        CHECK_EQ(r.distance_cm, cm);
        CHECK_EQ(r.quality, RING_QUALITY_GOOD);
    }
    ring_reading far = ring_echo_reading(RING_ECHO_DONE, width_for_cm(281), 4, 280);
    CHECK_EQ(far.distance_cm, 281);
    CHECK_EQ(far.quality, RING_QUALITY_GOOD);
    ring_reading huge = ring_echo_reading(RING_ECHO_DONE, 0xFFFFFFFFu, 4, 280);
    CHECK_EQ(huge.distance_cm, 281);
    ring_reading near = ring_echo_reading(RING_ECHO_DONE, 10, 4, 280);
    CHECK_EQ(near.distance_cm, 4);
    ring_reading high = ring_echo_reading(RING_ECHO_HIGH, 0, 4, 280);
    CHECK_EQ(high.distance_cm, 281);
    CHECK_EQ(high.quality, RING_QUALITY_GOOD);
    ring_reading none = ring_echo_reading(RING_ECHO_NONE, 5000, 4, 280);
    CHECK_EQ(none.distance_cm, 281);
    CHECK_EQ(none.quality, RING_QUALITY_INVALID);
}

static void test_groups_partition_and_spacing(void)
{
    ring_sched s;
    ring_sched_config c = default_sched();
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_OK);
    CHECK_EQ(ring_sched_group_mask(&s, 0), 0x249); /* sensors 0, 3, 6, 9 */
    uint16_t all = 0;
    for (uint8_t g = 0; g < RING_GROUP_COUNT; g++) {
        uint16_t m = ring_sched_group_mask(&s, g);
        CHECK((all & m) == 0);
        all |= m;
        /* Sensors that fire together face at least 90 deg apart. */
        for (uint8_t i = 0; i < RING_SENSOR_COUNT; i++) {
            for (uint8_t j = (uint8_t)(i + 1); j < RING_SENSOR_COUNT; j++) {
                if ((m & (1u << i)) && (m & (1u << j))) {
                    float d = fabsf(ring_default_bearing_deg(i, RING_SENSOR_COUNT) -
                                    ring_default_bearing_deg(j, RING_SENSOR_COUNT));
                    if (d > 180.0f) {
                        d = 360.0f - d;
                    }
                    CHECK(d >= 89.9f);
                }
            }
        }
    }
    CHECK_EQ(all, (1u << RING_SENSOR_COUNT) - 1u);
}

static void test_sched_rejects_bad_config(void)
{
    ring_sched s;
    ring_sched_config c = default_sched();
    c.sensor_count = 0;
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_BAD_SENSOR_COUNT);
    c.sensor_count = 17;
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_BAD_SENSOR_COUNT);
    c = default_sched();
    c.group_count = 13;
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_BAD_GROUP_COUNT);
    c.group_count = 0;
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_BAD_GROUP_COUNT);
    c = default_sched();
    c.guard_us = c.scan_period_us;
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_BAD_TIMING);
}

/* Polls a schedule every `step` us from `start` for `duration` us and checks the event
 * sequence: T0 C0 T1 C1 T2 C2 D, repeating, on the 50 ms grid. */
static void run_timeline(uint32_t start, uint32_t step, uint32_t duration)
{
    ring_sched s;
    ring_sched_config c = default_sched();
    CHECK_EQ(ring_sched_init(&s, &c, start), RING_SCHED_OK);
    const uint32_t slot = RING_SCAN_PERIOD_US / RING_GROUP_COUNT;
    int phase = 0; /* index into the 7-event cycle */
    uint32_t scans = 0, last_due = start, last_scan_start = start;
    int bad_order = 0;
    for (uint32_t t = 0; t <= duration; t += step) {
        uint32_t now = start + t;
        uint8_t g = 0xFF;
        ring_sched_event e;
        while ((e = ring_sched_poll(&s, now, &g)) != RING_SCHED_IDLE) {
            ring_sched_event want;
            uint8_t want_group = (uint8_t)(phase / 2);
            if (phase == 2 * RING_GROUP_COUNT) {
                want = RING_SCHED_SCAN_DONE;
            } else {
                want = phase % 2 == 0 ? RING_SCHED_TRIGGER : RING_SCHED_COLLECT;
            }
            if (e != want || (want != RING_SCHED_SCAN_DONE && g != want_group)) {
                bad_order++;
            }
            if (e == RING_SCHED_TRIGGER) {
                uint32_t due = ring_sched_scan_start_us(&s) + want_group * slot;
                /* Fires at its due time, within one poll step. */
                CHECK((uint32_t)(now - due) < step);
                if (want_group == 0 && scans > 0) {
                    CHECK_EQ((uint32_t)(ring_sched_scan_start_us(&s) - last_scan_start),
                             RING_SCAN_PERIOD_US);
                    last_scan_start = ring_sched_scan_start_us(&s);
                }
                last_due = due;
            } else if (e == RING_SCHED_COLLECT) {
                /* Collected at the end of the window, a guard time before the next slot. */
                CHECK((uint32_t)(now - last_due) >= slot - RING_GUARD_US);
                CHECK((uint32_t)(now - last_due) < slot - RING_GUARD_US + step);
            } else if (e == RING_SCHED_SCAN_DONE) {
                scans++;
            }
            phase = (phase + 1) % (2 * RING_GROUP_COUNT + 1);
        }
    }
    CHECK_EQ(bad_order, 0);
    CHECK_EQ(scans, duration / RING_SCAN_PERIOD_US);
    CHECK_EQ(s.late_triggers, 0);
    CHECK_EQ(s.resyncs, 0);
}

static void test_sched_timeline(void)
{
    run_timeline(0, 10, 1000000);
    run_timeline(12345, 97, 1000000);
    /* Across the wrap of the 32-bit microsecond clock. */
    run_timeline(0xFFFFFFFFu - 400000u, 10, 1000000);
}

static void test_sched_stall_shifts_scan(void)
{
    ring_sched s;
    ring_sched_config c = default_sched();
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_OK);
    uint8_t g;
    CHECK_EQ(ring_sched_poll(&s, 0, &g), RING_SCHED_TRIGGER);
    /* The loop stalls for 200 ms in group 0's window. */
    CHECK_EQ(ring_sched_poll(&s, 200000, &g), RING_SCHED_COLLECT);
    CHECK_EQ(g, 0);
    /* Group 1 fires now, late, with a full window of its own; the scan moves back. */
    CHECK_EQ(ring_sched_poll(&s, 200000, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(g, 1);
    CHECK_EQ(s.late_triggers, 1);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 16000, &g), RING_SCHED_IDLE);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 16366, &g), RING_SCHED_COLLECT);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 16665, &g), RING_SCHED_IDLE);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 16666, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(g, 2);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 33032, &g), RING_SCHED_COLLECT);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 33032, &g), RING_SCHED_SCAN_DONE);
    CHECK_EQ(s.resyncs, 0);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 33331, &g), RING_SCHED_IDLE);
    CHECK_EQ(ring_sched_poll(&s, 200000 + 33334, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(g, 0);
    CHECK_EQ(ring_sched_scan_start_us(&s), 200000 + 33334);
}

static void test_sched_stall_in_last_group_resyncs(void)
{
    ring_sched s;
    ring_sched_config c = default_sched();
    CHECK_EQ(ring_sched_init(&s, &c, 0), RING_SCHED_OK);
    uint8_t g;
    CHECK_EQ(ring_sched_poll(&s, 0, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(ring_sched_poll(&s, 16366, &g), RING_SCHED_COLLECT);
    CHECK_EQ(ring_sched_poll(&s, 16666, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(ring_sched_poll(&s, 33032, &g), RING_SCHED_COLLECT);
    CHECK_EQ(ring_sched_poll(&s, 33332, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(ring_sched_poll(&s, 300000, &g), RING_SCHED_COLLECT);
    CHECK_EQ(g, 2);
    CHECK_EQ(ring_sched_poll(&s, 300000, &g), RING_SCHED_SCAN_DONE);
    CHECK_EQ(s.resyncs, 1);
    /* The next scan starts afresh right away, not with a burst of missed ones. */
    CHECK_EQ(ring_sched_poll(&s, 300000, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(g, 0);
    CHECK_EQ(s.late_triggers, 0);
}

static void test_sched_idle_time(void)
{
    ring_sched s;
    ring_sched_config c = default_sched();
    CHECK_EQ(ring_sched_init(&s, &c, 1000), RING_SCHED_OK);
    uint8_t g;
    CHECK_EQ(ring_sched_idle_us(&s, 1000), 0);
    CHECK_EQ(ring_sched_idle_us(&s, 900), 100);
    CHECK_EQ(ring_sched_poll(&s, 1000, &g), RING_SCHED_TRIGGER);
    CHECK_EQ(ring_sched_idle_us(&s, 1100), 16666 - 100);
    CHECK_EQ(ring_sched_poll(&s, 1000 + 16366, &g), RING_SCHED_COLLECT);
    CHECK_EQ(ring_sched_idle_us(&s, 1000 + 16366), 300);
    CHECK_EQ(ring_sched_idle_us(&s, 1000 + 16700), 0);
}

/* Parses a byte stream with mavgen's own parser. */
typedef struct {
    mavlink_message_t msgs[2048];
    size_t count;
    size_t bad;
} parsed_stream;

static void parse_stream(const uint8_t *data, size_t len, parsed_stream *out)
{
    mavlink_message_t rx;
    mavlink_status_t status;
    mavlink_message_t msg;
    mavlink_status_t msg_status;
    memset(&rx, 0, sizeof rx);
    memset(&status, 0, sizeof status);
    out->count = 0;
    out->bad = 0;
    for (size_t i = 0; i < len; i++) {
        uint8_t r = mavlink_frame_char_buffer(&rx, &status, data[i], &msg, &msg_status);
        if (r == MAVLINK_FRAMING_OK && out->count < 2048) {
            out->msgs[out->count++] = msg;
        } else if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE) {
            out->bad++;
        }
    }
}

static parsed_stream parsed;

static void test_frames_round_trip(void)
{
    ring_frame_ids ids = { 7, 158, 4, 280, RING_FOV_RAD };
    uint8_t buf[RING_FRAME_MAX + 10];
    uint8_t stream[4 * (RING_FRAME_MAX + 10)];
    size_t n = 0;
    uint16_t len = ring_frame_heartbeat(buf, &ids);
    CHECK_EQ(buf[0], 0xFD);
    CHECK_EQ(len, 21);
    memcpy(stream + n, buf, len);
    n += len;
    ring_mount left = ring_mount_at(90.0f);
    ring_reading r = { 123, RING_QUALITY_GOOD };
    len = ring_frame_distance(buf, &ids, 987654u, 3, &left, r);
    CHECK_EQ(buf[0], 0xFD);
    CHECK_EQ(len, 51);
    memcpy(stream + n, buf, len);
    n += len;
    ring_mount back = ring_mount_at(180.0f);
    ring_reading none = { 281, RING_QUALITY_INVALID };
    len = ring_frame_distance(buf, &ids, 1u, 6, &back, none);
    memcpy(stream + n, buf, len);
    n += len;

    parse_stream(stream, n, &parsed);
    CHECK_EQ(parsed.count, 3);
    CHECK_EQ(parsed.bad, 0);
    CHECK_EQ(parsed.msgs[0].msgid, MAVLINK_MSG_ID_HEARTBEAT);
    CHECK_EQ(parsed.msgs[0].sysid, 7);
    CHECK_EQ(parsed.msgs[0].compid, 158);
    CHECK_EQ(mavlink_msg_heartbeat_get_type(&parsed.msgs[0]), MAV_TYPE_ONBOARD_CONTROLLER);
    CHECK_EQ(mavlink_msg_heartbeat_get_autopilot(&parsed.msgs[0]), MAV_AUTOPILOT_INVALID);
    CHECK_EQ(mavlink_msg_heartbeat_get_system_status(&parsed.msgs[0]), MAV_STATE_ACTIVE);

    mavlink_distance_sensor_t d;
    mavlink_msg_distance_sensor_decode(&parsed.msgs[1], &d);
    CHECK_EQ(parsed.msgs[1].msgid, MAVLINK_MSG_ID_DISTANCE_SENSOR);
    CHECK_EQ(d.time_boot_ms, 987654u);
    CHECK_EQ(d.min_distance, 4);
    CHECK_EQ(d.max_distance, 280);
    CHECK_EQ(d.current_distance, 123);
    CHECK_EQ(d.type, MAV_DISTANCE_SENSOR_ULTRASOUND);
    CHECK_EQ(d.id, 3);
    CHECK_EQ(d.orientation, MAV_SENSOR_ROTATION_CUSTOM);
    CHECK_EQ(d.covariance, 255);
    CHECK_EQ(d.signal_quality, 100);
    CHECK(fabsf(d.horizontal_fov - 0.78539816f) < 1e-6f);
    /* Facing left (CCW +90) is FRD yaw -90: q = (cos -45, 0, 0, sin -45). */
    CHECK(fabsf(d.quaternion[0] - 0.70710678f) < 1e-6f);
    CHECK(fabsf(d.quaternion[3] + 0.70710678f) < 1e-6f);
    CHECK(d.quaternion[1] == 0.0f && d.quaternion[2] == 0.0f);
    /* Sequence numbers advance per frame. */
    CHECK_EQ((uint8_t)(parsed.msgs[1].seq - parsed.msgs[0].seq), 1);

    mavlink_msg_distance_sensor_decode(&parsed.msgs[2], &d);
    CHECK_EQ(d.current_distance, 281);
    CHECK_EQ(d.signal_quality, 1);
    CHECK(fabsf(fabsf(d.quaternion[3]) - 1.0f) < 1e-6f);
}

static void test_default_bearings(void)
{
    CHECK(fabsf(ring_default_bearing_deg(0, 12) - 0.0f) < 1e-4f);
    CHECK(fabsf(ring_default_bearing_deg(3, 12) - 90.0f) < 1e-4f);
    CHECK(fabsf(ring_default_bearing_deg(6, 12) - 180.0f) < 1e-4f);
    CHECK(fabsf(ring_default_bearing_deg(7, 12) + 150.0f) < 1e-4f);
    CHECK(fabsf(ring_default_bearing_deg(11, 12) + 30.0f) < 1e-4f);
}

/* With 3 groups a window is 16366 us from the trigger's due time; the echo pulse starts
 * 460 us after the trigger, so the longest pulse that ends inside the window is ~15900 us:
 * 272 cm. Farther targets read as nothing in range (docs/contracts/ultrasonic-mavlink.md). */
#define SIM_REACH_CM 272

static const int32_t targets[RING_SENSOR_COUNT] = {
    50, 100, 150, 200, 272, SIM_NOTHING, 4, 2, SIM_BROKEN, 300, 274, 30,
};

static uint16_t expected_cm(int32_t target)
{
    if (target < 0 || target > SIM_REACH_CM) {
        return RING_MAX_CM + 1;
    }
    return (uint16_t)(target < RING_MIN_CM ? RING_MIN_CM : target);
}

typedef struct {
    uint32_t start_us;
    uint32_t baud;
    uint32_t step_us;
    double seconds;
} app_run;

static ring_app app;

static void run_app(const app_run *run)
{
    sim_reset(run->start_us);
    for (uint8_t i = 0; i < RING_SENSOR_COUNT; i++) {
        sim_set_target_cm(i, targets[i]);
    }
    hal_init(run->baud);
    ring_app_config cfg;
    ring_app_default_config(&cfg);
    CHECK_EQ(ring_app_init(&app, &cfg, hal_micros()), RING_SCHED_OK);
    uint64_t total = (uint64_t)(run->seconds * 1e6);
    for (uint64_t t = 0; t < total; t += run->step_us) {
        ring_app_step(&app);
        sim_advance(run->step_us);
    }
}

static void test_app_stream(uint32_t start_us)
{
    app_run run = { start_us, RING_BAUD, 20, 1.0 };
    run_app(&run);
    size_t len = 0;
    const uint8_t *bytes = sim_output(&len, 0);
    parse_stream(bytes, len, &parsed);
    CHECK_EQ(parsed.bad, 0);
    CHECK_EQ(app.scans_superseded, 0);
    CHECK_EQ(app.sched.late_triggers, 0);
    CHECK_EQ(app.sched.resyncs, 0);

    size_t heartbeats = 0, distances = 0;
    uint32_t scan_time = 0;
    int scan_index = -1;
    int heartbeat_first = parsed.count > 0 && parsed.msgs[0].msgid == MAVLINK_MSG_ID_HEARTBEAT;
    CHECK(heartbeat_first);
    for (size_t k = 0; k < parsed.count; k++) {
        const mavlink_message_t *m = &parsed.msgs[k];
        CHECK_EQ(m->compid, RING_COMPONENT_ID);
        CHECK_EQ(m->magic, MAVLINK_STX);
        if (m->msgid == MAVLINK_MSG_ID_HEARTBEAT) {
            heartbeats++;
            continue;
        }
        CHECK_EQ(m->msgid, MAVLINK_MSG_ID_DISTANCE_SENSOR);
        mavlink_distance_sensor_t d;
        mavlink_msg_distance_sensor_decode(m, &d);
        uint8_t expect_id = (uint8_t)(distances % RING_SENSOR_COUNT);
        CHECK_EQ(d.id, expect_id);
        if (d.id == 0) {
            if (scan_index >= 0) {
                CHECK_EQ(d.time_boot_ms - scan_time, RING_SCAN_PERIOD_US / 1000u);
            }
            scan_time = d.time_boot_ms;
            scan_index++;
        }
        CHECK_EQ(d.time_boot_ms, scan_time);
        CHECK_EQ(d.current_distance, expected_cm(targets[d.id]));
        CHECK_EQ(d.signal_quality, targets[d.id] == SIM_BROKEN ? 1 : 100);
        float yaw = atan2f(2.0f * d.quaternion[0] * d.quaternion[3],
                           1.0f - 2.0f * d.quaternion[3] * d.quaternion[3]);
        float want = -ring_default_bearing_deg(d.id, RING_SENSOR_COUNT) * 0.017453293f;
        float diff = fabsf(remainderf(yaw - want, 6.2831853f));
        CHECK(diff < 1e-4f);
        distances++;
    }
    /* 1 s: scans complete at 50, 100, ..., 1000 ms; the last may still be on the wire. */
    CHECK(distances >= 19 * RING_SENSOR_COUNT && distances <= 20 * RING_SENSOR_COUNT);
    CHECK_EQ(heartbeats, 1); /* at boot; the next is due at exactly 1000 ms */

    /* Every trigger fired one group, on a 16.67 ms grid. */
    size_t n_trig = 0;
    const sim_trigger_event *trig = sim_triggers(&n_trig);
    CHECK(n_trig >= 3 * 20);
    ring_sched s;
    ring_sched_config c = default_sched();
    ring_sched_init(&s, &c, 0);
    for (size_t k = 0; k < n_trig; k++) {
        CHECK_EQ(trig[k].mask, ring_sched_group_mask(&s, (uint8_t)(k % RING_GROUP_COUNT)));
        if (k > 0) {
            uint32_t gap = trig[k].time_us - trig[k - 1].time_us;
            CHECK(gap >= 16660 && gap <= 16700);
        }
    }
}

static void test_app_heartbeat_period(void)
{
    app_run run = { 0, RING_BAUD, 50, 10.2 };
    run_app(&run);
    size_t len = 0;
    const uint8_t *bytes = sim_output(&len, 0);
    parse_stream(bytes, len, &parsed);
    size_t heartbeats = 0;
    for (size_t k = 0; k < parsed.count; k++) {
        heartbeats += parsed.msgs[k].msgid == MAVLINK_MSG_ID_HEARTBEAT;
    }
    /* parsed.msgs holds 2048 frames, about 8 s of stream: boot + 1 per second in that span. */
    CHECK(parsed.count == 2048);
    CHECK(heartbeats >= 8 && heartbeats <= 9);
    CHECK_EQ(app.sched.scans, 204);
    CHECK_EQ(app.scans_superseded, 0);
}

static void test_app_slow_link_keeps_framing(void)
{
    /* 57600 baud cannot carry 612 bytes per 50 ms: scans are superseded, but every byte
     * written is still part of a whole, valid frame, and the HAL is never overfilled
     * (hal_sim aborts if it is). */
    app_run run = { 0, 57600, 20, 2.0 };
    run_app(&run);
    size_t len = 0;
    const uint8_t *bytes = sim_output(&len, 1);
    parse_stream(bytes, len, &parsed);
    CHECK(app.scans_superseded > 0);
    CHECK_EQ(parsed.bad, 0);
    CHECK(parsed.count > 0);
    size_t framed = 0;
    for (size_t k = 0; k < parsed.count; k++) {
        framed += (size_t)parsed.msgs[k].len + MAVLINK_NUM_NON_PAYLOAD_BYTES;
    }
    /* All bytes are accounted for by frames, except a frame still being written. */
    CHECK(len - framed < RING_FRAME_MAX);
}

int main(void)
{
    test_echo_reading();
    test_groups_partition_and_spacing();
    test_sched_rejects_bad_config();
    test_sched_timeline();
    test_sched_stall_shifts_scan();
    test_sched_stall_in_last_group_resyncs();
    test_sched_idle_time();
    test_frames_round_trip();
    test_default_bearings();
    test_app_stream(0);
    test_app_stream(0xFFFFFFFFu - 300000u);
    test_app_heartbeat_period();
    test_app_slow_link_keeps_framing();
    sim_free();
    if (failures != 0) {
        fprintf(stderr, "test_ring: %d of %d checks failed\n", failures, checks);
        return 1;
    }
    printf("test_ring: all %d checks passed\n", checks);
    return 0;
}
