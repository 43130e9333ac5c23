/* C tests of the reference controller: the control core (f, Algorithm 1
 * regions, Algorithm 2 quadrant branches, condition 7 over a dense grid),
 * the CRC, the CAN codec, the MAVLink parser and the whole controller on a
 * fake clock. Built and run by `make -C firmware_stub check`. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "assist.h"
#include "can_codec.h"
#include "controller.h"
#include "crc8.h"
#include "sensor_rx.h"
#include "sensor_table.h"
#include "supervisor.h"

static int g_failures;
static int g_checks;

#define CHECK(cond)                                                                                \
    do {                                                                                           \
        g_checks++;                                                                                \
        if (!(cond)) {                                                                             \
            g_failures++;                                                                          \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);               \
        }                                                                                          \
    } while (0)

#define CHECK_NEAR(a, b, tol) CHECK(fabs((double)(a) - (double)(b)) <= (double)(tol))

static const assist_params_t PARAMS = { 0.5f, 2.8f };

/* ---- f(d) ------------------------------------------------------------ */

static void test_transition_shape(void)
{
    CHECK(assist_transition(0.0f, &PARAMS) == -1.0f);
    CHECK(assist_transition(0.3f, &PARAMS) == -1.0f);
    CHECK(assist_transition(0.5f, &PARAMS) == -1.0f);
    CHECK(assist_transition(2.8f, &PARAMS) == 0.0f);
    CHECK(assist_transition(5.0f, &PARAMS) == 0.0f);
    CHECK(assist_transition(INFINITY, &PARAMS) == 0.0f);
    CHECK(assist_transition(NAN, &PARAMS) == -1.0f);
    CHECK(assist_transition(-1.0f, &PARAMS) == -1.0f);
    CHECK_NEAR(assist_transition(1.65f, &PARAMS), -0.5f, 1e-6);
    CHECK_NEAR(assist_transition(0.5f + 2.3f * 0.25f, &PARAMS), -0.75f, 1e-6);
    /* Linear, monotone, within [-1, 0] on a fine grid. */
    float previous = -1.0f;
    for (int i = 0; i <= 4000; ++i) {
        const float d = (float)i * 0.001f;
        const float f = assist_transition(d, &PARAMS);
        CHECK(f >= -1.0f && f <= 0.0f);
        CHECK(f >= previous);
        if (d > 0.5f && d < 2.8f) {
            CHECK_NEAR(f, (d - 2.8f) / 2.3f, 1e-5);
        }
        previous = f;
    }
    const assist_params_t other = { 1.0f, 2.0f };
    CHECK_NEAR(assist_transition(1.5f, &other), -0.5f, 1e-6);
    CHECK(assist_params_valid(&PARAMS));
    const assist_params_t inverted = { 2.0f, 1.0f };
    CHECK(!assist_params_valid(&inverted));
    const assist_params_t negative = { -0.1f, 1.0f };
    CHECK(!assist_params_valid(&negative));
}

/* ---- quadrants ---------------------------------------------------------- */

static void test_quadrants(void)
{
    CHECK(assist_quadrant(0.0f) == ASSIST_Q1);
    CHECK(assist_quadrant(45.0f) == ASSIST_Q1);
    CHECK(assist_quadrant(89.99f) == ASSIST_Q1);
    CHECK(assist_quadrant(90.0f) == ASSIST_Q2);
    CHECK(assist_quadrant(135.0f) == ASSIST_Q2);
    CHECK(assist_quadrant(180.0f) == ASSIST_Q2);
    CHECK(assist_quadrant(-180.0f) == ASSIST_Q2); /* -180 is 180 in (-180, 180] */
    CHECK(assist_quadrant(-179.99f) == ASSIST_Q3);
    CHECK(assist_quadrant(-135.0f) == ASSIST_Q3);
    CHECK(assist_quadrant(-90.0f) == ASSIST_Q3);
    CHECK(assist_quadrant(-89.99f) == ASSIST_Q4);
    CHECK(assist_quadrant(-0.01f) == ASSIST_Q4);
    CHECK(assist_quadrant(360.0f) == ASSIST_Q1);
    CHECK(assist_quadrant(270.0f) == ASSIST_Q3);
    CHECK(assist_quadrant(-270.0f) == ASSIST_Q2);
    CHECK_NEAR(assist_wrap_deg(540.0f), 180.0f, 1e-4);
    CHECK_NEAR(assist_wrap_deg(-540.0f), 180.0f, 1e-4);
    CHECK_NEAR(assist_wrap_deg(-190.0f), 170.0f, 1e-4);
}

/* ---- Algorithm 1: the eight regions of Fig. 4 -------------------------- */

static void test_algorithm1_regions(void)
{
    const float ahead = 0.0f;
    const float rear = 180.0f;
    /* Region 1: backwards, obstacle ahead: no danger, no assistance. */
    CHECK(!assist_longitudinal_applies(-0.3f, -0.3f, ahead));
    /* Regions 2, 3 (obstacle ahead) and 6, 7 (behind): uncontrollable. */
    CHECK(!assist_longitudinal_applies(0.3f, -0.3f, ahead));
    CHECK(!assist_longitudinal_applies(-0.3f, 0.3f, ahead));
    CHECK(!assist_longitudinal_applies(0.3f, -0.3f, rear));
    CHECK(!assist_longitudinal_applies(-0.3f, 0.3f, rear));
    /* Region 4: forwards, obstacle ahead: assisted. */
    CHECK(assist_longitudinal_applies(0.3f, 0.3f, ahead));
    CHECK(assist_longitudinal_applies(0.3f, 0.0f, ahead)); /* v >= 0 */
    /* Region 5: backwards, obstacle behind: assisted. */
    CHECK(assist_longitudinal_applies(-0.3f, -0.3f, rear));
    CHECK(assist_longitudinal_applies(-0.3f, 0.0f, rear)); /* v <= 0 */
    CHECK(assist_longitudinal_applies(-0.3f, -0.3f, -180.0f));
    /* Region 8: forwards, obstacle behind: no danger. */
    CHECK(!assist_longitudinal_applies(0.3f, 0.3f, rear));
    /* No demand, no assistance. */
    CHECK(!assist_longitudinal_applies(0.0f, 0.3f, ahead));
    CHECK(!assist_longitudinal_applies(0.0f, -0.3f, rear));
    /* Cone edges are open intervals. */
    CHECK(assist_longitudinal_applies(0.3f, 0.3f, 22.4f));
    CHECK(assist_longitudinal_applies(0.3f, 0.3f, -22.4f));
    CHECK(!assist_longitudinal_applies(0.3f, 0.3f, 22.5f));
    CHECK(!assist_longitudinal_applies(0.3f, 0.3f, -22.5f));
    CHECK(!assist_longitudinal_applies(0.3f, 0.3f, 90.0f));
    CHECK(assist_longitudinal_applies(-0.3f, -0.3f, 157.6f));
    CHECK(assist_longitudinal_applies(-0.3f, -0.3f, -157.6f));
    CHECK(!assist_longitudinal_applies(-0.3f, -0.3f, 157.5f));
    CHECK(!assist_longitudinal_applies(-0.3f, -0.3f, -157.5f));
    CHECK(!assist_longitudinal_applies(-0.3f, -0.3f, -90.0f));

    /* Through assist_compute: region 4 at 1.65 m halves the demand. */
    assist_input_t in = { 0.4f, 0.0f, 0.4f, 0.0f, true, 1.65f, 0.0f };
    assist_output_t out;
    assist_compute(&PARAMS, &in, &out);
    CHECK(out.longitudinal_active);
    CHECK_NEAR(out.v_u, -0.2f, 1e-6);
    CHECK(!out.lateral_active);
    CHECK(out.w_u == 0.0f);
    /* Region 8 at the same distance: transparent. */
    in.theta_deg = 180.0f;
    assist_compute(&PARAMS, &in, &out);
    CHECK(!out.longitudinal_active);
    CHECK(out.v_u == 0.0f);
    /* Beyond d_max: the rule holds but f = 0, not active. */
    in.theta_deg = 0.0f;
    in.d_m = 2.9f;
    assist_compute(&PARAMS, &in, &out);
    CHECK(!out.longitudinal_active);
    CHECK(out.v_u == 0.0f);
    /* Nothing in range. */
    in.has_obstacle = false;
    in.d_m = 0.1f;
    assist_compute(&PARAMS, &in, &out);
    CHECK(!out.longitudinal_active && out.v_u == 0.0f && out.w_u == 0.0f);
    /* At d_stop: full stop of the longitudinal demand. */
    in.has_obstacle = true;
    in.d_m = 0.5f;
    assist_compute(&PARAMS, &in, &out);
    CHECK(out.longitudinal_active);
    CHECK_NEAR(in.v_d + out.v_u, 0.0f, 1e-7);
}

/* ---- Algorithm 2: every quadrant branch -------------------------------- */

static void test_algorithm2_branches(void)
{
    const float q1 = 45.0f;
    const float q2 = 135.0f;
    const float q3 = -135.0f;
    const float q4 = -45.0f;
    /* Forwards, turning counter-clockwise, obstacle in Q1: assisted. */
    CHECK(assist_lateral_applies(0.3f, 0.3f, 0.5f, 0.5f, q1));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, 0.5f, 0.5f, q2));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, 0.5f, 0.5f, q3));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, 0.5f, 0.5f, q4));
    /* Forwards, turning clockwise, obstacle in Q4: assisted. */
    CHECK(assist_lateral_applies(0.3f, 0.3f, -0.5f, -0.5f, q4));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, -0.5f, -0.5f, q1));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, -0.5f, -0.5f, q2));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, -0.5f, -0.5f, q3));
    /* Backwards, turning counter-clockwise, obstacle in Q3: assisted. */
    CHECK(assist_lateral_applies(-0.3f, -0.3f, 0.5f, 0.5f, q3));
    CHECK(!assist_lateral_applies(-0.3f, -0.3f, 0.5f, 0.5f, q1));
    CHECK(!assist_lateral_applies(-0.3f, -0.3f, 0.5f, 0.5f, q2));
    CHECK(!assist_lateral_applies(-0.3f, -0.3f, 0.5f, 0.5f, q4));
    /* Backwards, turning clockwise, obstacle in Q2: assisted. */
    CHECK(assist_lateral_applies(-0.3f, -0.3f, -0.5f, -0.5f, q2));
    CHECK(!assist_lateral_applies(-0.3f, -0.3f, -0.5f, -0.5f, q1));
    CHECK(!assist_lateral_applies(-0.3f, -0.3f, -0.5f, -0.5f, q3));
    CHECK(!assist_lateral_applies(-0.3f, -0.3f, -0.5f, -0.5f, q4));
    /* Demanded and measured turn disagree: not assisted. */
    CHECK(!assist_lateral_applies(0.3f, 0.3f, 0.5f, -0.5f, q1));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, -0.5f, 0.5f, q4));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, 0.5f, 0.0f, q1));
    /* Uncontrollable or standing longitudinal state: not assisted. */
    CHECK(!assist_lateral_applies(0.3f, -0.3f, 0.5f, 0.5f, q1));
    CHECK(!assist_lateral_applies(-0.3f, 0.3f, 0.5f, 0.5f, q3));
    CHECK(!assist_lateral_applies(0.3f, 0.0f, 0.5f, 0.5f, q1)); /* v > 0 strictly */
    CHECK(!assist_lateral_applies(0.0f, 0.0f, 0.5f, 0.5f, q1));
    /* Quadrant edges. */
    CHECK(assist_lateral_applies(0.3f, 0.3f, 0.5f, 0.5f, 0.0f));
    CHECK(!assist_lateral_applies(0.3f, 0.3f, 0.5f, 0.5f, 90.0f));
    CHECK(assist_lateral_applies(-0.3f, -0.3f, -0.5f, -0.5f, 180.0f));
    CHECK(assist_lateral_applies(-0.3f, -0.3f, 0.5f, 0.5f, -90.0f));

    assist_input_t in = { 0.3f, 0.6f, 0.3f, 0.6f, true, 1.65f, 60.0f };
    assist_output_t out;
    assist_compute(&PARAMS, &in, &out);
    CHECK(out.lateral_active);
    CHECK(!out.longitudinal_active); /* 60 deg is outside the ahead cone */
    CHECK_NEAR(out.w_u, -0.3f, 1e-6);
    CHECK(out.v_u == 0.0f);
    /* Both at once: obstacle at 10 deg, forwards, turning left. */
    in.theta_deg = 10.0f;
    assist_compute(&PARAMS, &in, &out);
    CHECK(out.lateral_active && out.longitudinal_active);
}

/* ---- raw gains and condition (7) ---------------------------------------- */

static void test_apply_gain_raw(void)
{
    const float gains[] = { 0.0f,    -0.0f, -1e-7f, -0.001f, -0.25f, -0.5f,
                            -0.999f, -1.0f, -1.5f,  0.5f,    NAN };
    for (size_t g = 0; g < sizeof gains / sizeof gains[0]; ++g) {
        for (int32_t raw = -32768; raw <= 32767; ++raw) {
            const int16_t cmd = assist_apply_gain_raw((int16_t)raw, gains[g]);
            if (!assist_preserves_intention_raw((int16_t)raw, cmd)) {
                CHECK(assist_preserves_intention_raw((int16_t)raw, cmd));
                break;
            }
        }
    }
    CHECK(assist_apply_gain_raw(400, 0.0f) == 400); /* transparent: exact */
    CHECK(assist_apply_gain_raw(-400, 0.0f) == -400);
    CHECK(assist_apply_gain_raw(400, -0.5f) == 200);
    CHECK(assist_apply_gain_raw(-400, -0.5f) == -200);
    CHECK(assist_apply_gain_raw(400, -1.0f) == 0);
    CHECK(assist_apply_gain_raw(32767, -0.0001f) <= 32767);
    CHECK(assist_apply_gain_raw(-32768, -0.0001f) >= -32768);
    CHECK(assist_preserves_intention_raw(100, 50));
    CHECK(assist_preserves_intention_raw(100, 100));
    CHECK(assist_preserves_intention_raw(-100, 0));
    CHECK(!assist_preserves_intention_raw(100, -1));
    CHECK(!assist_preserves_intention_raw(100, 101));
    CHECK(!assist_preserves_intention_raw(-100, -101));
    CHECK(!assist_preserves_intention_raw(0, 1));
}

static void test_condition7_dense_grid(void)
{
    /* 21 x 21 x 11 x 11 x 31 x 73 ~ 121 million points. */
    long points = 0;
    long violations = 0;
    long transparency_violations = 0;
    for (int iv = -10; iv <= 10; ++iv) {
        const int16_t v_d_raw = (int16_t)(iv * 60); /* +-0.6 m/s */
        for (int iw = -10; iw <= 10; ++iw) {
            const int16_t w_d_raw = (int16_t)(iw * 100); /* +-1.0 rad/s */
            for (int jv = -5; jv <= 5; ++jv) {
                for (int jw = -5; jw <= 5; ++jw) {
                    for (int id = 0; id <= 30; ++id) {
                        for (int it = -36; it <= 36; ++it) {
                            assist_input_t in;
                            in.v_d = (float)v_d_raw * 0.001f;
                            in.w_d = (float)w_d_raw * 0.001f;
                            in.v = (float)jv * 0.12f;
                            in.w = (float)jw * 0.2f;
                            in.has_obstacle = true;
                            in.d_m = (float)id * 0.1f; /* 0 .. 3 m, across d_stop and d_max */
                            in.theta_deg = (float)it * 5.0f;
                            assist_output_t out;
                            assist_compute(&PARAMS, &in, &out);
                            const int16_t v_cmd = assist_apply_gain_raw(v_d_raw, out.f_v);
                            const int16_t w_cmd = assist_apply_gain_raw(w_d_raw, out.f_w);
                            /* Condition (7) in floats, and on the wire. */
                            const float v_sum = in.v_d + out.v_u;
                            const float w_sum = in.w_d + out.w_u;
                            if (!(v_sum * in.v_d >= 0.0f && fabsf(v_sum) <= fabsf(in.v_d) &&
                                  w_sum * in.w_d >= 0.0f && fabsf(w_sum) <= fabsf(in.w_d) &&
                                  assist_preserves_intention_raw(v_d_raw, v_cmd) &&
                                  assist_preserves_intention_raw(w_d_raw, w_cmd))) {
                                violations++;
                            }
                            if (in.d_m >= PARAMS.d_max_m &&
                                (v_cmd != v_d_raw || w_cmd != w_d_raw)) {
                                transparency_violations++;
                            }
                            points++;
                        }
                    }
                }
            }
        }
    }
    printf("  condition (7) grid: %ld points, %ld violations, %ld transparency violations\n",
           points, violations, transparency_violations);
    CHECK(points > 100000000);
    CHECK(violations == 0);
    CHECK(transparency_violations == 0);
}

/* ---- CRC ----------------------------------------------------------------- */

static void test_crc8_vectors(void)
{
    const uint8_t check[] = "123456789";
    CHECK(crc8_sae_j1850(check, 9) == 0x4B);
    /* AUTOSAR CRC library specification, SAE J1850 test vectors. */
    const uint8_t v1[] = { 0x00, 0x00, 0x00, 0x00 };
    const uint8_t v2[] = { 0xF2, 0x01, 0x83 };
    const uint8_t v3[] = { 0x0F, 0xAA, 0x00, 0x55 };
    const uint8_t v4[] = { 0x00, 0xFF, 0x55, 0x11 };
    const uint8_t v5[] = { 0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF };
    const uint8_t v6[] = { 0x92, 0x6B, 0x55 };
    const uint8_t v7[] = { 0xFF, 0xFF, 0xFF, 0xFF };
    CHECK(crc8_sae_j1850(v1, sizeof v1) == 0x59);
    CHECK(crc8_sae_j1850(v2, sizeof v2) == 0x37);
    CHECK(crc8_sae_j1850(v3, sizeof v3) == 0x79);
    CHECK(crc8_sae_j1850(v4, sizeof v4) == 0xB8);
    CHECK(crc8_sae_j1850(v5, sizeof v5) == 0xCB);
    CHECK(crc8_sae_j1850(v6, sizeof v6) == 0x8C);
    CHECK(crc8_sae_j1850(v7, sizeof v7) == 0x74);
    CHECK(crc8_sae_j1850(check, 0) == 0x00);
}

/* ---- CAN codec ----------------------------------------------------------- */

/* A JOYSTICK_DEMAND or ODOMETRY payload, built independently of the codec
 * so the test does not check the code against itself. */
static void make_velocity_frame(int16_t v, int16_t w, uint8_t counter, uint8_t data[8])
{
    data[0] = (uint8_t)((uint16_t)v & 0xFFu);
    data[1] = (uint8_t)((uint16_t)v >> 8);
    data[2] = (uint8_t)((uint16_t)w & 0xFFu);
    data[3] = (uint8_t)((uint16_t)w >> 8);
    data[4] = 0;
    data[5] = 0;
    data[6] = counter;
    data[7] = crc8_sae_j1850(data, 7);
}

static void test_can_codec(void)
{
    counter_guard_t guard;
    counter_guard_init(&guard);
    uint8_t data[8];
    velocity_raw_t out = { 0, 0 };
    make_velocity_frame(-1234, 567, 7, data);
    CHECK(can_rx_joystick_demand(data, 8, &guard, &out) == CAN_RX_ACCEPTED);
    CHECK(out.v_raw == -1234 && out.w_raw == 567);
    CHECK(can_rx_joystick_demand(data, 8, &guard, &out) == CAN_RX_REPEATED_COUNTER);
    make_velocity_frame(100, 200, 8, data);
    CHECK(can_rx_joystick_demand(data, 7, &guard, &out) == CAN_RX_BAD_LENGTH);
    data[7] ^= 0x01u;
    CHECK(can_rx_joystick_demand(data, 8, &guard, &out) == CAN_RX_BAD_CRC);
    CHECK(out.v_raw == -1234); /* rejected frames change nothing */
    data[7] ^= 0x01u;
    CHECK(can_rx_joystick_demand(data, 8, &guard, &out) == CAN_RX_ACCEPTED);
    CHECK(out.v_raw == 100);
    /* Counter wraps 255 -> 0 and may skip (lost frames are not errors). */
    make_velocity_frame(1, 1, 255, data);
    CHECK(can_rx_odometry(data, 8, &guard, &out) == CAN_RX_ACCEPTED);
    make_velocity_frame(1, 1, 0, data);
    CHECK(can_rx_odometry(data, 8, &guard, &out) == CAN_RX_ACCEPTED);
    make_velocity_frame(1, 1, 5, data);
    CHECK(can_rx_odometry(data, 8, &guard, &out) == CAN_RX_ACCEPTED);

    can_tx_frame_t frame;
    can_build_motor_command(-300, 450, MOTOR_FLAG_SAFE_STOP | MOTOR_FLAG_LATERAL_ASSIST, 42,
                            &frame);
    CHECK(frame.id == 0x201 && frame.len == 8);
    CHECK(frame.data[0] == 0xD4 && frame.data[1] == 0xFE); /* -300 LE */
    CHECK(frame.data[2] == 0xC2 && frame.data[3] == 0x01); /* 450 LE */
    CHECK(frame.data[4] == 0x06 && frame.data[5] == 0x00);
    CHECK(frame.data[6] == 42);
    CHECK(frame.data[7] == crc8_sae_j1850(frame.data, 7));
    can_build_controller_status(2, 0x13, 1234, -4500, 9, &frame);
    CHECK(frame.id == 0x301 && frame.len == 8);
    CHECK(frame.data[0] == 2 && frame.data[1] == 0x13);
    CHECK(frame.data[2] == 0xD2 && frame.data[3] == 0x04);
    CHECK(frame.data[4] == 0x6C && frame.data[5] == 0xEE); /* -4500 LE */
    CHECK(frame.data[6] == 9 && frame.data[7] == crc8_sae_j1850(frame.data, 7));
}

/* ---- MAVLink parsing ---------------------------------------------------- */

static size_t pack_distance(uint8_t *buf, uint8_t id, uint16_t cm, float yaw_frd_rad,
                            uint8_t quality)
{
    mavlink_message_t msg;
    const float q[4] = { cosf(yaw_frd_rad / 2.0f), 0.0f, 0.0f, sinf(yaw_frd_rad / 2.0f) };
    mavlink_status_t *status = mavlink_get_channel_status(MAVLINK_COMM_1);
    status->flags &= (uint8_t)~MAVLINK_STATUS_FLAG_OUT_MAVLINK1;
    mavlink_msg_distance_sensor_pack_chan(
        1, 158, MAVLINK_COMM_1, &msg, 0, 4, 280, cm, MAV_DISTANCE_SENSOR_ULTRASOUND, id,
        MAV_SENSOR_ROTATION_CUSTOM, 255, 0.785f, 0.0f, q, quality);
    return mavlink_msg_to_send_buffer(buf, &msg);
}

static size_t pack_heartbeat(uint8_t *buf)
{
    mavlink_message_t msg;
    mavlink_msg_heartbeat_pack_chan(1, 158, MAVLINK_COMM_1, &msg, MAV_TYPE_ONBOARD_CONTROLLER,
                                    MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE);
    return mavlink_msg_to_send_buffer(buf, &msg);
}

static void test_sensor_rx(void)
{
    sensor_rx_t rx;
    sensor_table_t table;
    freshness_t heartbeat;
    sensor_rx_init(&rx);
    sensor_table_init(&table);
    freshness_init(&heartbeat, 0);
    uint8_t buf[4096];
    size_t n = 0;
    const uint8_t garbage[] = { 0x00, 0x13, 0x37, 0x55, 0xAA, 0xFF, 0x42 };
    memcpy(buf, garbage, sizeof garbage);
    n += sizeof garbage;
    n += pack_heartbeat(buf + n);
    /* Sensor i faces i x 30 deg counter-clockwise: FRD yaw is minus that. */
    for (uint8_t i = 0; i < 12; ++i) {
        const float bearing = (float)i * 30.0f * 3.14159265f / 180.0f;
        n += pack_distance(buf + n, i, (uint16_t)(100 + 10 * i), -bearing, 100);
    }
    sensor_rx_feed(&rx, buf, n, 1000, &table, &heartbeat);
    CHECK(rx.stats.heartbeats == 1);
    CHECK(heartbeat.seen && heartbeat.last_ms == 1000);
    CHECK(rx.stats.distance_readings == 12);
    for (uint8_t i = 0; i < 12; ++i) {
        CHECK(table.slots[i].seen && table.slots[i].valid);
        CHECK_NEAR(table.slots[i].distance_m, 1.0f + 0.1f * (float)i, 1e-5);
        CHECK_NEAR(assist_wrap_deg(table.slots[i].bearing_deg - (float)i * 30.0f), 0.0f, 0.01);
    }
    nearest_obstacle_t nearest = sensor_table_nearest(&table, 1000, 200);
    CHECK(nearest.found && nearest.sensor_id == 0);

    /* Nothing in range (max + 1) and an invalid echo are not obstacles. */
    n = pack_distance(buf, 0, 281, 0.0f, 100);
    n += pack_distance(buf + n, 1, 50, -0.5236f, 1);
    sensor_rx_feed(&rx, buf, n, 1010, &table, &heartbeat);
    CHECK(table.slots[0].seen && !table.slots[0].valid);
    CHECK(table.slots[1].seen && !table.slots[1].valid);
    nearest = sensor_table_nearest(&table, 1010, 200);
    CHECK(nearest.found && nearest.sensor_id == 2);
    CHECK_NEAR(nearest.bearing_deg, 60.0f, 0.01);

    /* A corrupted frame is dropped and counted; a truncated one is never
     * completed, and the parser resynchronises on the next good frame. */
    const uint32_t bad_before = rx.stats.frames_bad_crc;
    n = pack_distance(buf, 3, 40, -1.5708f, 100);
    buf[n / 2] ^= 0x5Au;
    sensor_rx_feed(&rx, buf, n, 1020, &table, &heartbeat);
    CHECK(rx.stats.frames_bad_crc == bad_before + 1);
    CHECK_NEAR(table.slots[3].distance_m, 1.3f, 1e-5);
    n = pack_distance(buf, 3, 40, -1.5708f, 100);
    sensor_rx_feed(&rx, buf, n - 5, 1030, &table, &heartbeat);
    CHECK_NEAR(table.slots[3].distance_m, 1.3f, 1e-5);
    /* The truncated frame's tail may swallow some bytes of the next one;
     * two good frames in a row always get the second one through. */
    n = pack_distance(buf, 3, 40, -1.5708f, 100);
    n += pack_distance(buf + n, 3, 40, -1.5708f, 100);
    sensor_rx_feed(&rx, buf, n, 1040, &table, &heartbeat);
    CHECK_NEAR(table.slots[3].distance_m, 0.40f, 1e-5);
    CHECK_NEAR(table.slots[3].bearing_deg, 90.0f, 0.01);
    nearest = sensor_table_nearest(&table, 1040, 200);
    CHECK(nearest.found && nearest.sensor_id == 3);

    /* Ids beyond the table and a zero quaternion are rejected. */
    const uint32_t rejected = rx.stats.distance_rejected;
    n = pack_distance(buf, 200, 40, 0.0f, 100);
    sensor_rx_feed(&rx, buf, n, 1050, &table, &heartbeat);
    CHECK(rx.stats.distance_rejected == rejected + 1);
    const float zero[4] = { 0, 0, 0, 0 };
    float bearing = 0.0f;
    CHECK(!sensor_rx_bearing_deg(MAV_SENSOR_ROTATION_CUSTOM, zero, &bearing));
    CHECK(sensor_rx_bearing_deg(MAV_SENSOR_ROTATION_YAW_90, zero, &bearing));
    CHECK_NEAR(bearing, -90.0f, 1e-4); /* YAW_90 is to the right: -90 deg CCW */
    CHECK(!sensor_rx_bearing_deg(MAV_SENSOR_ROTATION_PITCH_270, zero, &bearing));

    /* Staleness: a sensor that falls silent makes the whole ring stale. */
    CHECK(!sensor_table_any_stale(&table, 1200, 200));
    sensor_table_t empty;
    sensor_table_init(&empty);
    CHECK(sensor_table_any_stale(&empty, 0, 200));
    CHECK(!sensor_table_any_seen(&empty));
    CHECK(sensor_table_any_seen(&table));
    CHECK(!sensor_table_nearest(&empty, 0, 200).found);
    CHECK(sensor_table_any_stale(&table, 1211, 200));      /* sensors 4..11 last at 1000 */
    CHECK(!sensor_table_nearest(&table, 1300, 200).found); /* every reading too old */
}

/* ---- the whole controller on a fake clock ------------------------------ */

typedef struct {
    controller_t ctl;
    uint32_t now;
    uint8_t joy_counter;
    uint8_t odo_counter;
    can_tx_frame_t last_command;
    can_tx_frame_t last_status;
    int commands;
    int statuses;
} rig_t;

static void rig_collect(rig_t *rig, const can_tx_frame_t *out, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        if (out[i].id == CAN_ID_MOTOR_COMMAND) {
            rig->last_command = out[i];
            rig->commands++;
        } else if (out[i].id == CAN_ID_CONTROLLER_STATUS) {
            rig->last_status = out[i];
            rig->statuses++;
        }
    }
}

static void rig_poll(rig_t *rig)
{
    can_tx_frame_t out[CONTROLLER_MAX_TX];
    rig_collect(rig, out, controller_poll(&rig->ctl, rig->now, out));
}

static size_t rig_joystick(rig_t *rig, int16_t v, int16_t w)
{
    uint8_t data[8];
    make_velocity_frame(v, w, rig->joy_counter++, data);
    can_tx_frame_t out[CONTROLLER_MAX_TX];
    const size_t n =
        controller_on_can(&rig->ctl, CAN_ID_JOYSTICK_DEMAND, false, data, 8, rig->now, out);
    rig_collect(rig, out, n);
    return n;
}

static void rig_odometry(rig_t *rig, int16_t v, int16_t w)
{
    uint8_t data[8];
    make_velocity_frame(v, w, rig->odo_counter++, data);
    can_tx_frame_t out[CONTROLLER_MAX_TX];
    CHECK(controller_on_can(&rig->ctl, CAN_ID_ODOMETRY, false, data, 8, rig->now, out) == 0);
}

/* A scan of 12 sensors, all clear except sensor `near_id` at near_cm. */
static void rig_scan(rig_t *rig, int near_id, uint16_t near_cm, bool heartbeat)
{
    uint8_t buf[1024];
    size_t n = 0;
    if (heartbeat) {
        n += pack_heartbeat(buf);
    }
    for (uint8_t i = 0; i < 12; ++i) {
        const float yaw = -(float)i * 30.0f * 3.14159265f / 180.0f;
        n += pack_distance(buf + n, i, (int)i == near_id ? near_cm : 281, yaw, 100);
    }
    controller_on_serial(&rig->ctl, buf, n, rig->now);
}

static int16_t cmd_v(const rig_t *rig)
{
    return (int16_t)(rig->last_command.data[0] | (rig->last_command.data[1] << 8));
}

static int16_t cmd_w(const rig_t *rig)
{
    return (int16_t)(rig->last_command.data[2] | (rig->last_command.data[3] << 8));
}

static uint8_t cmd_flags(const rig_t *rig)
{
    return rig->last_command.data[4];
}

static void rig_init(rig_t *rig, controller_mode_t mode)
{
    memset(rig, 0, sizeof *rig);
    rig->now = 5000;
    controller_config_t config = controller_default_config();
    config.mode = mode;
    controller_init(&rig->ctl, &config, rig->now);
}

/* Steps 20 ms with a full set of fresh inputs. */
static void rig_step(rig_t *rig, int16_t v_d, int16_t w_d, int16_t v, int16_t w, int near_id,
                     uint16_t near_cm)
{
    rig->now += 20;
    rig_odometry(rig, v, w);
    if (rig->now % 40 == 0) {
        rig_scan(rig, near_id, near_cm, rig->now % 1000 == 0);
    }
    rig_joystick(rig, v_d, w_d);
    rig_poll(rig);
}

static void test_controller_startup_and_assist(void)
{
    static rig_t rig;
    rig_init(&rig, CONTROLLER_MODE_ASSIST);
    rig_poll(&rig);
    CHECK(rig.commands == 1 && rig.statuses == 1);
    CHECK(rig.last_status.data[0] == CONTROLLER_STATE_INIT);
    CHECK(cmd_v(&rig) == 0 && (cmd_flags(&rig) & MOTOR_FLAG_SAFE_STOP));
    /* Joystick alone: still init, still stopped. */
    CHECK(rig_joystick(&rig, 400, 0) == 1);
    CHECK(cmd_v(&rig) == 0 && (cmd_flags(&rig) & MOTOR_FLAG_SAFE_STOP));
    rig_scan(&rig, -1, 0, true);
    rig_odometry(&rig, 0, 0);
    CHECK(rig_joystick(&rig, 400, 0) == 1);
    CHECK(controller_state(&rig.ctl, rig.now) == CONTROLLER_STATE_RUNNING);
    CHECK(cmd_v(&rig) == 400 && cmd_w(&rig) == 0 && cmd_flags(&rig) == 0);
    /* Obstacle dead ahead at 1.65 m while driving forward: half speed. */
    for (int i = 0; i < 10; ++i) {
        rig_step(&rig, 400, 0, 400, 0, 0, 165);
    }
    CHECK(cmd_v(&rig) == 200);
    CHECK(cmd_flags(&rig) == MOTOR_FLAG_LONGITUDINAL_ASSIST);
    /* Status reports it: 1650 mm at 0 deg, running, no faults. */
    rig.now += 100;
    rig_scan(&rig, 0, 165, false);
    rig_odometry(&rig, 400, 0);
    rig_joystick(&rig, 400, 0);
    rig_poll(&rig);
    CHECK(rig.last_status.data[0] == CONTROLLER_STATE_RUNNING);
    CHECK(rig.last_status.data[1] == 0);
    CHECK((rig.last_status.data[2] | (rig.last_status.data[3] << 8)) == 1650);
    CHECK((int16_t)(rig.last_status.data[4] | (rig.last_status.data[5] << 8)) == 0);
    CHECK(rig.last_status.data[7] == crc8_sae_j1850(rig.last_status.data, 7));
    /* Inside d_stop: zero forward command, still not reversed. */
    for (int i = 0; i < 5; ++i) {
        rig_step(&rig, 400, 0, 100, 0, 0, 40);
    }
    CHECK(cmd_v(&rig) == 0 && !(cmd_flags(&rig) & MOTOR_FLAG_SAFE_STOP));
    /* Reversing away from it (region 1) is not assisted. */
    rig_step(&rig, -300, 0, -100, 0, 0, 40);
    rig_step(&rig, -300, 0, -100, 0, 0, 40);
    CHECK(cmd_v(&rig) == -300 && cmd_flags(&rig) == 0);
    /* Obstacle to the front-left (sensor 2, 60 deg) while turning left
     * forwards: lateral assist only. */
    for (int i = 0; i < 5; ++i) {
        rig_step(&rig, 300, 600, 300, 600, 2, 165);
    }
    CHECK(cmd_v(&rig) == 300);
    CHECK(cmd_w(&rig) == 300);
    CHECK(cmd_flags(&rig) == MOTOR_FLAG_LATERAL_ASSIST);
}

static void test_controller_safe_stops(void)
{
    static rig_t rig;
    rig_init(&rig, CONTROLLER_MODE_ASSIST);
    for (int i = 0; i < 60; ++i) {
        rig_step(&rig, 400, 0, 400, 0, -1, 0);
    }
    CHECK(controller_state(&rig.ctl, rig.now) == CONTROLLER_STATE_RUNNING);
    CHECK(cmd_v(&rig) == 400);

    /* Joystick goes silent: within the timeout plus one period, safe stop. */
    const int commands_before = rig.commands;
    for (int t = 0; t < 140; t += 10) {
        rig.now += 10;
        rig_odometry(&rig, 400, 0);
        if (rig.now % 40 == 0) {
            rig_scan(&rig, -1, 0, false);
        }
        rig_poll(&rig);
    }
    CHECK(rig.commands >= commands_before + 6); /* periodic, >= every 20 ms */
    CHECK(cmd_v(&rig) == 0 && cmd_w(&rig) == 0);
    CHECK(cmd_flags(&rig) == MOTOR_FLAG_SAFE_STOP);
    rig.now += 100;
    rig_poll(&rig);
    CHECK(rig.last_status.data[0] == CONTROLLER_STATE_SAFE_STOP);
    CHECK(rig.last_status.data[1] & FAULT_JOYSTICK_STALE);

    /* Joystick back: running again. */
    for (int i = 0; i < 5; ++i) {
        rig_step(&rig, 400, 0, 400, 0, -1, 0);
    }
    CHECK(cmd_v(&rig) == 400 && cmd_flags(&rig) == 0);

    /* Odometry goes silent. */
    for (int i = 0; i < 8; ++i) {
        rig.now += 20;
        if (rig.now % 40 == 0) {
            rig_scan(&rig, -1, 0, false);
        }
        rig_joystick(&rig, 400, 0);
        rig_poll(&rig);
    }
    CHECK(cmd_v(&rig) == 0 && cmd_flags(&rig) == MOTOR_FLAG_SAFE_STOP);
    CHECK(controller_state(&rig.ctl, rig.now) == CONTROLLER_STATE_SAFE_STOP);
    supervisor_inputs_t in = controller_supervisor_inputs(&rig.ctl, rig.now);
    CHECK(supervisor_faults(&in) & FAULT_ODOMETRY_STALE);

    /* Sensors go silent (heartbeat still fine). */
    for (int i = 0; i < 5; ++i) {
        rig_step(&rig, 400, 0, 400, 0, -1, 0);
    }
    CHECK(cmd_v(&rig) == 400);
    for (int i = 0; i < 12; ++i) {
        rig.now += 20;
        rig_odometry(&rig, 400, 0);
        rig_joystick(&rig, 400, 0);
    }
    CHECK(cmd_v(&rig) == 0 && cmd_flags(&rig) == MOTOR_FLAG_SAFE_STOP);
    in = controller_supervisor_inputs(&rig.ctl, rig.now);
    CHECK(supervisor_faults(&in) & FAULT_SENSOR_STALE);

    /* Heartbeat lost while distance readings keep coming. */
    for (int i = 0; i < 3; ++i) {
        rig_step(&rig, 400, 0, 400, 0, -1, 0);
    }
    CHECK(cmd_v(&rig) == 400);
    for (int i = 0; i < 200; ++i) {
        rig.now += 20;
        rig_odometry(&rig, 400, 0);
        if (rig.now % 40 == 0) {
            rig_scan(&rig, -1, 0, false);
        }
        rig_joystick(&rig, 400, 0);
    }
    CHECK(cmd_v(&rig) == 0 && cmd_flags(&rig) == MOTOR_FLAG_SAFE_STOP);
    in = controller_supervisor_inputs(&rig.ctl, rig.now);
    CHECK(supervisor_faults(&in) == FAULT_SENSOR_BOARD_LOST);

    /* Serial device failure is the fault state. */
    controller_set_serial_failed(&rig.ctl, true);
    CHECK(controller_state(&rig.ctl, rig.now) == CONTROLLER_STATE_FAULT);
}

static void test_controller_rejects(void)
{
    static rig_t rig;
    rig_init(&rig, CONTROLLER_MODE_ASSIST);
    for (int i = 0; i < 60; ++i) {
        rig_step(&rig, 400, 0, 400, 0, -1, 0);
    }
    uint8_t data[8];
    can_tx_frame_t out[CONTROLLER_MAX_TX];
    /* Bad CRC: no command, counted, status bit4. */
    make_velocity_frame(-2000, 0, rig.joy_counter++, data);
    data[7] ^= 0xFFu;
    CHECK(controller_on_can(&rig.ctl, CAN_ID_JOYSTICK_DEMAND, false, data, 8, rig.now, out) == 0);
    CHECK(rig.ctl.stats.can_bad_crc == 1);
    /* Repeated counter. */
    make_velocity_frame(-2000, 0, (uint8_t)(rig.joy_counter - 2), data);
    CHECK(controller_on_can(&rig.ctl, CAN_ID_JOYSTICK_DEMAND, false, data, 8, rig.now, out) == 0);
    CHECK(rig.ctl.stats.can_repeated_counter == 1);
    /* Wrong length, wrong id, extended/RTR frames: ignored. */
    make_velocity_frame(-2000, 0, rig.joy_counter++, data);
    CHECK(controller_on_can(&rig.ctl, CAN_ID_JOYSTICK_DEMAND, false, data, 6, rig.now, out) == 0);
    CHECK(controller_on_can(&rig.ctl, 0x102, false, data, 8, rig.now, out) == 0);
    CHECK(controller_on_can(&rig.ctl, CAN_ID_JOYSTICK_DEMAND, true, data, 8, rig.now, out) == 0);
    CHECK(controller_on_can(&rig.ctl, CAN_ID_MOTOR_COMMAND, false, data, 8, rig.now, out) == 0);
    CHECK(rig.ctl.stats.can_bad_length == 1);
    CHECK(rig.ctl.stats.can_ignored == 3);
    CHECK(cmd_v(&rig) == 400); /* nothing above changed the command */
    rig.now += 100;
    rig_poll(&rig);
    CHECK(rig.last_status.data[1] == FAULT_CRC_COUNTER_ERRORS);
    CHECK(rig.last_status.data[0] == CONTROLLER_STATE_RUNNING);
    /* The bit clears once errors stop for the hold time. */
    for (int i = 0; i < 60; ++i) {
        rig_step(&rig, 400, 0, 400, 0, -1, 0);
    }
    CHECK(rig.last_status.data[1] == 0);
}

static void test_passthrough_mode(void)
{
    static rig_t rig;
    rig_init(&rig, CONTROLLER_MODE_PASSTHROUGH);
    /* No odometry, no sensors: forwards anyway. */
    rig.now += 20;
    CHECK(rig_joystick(&rig, 500, -300) == 1);
    CHECK(cmd_v(&rig) == 500 && cmd_w(&rig) == -300 && cmd_flags(&rig) == 0);
    /* Obstacle right ahead inside d_stop: still forwards (must collide). */
    rig_scan(&rig, 0, 10, true);
    rig.now += 20;
    rig_joystick(&rig, 500, 0);
    CHECK(cmd_v(&rig) == 500);
    rig.now += 100;
    rig_poll(&rig);
    CHECK(rig.last_status.data[0] == CONTROLLER_STATE_RUNNING);
    CHECK((rig.last_status.data[2] | (rig.last_status.data[3] << 8)) == 0xFFFF);
}

static void test_supervisor_states(void)
{
    supervisor_inputs_t in = { false, false, false, false, false, false, false };
    CHECK(supervisor_state(&in) == CONTROLLER_STATE_INIT);
    in.all_seen = true;
    CHECK(supervisor_state(&in) == CONTROLLER_STATE_RUNNING);
    in.rejected_recently = true;
    CHECK(supervisor_state(&in) == CONTROLLER_STATE_RUNNING);
    CHECK(supervisor_faults(&in) == FAULT_CRC_COUNTER_ERRORS);
    in.joystick_stale = true;
    CHECK(supervisor_state(&in) == CONTROLLER_STATE_SAFE_STOP);
    in.all_seen = false;
    CHECK(supervisor_state(&in) == CONTROLLER_STATE_SAFE_STOP);
    in.serial_failed = true;
    CHECK(supervisor_state(&in) == CONTROLLER_STATE_FAULT);
    freshness_t f;
    freshness_init(&f, 0xFFFFFFF0u);
    CHECK(!freshness_is_stale(&f, 0x00000010u, 100)); /* across the wrap */
    CHECK(freshness_is_stale(&f, 0x00000100u, 100));
}

int main(void)
{
    static const struct {
        const char *name;
        void (*run)(void);
    } TESTS[] = {
        { "transition_shape", test_transition_shape },
        { "quadrants", test_quadrants },
        { "algorithm1_regions", test_algorithm1_regions },
        { "algorithm2_branches", test_algorithm2_branches },
        { "apply_gain_raw", test_apply_gain_raw },
        { "condition7_dense_grid", test_condition7_dense_grid },
        { "crc8_vectors", test_crc8_vectors },
        { "can_codec", test_can_codec },
        { "sensor_rx", test_sensor_rx },
        { "controller_startup_and_assist", test_controller_startup_and_assist },
        { "controller_safe_stops", test_controller_safe_stops },
        { "controller_rejects", test_controller_rejects },
        { "passthrough_mode", test_passthrough_mode },
        { "supervisor_states", test_supervisor_states },
    };
    int failed_tests = 0;
    for (size_t i = 0; i < sizeof TESTS / sizeof TESTS[0]; ++i) {
        const int before = g_failures;
        TESTS[i].run();
        const bool ok = g_failures == before;
        printf("%s %s\n", ok ? "PASS" : "FAIL", TESTS[i].name);
        failed_tests += ok ? 0 : 1;
    }
    printf("%d checks, %d failed, %d failing tests\n", g_checks, g_failures, failed_tests);
    return g_failures == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
