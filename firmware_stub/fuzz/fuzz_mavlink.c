/* libFuzzer: arbitrary bytes on the ultrasonic serial port. The parser must
 * not crash, and whatever it stores must be a usable reading. */
#include <stddef.h>
#include <stdint.h>

#include "fuzz_common.h"
#include "sensor_rx.h"
#include "sensor_table.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static sensor_rx_t rx;
    static sensor_table_t table;
    freshness_t heartbeat;
    sensor_rx_init(&rx);
    sensor_table_init(&table);
    freshness_init(&heartbeat, 0);
    /* Serial reads arrive in arbitrary pieces: the first byte picks the
     * chunk size so frames get split at every possible point. */
    const size_t chunk = size > 0 ? (size_t)(data[0] % 64u) + 1u : 1u;
    uint32_t now = 0;
    for (size_t off = size > 0 ? 1 : 0; off < size; off += chunk) {
        const size_t n = size - off < chunk ? size - off : chunk;
        sensor_rx_feed(&rx, data + off, n, now, &table, &heartbeat);
        now += 5;
    }
    for (unsigned i = 0; i < SENSOR_TABLE_CAPACITY; ++i) {
        const sensor_slot_t *slot = &table.slots[i];
        if (!slot->seen) {
            continue;
        }
        FUZZ_REQUIRE(isfinite(slot->bearing_deg));
        FUZZ_REQUIRE(slot->bearing_deg > -180.0f && slot->bearing_deg <= 180.0f);
        if (slot->valid) {
            FUZZ_REQUIRE(isfinite(slot->distance_m) && slot->distance_m >= 0.0f);
            FUZZ_REQUIRE(slot->distance_m <= 655.35f);
        }
    }
    const nearest_obstacle_t nearest = sensor_table_nearest(&table, now, UINT32_MAX);
    if (nearest.found) {
        FUZZ_REQUIRE(nearest.sensor_id < SENSOR_TABLE_CAPACITY);
        FUZZ_REQUIRE(table.slots[nearest.sensor_id].valid);
    }
    return 0;
}
