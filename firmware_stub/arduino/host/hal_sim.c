#include "hal_sim.h"

#include <stdlib.h>
#include <string.h>

#include "ring_hal.h"

typedef struct {
    int32_t target_cm;
    int armed;
    uint32_t rise_us;
    uint32_t fall_us;
} sim_sensor;

static struct {
    uint32_t now_us;
    uint32_t baud;
    sim_sensor sensor[RING_MAX_SENSORS];
    uint8_t *out; /* bytes written, wire order */
    size_t out_len;
    size_t out_cap;
    size_t on_wire;     /* how many of them have left the FIFO */
    uint64_t drain_acc; /* bit-times accumulated towards the next byte, scaled by 1e6 */
    sim_trigger_event triggers[SIM_MAX_TRIGGERS];
    size_t trigger_count;
} sim;

static int reached(uint32_t now, uint32_t t)
{
    return (int32_t)(now - t) >= 0;
}

void sim_reset(uint32_t start_us)
{
    free(sim.out);
    memset(&sim, 0, sizeof sim);
    sim.now_us = start_us;
    for (int i = 0; i < RING_MAX_SENSORS; i++) {
        sim.sensor[i].target_cm = SIM_NOTHING;
    }
}

void sim_free(void)
{
    free(sim.out);
    sim.out = NULL;
    sim.out_len = sim.out_cap = sim.on_wire = 0;
}

void sim_set_target_cm(uint8_t sensor, int32_t cm)
{
    sim.sensor[sensor].target_cm = cm;
}

void sim_advance(uint32_t us)
{
    sim.now_us += us;
    if (sim.baud == 0) {
        return;
    }
    /* 8N1: ten bit times per byte. */
    sim.drain_acc += (uint64_t)us * sim.baud;
    uint64_t bytes = sim.drain_acc / 10000000u;
    sim.drain_acc %= 10000000u;
    size_t queued = sim.out_len - sim.on_wire;
    if (queued == 0) {
        sim.drain_acc = 0; /* an idle line does not bank time */
        return;
    }
    sim.on_wire += bytes < queued ? (size_t)bytes : queued;
}

const uint8_t *sim_output(size_t *len, int include_queued)
{
    *len = include_queued ? sim.out_len : sim.on_wire;
    return sim.out;
}

const sim_trigger_event *sim_triggers(size_t *count)
{
    *count = sim.trigger_count;
    return sim.triggers;
}

uint32_t sim_baud(void)
{
    return sim.baud;
}

void hal_init(uint32_t baud)
{
    sim.baud = baud;
}

uint32_t hal_micros(void)
{
    return sim.now_us;
}

void hal_trigger(uint16_t mask)
{
    if (sim.trigger_count < SIM_MAX_TRIGGERS) {
        sim.triggers[sim.trigger_count].time_us = sim.now_us;
        sim.triggers[sim.trigger_count].mask = mask;
        sim.trigger_count++;
    }
    for (int i = 0; i < RING_MAX_SENSORS; i++) {
        if (!(mask & (1u << i))) {
            continue;
        }
        sim_sensor *s = &sim.sensor[i];
        s->armed = 1;
        s->rise_us = sim.now_us + SIM_ECHO_DELAY_US;
        if (s->target_cm >= 0) {
            /* Round trip at the firmware's speed of sound, so readings come back exact. */
            s->fall_us = s->rise_us +
                         (uint32_t)(((uint64_t)s->target_cm * 20000u + RING_SPEED_OF_SOUND / 2) /
                                    RING_SPEED_OF_SOUND);
        } else {
            s->fall_us = s->rise_us + SIM_ECHO_TIMEOUT_US;
        }
    }
}

ring_echo_status hal_echo(uint8_t sensor, uint32_t *width_us)
{
    const sim_sensor *s = &sim.sensor[sensor];
    if (!s->armed || s->target_cm == SIM_BROKEN || !reached(sim.now_us, s->rise_us)) {
        return RING_ECHO_NONE;
    }
    if (!reached(sim.now_us, s->fall_us)) {
        return RING_ECHO_HIGH;
    }
    *width_us = s->fall_us - s->rise_us;
    return RING_ECHO_DONE;
}

uint16_t hal_serial_room(void)
{
    size_t queued = sim.out_len - sim.on_wire;
    return queued >= SIM_UART_FIFO - 1 ? 0 : (uint16_t)(SIM_UART_FIFO - 1 - queued);
}

void hal_serial_write(const uint8_t *data, uint16_t len)
{
    if (len > hal_serial_room()) {
        abort(); /* the application broke the HAL contract: a real UART would block or drop */
    }
    if (sim.out_len + len > sim.out_cap) {
        size_t cap = sim.out_cap ? sim.out_cap * 2 : 65536;
        while (cap < sim.out_len + len) {
            cap *= 2;
        }
        uint8_t *grown = realloc(sim.out, cap);
        if (grown == NULL) {
            abort();
        }
        sim.out = grown;
        sim.out_cap = cap;
    }
    memcpy(sim.out + sim.out_len, data, len);
    sim.out_len += len;
}
