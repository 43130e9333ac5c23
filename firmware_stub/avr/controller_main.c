/* ATmega2560 link test of the whole controller logic (control core, CAN
 * codec from cantools, MAVLink parser from mavgen): what an AVR board with
 * a CAN controller and a UART would run, minus the register drivers. The
 * volatile "registers" keep every path live. */
#include <stdint.h>

#include "controller.h"

volatile uint8_t g_uart_rx;
volatile uint8_t g_can_rx[8];
volatile uint16_t g_can_id;
volatile uint8_t g_can_len;
volatile uint32_t g_clock_ms;
volatile uint8_t g_can_tx[8];

static controller_t g_controller;

static void transmit(const can_tx_frame_t *frames, size_t count)
{
    for (size_t i = 0; i < count; ++i) {
        for (uint8_t b = 0; b < 8; ++b) {
            g_can_tx[b] = frames[i].data[b];
        }
    }
}

int main(void)
{
    const controller_config_t config = controller_default_config();
    controller_init(&g_controller, &config, g_clock_ms);
    can_tx_frame_t out[CONTROLLER_MAX_TX];
    for (;;) {
        const uint32_t now = g_clock_ms;
        const uint8_t byte = g_uart_rx;
        controller_on_serial(&g_controller, &byte, 1, now);
        uint8_t data[8];
        for (uint8_t b = 0; b < 8; ++b) {
            data[b] = g_can_rx[b];
        }
        transmit(out, controller_on_can(&g_controller, g_can_id, false, data, g_can_len, now, out));
        transmit(out, controller_poll(&g_controller, now, out));
    }
}
