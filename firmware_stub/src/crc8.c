#include "crc8.h"

uint8_t crc8_sae_j1850(const uint8_t *data, size_t len)
{
    uint8_t crc = 0xFFu;
    for (size_t i = 0; i < len; ++i) {
        crc ^= data[i];
        for (int bit = 0; bit < 8; ++bit) {
            /* Bitwise rather than a 256-byte table so the AVR build keeps
             * its flash for the rules; eight bytes per frame is cheap. */
            crc = (uint8_t)((crc & 0x80u) ? (uint8_t)(crc << 1) ^ 0x1Du : (uint8_t)(crc << 1));
        }
    }
    return (uint8_t)(crc ^ 0xFFu);
}
