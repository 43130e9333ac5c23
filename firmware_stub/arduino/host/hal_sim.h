/* Host implementation of ring_hal.h: a simulated microsecond clock, HC-SR04-like sensors
 * and a UART that drains at its baud rate. Tests and ring_sim drive it. */
#ifndef HAL_SIM_H
#define HAL_SIM_H

#include <stddef.h>
#include <stdint.h>

#include "ring_config.h"

/* Sensor targets for sim_set_target_cm besides a distance. */
#define SIM_NOTHING (-1) /* no echo: the line stays high for the sensor's 38 ms timeout */
#define SIM_BROKEN  (-2) /* the echo line never rises */

/* HC-SR04 behaviour: echo rises this long after the trigger, and times out after. */
#define SIM_ECHO_DELAY_US   460u
#define SIM_ECHO_TIMEOUT_US 38000u
#define SIM_UART_FIFO       256u
#define SIM_MAX_TRIGGERS    4096

typedef struct {
    uint32_t time_us;
    uint16_t mask;
} sim_trigger_event;

/* Starts a fresh simulation with the clock at `start_us`. */
void sim_reset(uint32_t start_us);
void sim_set_target_cm(uint8_t sensor, int32_t cm);
/* Moves the simulated clock on and lets the UART drain. */
void sim_advance(uint32_t us);
/* Everything the UART has put on the wire (and what is still queued, if `include_queued`). */
const uint8_t *sim_output(size_t *len, int include_queued);
const sim_trigger_event *sim_triggers(size_t *count);
uint32_t sim_baud(void);
void sim_free(void);

#endif
