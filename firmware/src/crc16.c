/* crc16.c - CRC-16/CCITT-FALSE, one byte at a time. */
#include "crc16.h"

uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    uint8_t hi = (uint8_t)(crc >> 8);
    uint8_t lo = (uint8_t)crc;
    uint8_t x;
    CRC16_STEP(hi, lo, byte, x);
    return (uint16_t)(((uint16_t)hi << 8) | lo);
}
