/* crc16.h - CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, xorout 0.
 * Check value over ASCII "123456789" is 0x29B1. Used by the telemetry frames (uartq.c) and
 * by the EEPROM parameter block checksum (params.c). */
#ifndef CRC16_H
#define CRC16_H

#include <stdint.h>

#define CRC16_INIT 0xFFFFu

/* One byte into a CRC held as two bytes (hi, lo: lvalues), with x an 8-bit scratch lvalue.
 * The byte-wise shift form of the 0x1021 polynomial,
 *     x = (crc >> 8) ^ byte;  x ^= x >> 4;  crc = (crc << 8) ^ (x << 12) ^ (x << 5) ^ x,
 * split into its two result bytes, so the PIC does only 8-bit work and no 16-bit shifts. */
#define CRC16_STEP(hi, lo, byte, x)                                                  \
    do {                                                                             \
        (x) = (uint8_t)((hi) ^ (byte));                                              \
        (x) ^= (uint8_t)((x) >> 4);                                                  \
        (hi) = (uint8_t)((lo) ^ (uint8_t)((x) << 4) ^ (uint8_t)((x) >> 3));          \
        (lo) = (uint8_t)((uint8_t)((x) << 5) ^ (x));                                 \
    } while (0)

/* Feed one byte; returns the updated CRC. */
uint16_t crc16_update(uint16_t crc, uint8_t byte);

#endif
