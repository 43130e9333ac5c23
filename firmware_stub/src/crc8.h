/* CRC-8/SAE-J1850 as used by every frame of the wheelchair CAN contract. */
#ifndef WHEELCHAIR_CRC8_H
#define WHEELCHAIR_CRC8_H

#include <stddef.h>
#include <stdint.h>

/* CRC-8/SAE-J1850: poly 0x1D, init 0xFF, no reflection, final xor 0xFF.
 * The check value of "123456789" is 0x4B. */
uint8_t crc8_sae_j1850(const uint8_t *data, size_t len);

#endif
