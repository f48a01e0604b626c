/* crc16.c - CRC-16/CCITT-FALSE, one byte at a time. */
#include "crc16.h"

uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    /* The shift form of the 0x1021 polynomial: four XORs per byte instead of an 8-step
     * bit loop, which matters on the PIC (a frame is 33 bytes inside one control tick). */
    uint8_t x = (uint8_t)(crc >> 8) ^ byte;
    x ^= (uint8_t)(x >> 4);
    return (uint16_t)((uint16_t)(crc << 8) ^ (uint16_t)((uint16_t)x << 12) ^
                      (uint16_t)((uint16_t)x << 5) ^ (uint16_t)x);
}
