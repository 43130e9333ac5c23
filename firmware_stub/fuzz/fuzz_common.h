/* Shared invariant checks for the libFuzzer harnesses: whatever arrives,
 * every MOTOR_COMMAND must be well-formed and satisfy condition (7). */
#ifndef WHEELCHAIR_FUZZ_COMMON_H
#define WHEELCHAIR_FUZZ_COMMON_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "assist.h"
#include "can_codec.h"
#include "controller.h"
#include "crc8.h"

/* abort() makes libFuzzer record the input as a crash. */
#define FUZZ_REQUIRE(cond)                                                                         \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            abort();                                                                               \
        }                                                                                          \
    } while (0)

static inline int16_t fuzz_le16(const uint8_t *p)
{
    return (int16_t)(uint16_t)(p[0] | (p[1] << 8));
}

/* Checks one frame the controller emitted against the demand it answered. */
static inline void fuzz_check_output(const controller_t *ctl, const can_tx_frame_t *frame)
{
    FUZZ_REQUIRE(frame->len == 8);
    FUZZ_REQUIRE(frame->data[7] == crc8_sae_j1850(frame->data, 7));
    if (frame->id == CAN_ID_CONTROLLER_STATUS) {
        FUZZ_REQUIRE(frame->data[0] <= 3);
        FUZZ_REQUIRE((frame->data[1] & 0xE0u) == 0);
        const uint16_t mm = (uint16_t)(frame->data[2] | (frame->data[3] << 8));
        const int16_t cdeg = fuzz_le16(&frame->data[4]);
        if (mm != 0xFFFFu) {
            FUZZ_REQUIRE(cdeg > -18000 && cdeg <= 18000);
        }
        return;
    }
    FUZZ_REQUIRE(frame->id == CAN_ID_MOTOR_COMMAND);
    const int16_t v = fuzz_le16(&frame->data[0]);
    const int16_t w = fuzz_le16(&frame->data[2]);
    const uint8_t flags = frame->data[4];
    FUZZ_REQUIRE((flags & ~0x07u) == 0);
    if (flags & MOTOR_FLAG_SAFE_STOP) {
        FUZZ_REQUIRE(v == 0 && w == 0);
        FUZZ_REQUIRE(ctl->last_command.state != CONTROLLER_STATE_RUNNING);
        return;
    }
    FUZZ_REQUIRE(assist_preserves_intention_raw(ctl->demand.v_raw, v));
    FUZZ_REQUIRE(assist_preserves_intention_raw(ctl->demand.w_raw, w));
}

static inline void fuzz_check_outputs(const controller_t *ctl, const can_tx_frame_t *frames,
                                      size_t count)
{
    FUZZ_REQUIRE(count <= CONTROLLER_MAX_TX);
    for (size_t i = 0; i < count; ++i) {
        fuzz_check_output(ctl, &frames[i]);
    }
}

#endif
