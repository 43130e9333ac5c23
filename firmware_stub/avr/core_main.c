/* ATmega2560 link test of the control core alone: Algorithms 1 and 2, f,
 * the supervisor and the sensor table, fed from volatile inputs (standing
 * in for UART/CAN-controller registers) so nothing is optimised away. */
#include <stdint.h>

#include "assist.h"
#include "crc8.h"
#include "sensor_table.h"
#include "supervisor.h"

volatile int16_t g_in_raw[4];
volatile uint8_t g_in_sensor;
volatile uint16_t g_in_cm;
volatile uint32_t g_clock_ms;
volatile int16_t g_out_raw[2];
volatile uint8_t g_out_status[3];

static sensor_table_t g_table;

int main(void)
{
    const assist_params_t params = { ASSIST_DEFAULT_D_STOP_M, ASSIST_DEFAULT_D_MAX_M };
    sensor_table_init(&g_table);
    freshness_t joystick;
    freshness_init(&joystick, g_clock_ms);
    for (;;) {
        const uint32_t now = g_clock_ms;
        const uint8_t id = g_in_sensor;
        sensor_table_update(&g_table, id, g_in_cm <= 280u, (float)g_in_cm * 0.01f,
                            (float)id * 30.0f, now);
        freshness_mark(&joystick, now);
        const nearest_obstacle_t nearest = sensor_table_nearest(&g_table, now, 200u);
        assist_input_t in;
        in.v_d = (float)g_in_raw[0] * 0.001f;
        in.w_d = (float)g_in_raw[1] * 0.001f;
        in.v = (float)g_in_raw[2] * 0.001f;
        in.w = (float)g_in_raw[3] * 0.001f;
        in.has_obstacle = nearest.found;
        in.d_m = nearest.distance_m;
        in.theta_deg = nearest.bearing_deg;
        assist_output_t out;
        assist_compute(&params, &in, &out);
        g_out_raw[0] = assist_apply_gain_raw(g_in_raw[0], out.f_v);
        g_out_raw[1] = assist_apply_gain_raw(g_in_raw[1], out.f_w);
        supervisor_inputs_t sup = { freshness_is_stale(&joystick, now, 100u),
                                    false,
                                    sensor_table_any_stale(&g_table, now, 200u),
                                    false,
                                    true,
                                    false,
                                    false };
        g_out_status[0] = (uint8_t)supervisor_state(&sup);
        g_out_status[1] = supervisor_faults(&sup);
        const uint8_t frame[7] = { (uint8_t)g_out_raw[0], (uint8_t)g_out_raw[1], 0, 0, 0, 0, 0 };
        g_out_status[2] = crc8_sae_j1850(frame, sizeof frame);
    }
}
