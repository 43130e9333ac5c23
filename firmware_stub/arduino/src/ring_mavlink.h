/* The mavgen headers (generated into build/mavlink), configured for this board. */
#ifndef RING_MAVLINK_H
#define RING_MAVLINK_H

/* The board sends on one UART and parses nothing, so the library's per-channel state
 * (a status and a whole message buffer per channel) is kept to a single channel. */
#define MAVLINK_COMM_NUM_BUFFERS 1
/* The profile is unsigned; leaving signing out saves ~2 KB of flash and 256 B of RAM
 * (SHA-256 tables) on the AVR. */
#define MAVLINK_NO_SIGN_PACKET
#define MAVLINK_NO_SIGNATURE_CHECK
#include "common/mavlink.h"

#endif
