/* Entry point of the bare avr-libc build. Under the Arduino core, ultrasonic_ring.ino's
 * setup() and loop() do the same. */
#if defined(__AVR__) && !defined(ARDUINO)

#include "ring_app.h"
#include "ring_hal.h"

int main(void)
{
    static ring_app app;
    ring_app_config cfg;
    ring_app_default_config(&cfg);
    hal_init(RING_BAUD);
    /* ring_config.h rejects inconsistent builds at compile time, so this cannot fail. */
    (void)ring_app_init(&app, &cfg, hal_micros());
    for (;;) {
        ring_app_step(&app);
    }
}

#endif
