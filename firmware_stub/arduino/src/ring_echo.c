#include "ring_echo.h"

#include "ring_config.h"

/* Longest pulse worth converting; anything longer is out of range anyway, and the cap keeps
 * width * speed of sound inside 32 bits. */
#define RING_ECHO_WIDTH_CAP_US 1000000UL

ring_reading ring_echo_reading(ring_echo_status status, uint32_t width_us, uint16_t min_cm,
                               uint16_t max_cm)
{
    ring_reading r;
    r.distance_cm = (uint16_t)(max_cm + 1u);
    r.quality = RING_QUALITY_GOOD;
    if (status == RING_ECHO_NONE) {
        r.quality = RING_QUALITY_INVALID;
        return r;
    }
    if (status != RING_ECHO_DONE) {
        return r;
    }
    if (width_us > RING_ECHO_WIDTH_CAP_US) {
        width_us = RING_ECHO_WIDTH_CAP_US;
    }
    /* Round trip: distance = width * c / 2; in cm with c in m/s: width * c / 20000. */
    uint32_t cm = (width_us * RING_SPEED_OF_SOUND + 10000UL) / 20000UL;
    if (cm > max_cm) {
        return r;
    }
    r.distance_cm = (uint16_t)(cm < min_cm ? min_cm : cm);
    return r;
}
