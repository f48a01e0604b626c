/* crc16.h - CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, xorout 0.
 * Check value over ASCII "123456789" is 0x29B1. Used by telemetry frames and by the
 * EEPROM parameter block checksum. */
#ifndef CRC16_H
#define CRC16_H

#include <stdint.h>

#define CRC16_INIT 0xFFFFu

/* Feed one byte; returns the updated CRC. Byte-wise, table-free (no 512-byte table in ROM). */
uint16_t crc16_update(uint16_t crc, uint8_t byte);

#endif
