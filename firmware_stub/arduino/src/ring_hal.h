/* The hardware the ring application needs. hal_avr.c implements it on an ATmega2560 with
 * avr-libc; host/hal_sim.c implements it on a simulated clock, sensors and UART so the
 * application runs, unmodified, in host tests. */
#ifndef RING_HAL_H
#define RING_HAL_H

#include <stdint.h>

#include "ring_echo.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Clock, UART (8N1 at `baud`), trigger outputs and echo capture. */
void hal_init(uint32_t baud);

/* Free-running microseconds, wrapping at 2^32. */
uint32_t hal_micros(void);

/* Fires the sensors in `mask` together (a >= 10 us trigger pulse) and restarts their echo
 * capture. */
void hal_trigger(uint16_t mask);

/* What sensor `sensor`'s echo capture has seen since its last trigger; on RING_ECHO_DONE
 * `*width_us` is the pulse width. */
ring_echo_status hal_echo(uint8_t sensor, uint32_t *width_us);

/* Bytes hal_serial_write can take right now without blocking. */
uint16_t hal_serial_room(void);

/* Queues `len` <= hal_serial_room() bytes for transmission. */
void hal_serial_write(const uint8_t *data, uint16_t len);

#ifdef __cplusplus
}
#endif

#endif
