/* The latest reading of each ultrasonic sensor, and the nearest obstacle
 * among them. Fixed-size, no heap. */
#ifndef WHEELCHAIR_SENSOR_TABLE_H
#define WHEELCHAIR_SENSOR_TABLE_H

#include <stdbool.h>
#include <stdint.h>

/* Sensor ids 0..SENSOR_TABLE_CAPACITY-1 are tracked; the default ring has 12. */
#define SENSOR_TABLE_CAPACITY 32u

typedef struct {
    bool seen;           /* a DISTANCE_SENSOR with this id has arrived */
    bool valid;          /* the latest reading is a valid echo within range */
    float distance_m;    /* meaningful only when valid */
    float bearing_deg;   /* counter-clockwise from forward, (-180, 180] */
    uint32_t updated_ms; /* controller clock when the latest reading arrived */
} sensor_slot_t;

typedef struct {
    sensor_slot_t slots[SENSOR_TABLE_CAPACITY];
} sensor_table_t;

typedef struct {
    bool found; /* false: no sensor reports anything in range */
    float distance_m;
    float bearing_deg;
    uint8_t sensor_id;
} nearest_obstacle_t;

void sensor_table_init(sensor_table_t *table);

/* Stores the latest reading of sensor `id`. Returns false (and stores
 * nothing) for an id beyond the capacity or a non-finite bearing. */
bool sensor_table_update(sensor_table_t *table, uint8_t id, bool valid, float distance_m,
                         float bearing_deg, uint32_t now_ms);

/* True once any sensor has reported. */
bool sensor_table_any_seen(const sensor_table_t *table);

/* True when some sensor that has reported before has not reported within
 * timeout_ms, or when no sensor has reported at all. Being blind in one
 * direction is as unsafe as being blind in all. */
bool sensor_table_any_stale(const sensor_table_t *table, uint32_t now_ms, uint32_t timeout_ms);

/* The smallest valid reading among readings no older than max_age_ms. */
nearest_obstacle_t sensor_table_nearest(const sensor_table_t *table, uint32_t now_ms,
                                        uint32_t max_age_ms);

#endif
