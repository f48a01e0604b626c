"""The PIC16F877's EEPROM parameter block, as the board reads it (firmware/bsp/pic16f877).

Layout from address 0: the params_t fields in struct order, little-endian (16-bit fields
first, then the 8-bit ones), then the CRC-16/CCITT-FALSE of those bytes, low byte first.
A block whose checksum does not match (a new chip reads all 0xFF) gives the defaults and
sets telemetry flag bit 1.

`eeprom_hex()` writes the block as an Intel hex file of the data EEPROM (word address
0x2100 = byte address 0x4200 in a PIC16 hex file), which any PIC programmer loads next to
the program image, so parameters change without a rebuild.

Standard library only.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

# params_t: four uint16_t then two uint8_t (firmware/src/params.h).
_LAYOUT = "<HHHHBB"
BLOCK_BYTES = struct.calcsize(_LAYOUT) + 2
EEPROM_HEX_BASE = 0x4200   # byte address of EEPROM location 0 in a PIC16 .hex


@dataclass(frozen=True)
class EepromParams:
    """The stored parameter fields, in params_t order (all times in 1 ms control ticks)."""

    latch_pulse_ms: int
    step_timeout_ms: int
    double_support_max_ms: int
    launch_delay_ms: int
    debounce_ms: int
    gyro_avg_samples: int


def checksum(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), as params_checksum() computes it."""
    return binascii.crc_hqx(data, 0xFFFF)


def block(params: object) -> bytes:
    """The EEPROM bytes for `params` (an EepromParams or anything with the same fields,
    such as binding.firmware.FirmwareParams). Range checks are the firmware's."""
    values = tuple(getattr(params, name) for name in EepromParams.__dataclass_fields__)
    body = struct.pack(_LAYOUT, *values)
    return body + struct.pack("<H", checksum(body))


def parse_block(data: bytes) -> EepromParams | None:
    """The parameters in an EEPROM image, or None if the checksum does not match."""
    if len(data) < BLOCK_BYTES:
        return None
    body, (crc,) = data[:BLOCK_BYTES - 2], struct.unpack("<H", data[BLOCK_BYTES - 2:BLOCK_BYTES])
    if checksum(body) != crc:
        return None
    return EepromParams(*struct.unpack(_LAYOUT, body))


def eeprom_hex(data: bytes) -> str:
    """Intel hex (INHX32) text of EEPROM bytes from location 0: one data byte per 16-bit
    program word, as PIC16 hex files store the data EEPROM."""
    lines = [":020000040000FA"]
    words = b"".join(bytes([b, 0]) for b in data)
    for off in range(0, len(words), 16):
        chunk = words[off:off + 16]
        addr = EEPROM_HEX_BASE + off
        rec = bytes([len(chunk), addr >> 8, addr & 0xFF, 0]) + chunk
        lines.append(":" + rec.hex().upper() + f"{(-sum(rec)) & 0xFF:02X}")
    lines.append(":00000001FF")
    return "\n".join(lines) + "\n"


__all__ = ["BLOCK_BYTES", "EepromParams", "block", "checksum", "eeprom_hex", "parse_block"]
