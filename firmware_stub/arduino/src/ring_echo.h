/* From an echo pulse to the reading the profile sends (docs/contracts/ultrasonic-mavlink.md). */
#ifndef RING_ECHO_H
#define RING_ECHO_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* What the echo capture saw for one sensor by the end of its listening window. */
typedef enum {
    RING_ECHO_NONE = 0, /* the echo line never rose: no sensor, or a broken one */
    RING_ECHO_HIGH,     /* it rose but had not fallen: no echo within the window */
    RING_ECHO_DONE      /* a complete pulse; its width is the round-trip time */
} ring_echo_status;

#define RING_QUALITY_GOOD    100
#define RING_QUALITY_INVALID 1

typedef struct {
    uint16_t distance_cm; /* max_cm + 1: nothing within range */
    uint8_t quality;      /* RING_QUALITY_GOOD or RING_QUALITY_INVALID */
} ring_reading;

/* The reading for an echo of `width_us` (used only with RING_ECHO_DONE), clipped to
 * [min_cm, max_cm], or max_cm + 1 for nothing within range. */
ring_reading ring_echo_reading(ring_echo_status status, uint32_t width_us, uint16_t min_cm,
                               uint16_t max_cm);

#ifdef __cplusplus
}
#endif

#endif
