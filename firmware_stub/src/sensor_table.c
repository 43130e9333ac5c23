#include "sensor_table.h"

#include <math.h>

void sensor_table_init(sensor_table_t *table)
{
    for (uint8_t i = 0; i < SENSOR_TABLE_CAPACITY; ++i) {
        table->slots[i].seen = false;
        table->slots[i].valid = false;
        table->slots[i].distance_m = 0.0f;
        table->slots[i].bearing_deg = 0.0f;
        table->slots[i].updated_ms = 0;
    }
}

bool sensor_table_update(sensor_table_t *table, uint8_t id, bool valid, float distance_m,
                         float bearing_deg, uint32_t now_ms)
{
    if (id >= SENSOR_TABLE_CAPACITY || !isfinite(bearing_deg)) {
        return false;
    }
    sensor_slot_t *slot = &table->slots[id];
    slot->seen = true;
    slot->valid = valid && isfinite(distance_m) && distance_m >= 0.0f;
    slot->distance_m = slot->valid ? distance_m : 0.0f;
    slot->bearing_deg = bearing_deg;
    slot->updated_ms = now_ms;
    return true;
}

bool sensor_table_any_seen(const sensor_table_t *table)
{
    for (uint8_t i = 0; i < SENSOR_TABLE_CAPACITY; ++i) {
        if (table->slots[i].seen) {
            return true;
        }
    }
    return false;
}

bool sensor_table_any_stale(const sensor_table_t *table, uint32_t now_ms, uint32_t timeout_ms)
{
    bool any_seen = false;
    for (uint8_t i = 0; i < SENSOR_TABLE_CAPACITY; ++i) {
        const sensor_slot_t *slot = &table->slots[i];
        if (!slot->seen) {
            continue;
        }
        any_seen = true;
        /* Unsigned subtraction keeps ages right across clock wrap-around. */
        if ((uint32_t)(now_ms - slot->updated_ms) > timeout_ms) {
            return true;
        }
    }
    return !any_seen;
}

nearest_obstacle_t sensor_table_nearest(const sensor_table_t *table, uint32_t now_ms,
                                        uint32_t max_age_ms)
{
    nearest_obstacle_t nearest = { false, 0.0f, 0.0f, 0 };
    for (uint8_t i = 0; i < SENSOR_TABLE_CAPACITY; ++i) {
        const sensor_slot_t *slot = &table->slots[i];
        if (!slot->seen || !slot->valid || (uint32_t)(now_ms - slot->updated_ms) > max_age_ms) {
            continue;
        }
        if (!nearest.found || slot->distance_m < nearest.distance_m) {
            nearest.found = true;
            nearest.distance_m = slot->distance_m;
            nearest.bearing_deg = slot->bearing_deg;
            nearest.sensor_id = i;
        }
    }
    return nearest;
}
