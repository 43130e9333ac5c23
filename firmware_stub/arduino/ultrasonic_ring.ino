// Ultrasonic ring board: 12 HC-SR04 style sensors, MAVLink v2 DISTANCE_SENSOR stream
// (docs/contracts/ultrasonic-mavlink.md). All logic is plain C under src/ (host-tested with
// `make test`); this file only hands setup()/loop() to it. Pins: see src/hal_avr.c.
// Build without the IDE: `make avr`. For the IDE, `make sketch` assembles a folder with the
// generated MAVLink headers next to the sources (build/sketch/ultrasonic_ring).
#include "src/ring_app.h"
#include "src/ring_hal.h"

static ring_app app;

void setup()
{
    ring_app_config cfg;
    ring_app_default_config(&cfg);
    hal_init(RING_BAUD);
    ring_app_init(&app, &cfg, hal_micros());
}

void loop()
{
    ring_app_step(&app);
}
