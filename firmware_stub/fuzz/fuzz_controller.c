/* libFuzzer: the whole controller under interleaved CAN frames, serial
 * bytes (garbage, truncated or corrupted MAVLink) and clock jumps. Input is
 * a sequence of operations; the first byte of each picks the kind:
 *   0..99    CAN frame: [id_lo][id_hi][len][8 bytes]
 *   100..199 serial chunk: [n] then n bytes
 *   200..249 advance the clock by [dt] ms and poll
 *   250..255 serial device fails / recovers
 * After every operation all emitted frames must satisfy the invariants. */
#include <stddef.h>
#include <stdint.h>

#include "fuzz_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static controller_t ctl;
    controller_config_t config = controller_default_config();
    if (size > 0 && (data[0] & 1u)) {
        config.mode = CONTROLLER_MODE_PASSTHROUGH;
    }
    uint32_t now = 0xFFFFF000u; /* start near the wrap so ages cross it */
    controller_init(&ctl, &config, now);
    can_tx_frame_t out[CONTROLLER_MAX_TX];
    size_t off = 1;
    while (off < size) {
        const uint8_t op = data[off++];
        if (op < 100) {
            if (off + 11 > size) {
                break;
            }
            const uint32_t id = (uint32_t)data[off] | ((uint32_t)(data[off + 1] & 0x07u) << 8);
            const uint8_t len = (uint8_t)(data[off + 2] % 9u);
            fuzz_check_outputs(&ctl, out,
                               controller_on_can(&ctl, id, false, data + off + 3, len, now, out));
            off += 11;
        } else if (op < 200) {
            if (off >= size) {
                break;
            }
            size_t n = data[off++];
            if (n > size - off) {
                n = size - off;
            }
            controller_on_serial(&ctl, data + off, n, now);
            off += n;
        } else if (op < 250) {
            if (off >= size) {
                break;
            }
            now += (uint32_t)data[off++] * 4u;
            fuzz_check_outputs(&ctl, out, controller_poll(&ctl, now, out));
            FUZZ_REQUIRE(controller_ms_until_due(&ctl, now) <= CONTROLLER_STATUS_PERIOD_MS);
        } else {
            controller_set_serial_failed(&ctl, (op & 1u) != 0);
        }
    }
    fuzz_check_outputs(&ctl, out, controller_poll(&ctl, now, out));
    return 0;
}
