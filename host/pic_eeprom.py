"""The PIC16F877's EEPROM parameter block, as the board reads it (firmware/bsp/pic16f877).

Layout from address 0: the params_t fields in struct order, little-endian (16-bit fields
first, then the 8-bit ones), then the CRC-16/CCITT-FALSE of those bytes, low byte first.
A block whose checksum does not match (a new chip reads all 0xFF) gives the defaults and
sets telemetry flag bit 1.

`eeprom_hex()` writes the block as an Intel hex file of the data EEPROM (word address
0x2100 = byte address 0x4200 in a PIC16 hex file), which any PIC programmer loads next to
the program image, so parameters change without a rebuild.

Where the layout comes from: this module parses the firmware's one parameter list,
`firmware/src/params_list.h` (`PARAMS_LIST`, one `X(name, type, default, min, max, unit,
power_of_two)` per line), rather than asking the host library. Two users need the layout
where no library can be assumed: `tools/pic/resources.py`, which runs in the PIC build before
the venv or the host library exist (it sizes the EEPROM from BLOCK_BYTES), and the
`maxloop pic eeprom` command line, whose options are made from these field names when the
command line is built. A header is the same source the compilers read, so the two cannot
drift apart; `tests/test_params_once.py` checks this parse against the library's exported
table all the same.

Standard library only.
"""

from __future__ import annotations

import binascii
import re
import struct
from dataclasses import dataclass, make_dataclass
from pathlib import Path

from maxloop.core.paths import package_file

PARAMS_LIST_PATH = package_file("maxloop.firmware", "src", "params_list.h")
EEPROM_HEX_BASE = 0x4200   # byte address of EEPROM location 0 in a PIC16 .hex

_C_TYPES = {"uint8_t": "B", "uint16_t": "H"}   # the struct codes of the types the list allows
_ENTRY = re.compile(
    r"^\s*X\(\s*(?P<name>[a-z_][a-z0-9_]*)\s*,\s*(?P<type>\w+)\s*,\s*(?P<default>\d+)u?\s*,"
    r"\s*(?P<min>\d+)u?\s*,\s*(?P<max>\d+)u?\s*,\s*\"(?P<unit>[^\"]*)\"\s*,\s*(?P<pow2>[01])\s*\)")


@dataclass(frozen=True)
class ParamSpec:
    """One line of PARAMS_LIST: a params_t field (times in 1 ms control ticks)."""

    name: str
    c_type: str           # "uint16_t" or "uint8_t"
    default: int
    low: int              # inclusive range
    high: int
    unit: str
    power_of_two: bool    # the value must also be a power of two

    @property
    def size_bytes(self) -> int:
        return struct.calcsize("<" + _C_TYPES[self.c_type])


def read_params_list(path: Path = PARAMS_LIST_PATH) -> tuple[ParamSpec, ...]:
    """The entries of PARAMS_LIST in `path`, in struct (= EEPROM) order."""
    text = path.read_text(encoding="utf-8")
    start = text.find("#define PARAMS_LIST(X)")
    if start < 0:
        raise RuntimeError(f"{path} has no `#define PARAMS_LIST(X)`")
    specs: list[ParamSpec] = []
    for line in text[start:].splitlines()[1:]:
        m = _ENTRY.match(line)
        if m is None:
            if line.strip().startswith("X("):
                raise RuntimeError(f"{path}: cannot read the PARAMS_LIST entry {line.strip()!r}")
            break
        if m["type"] not in _C_TYPES:
            raise RuntimeError(f"{path}: {m['name']} has type {m['type']}; "
                               f"the EEPROM block knows {', '.join(_C_TYPES)}")
        specs.append(ParamSpec(m["name"], m["type"], int(m["default"]), int(m["min"]),
                               int(m["max"]), m["unit"], m["pow2"] == "1"))
        if not line.rstrip().endswith("\\"):
            break
    if not specs:
        raise RuntimeError(f"{path}: PARAMS_LIST has no entries")
    return tuple(specs)


PARAMS: tuple[ParamSpec, ...] = read_params_list()
_LAYOUT = "<" + "".join(_C_TYPES[p.c_type] for p in PARAMS)
BLOCK_BYTES = struct.calcsize(_LAYOUT) + 2

EepromParams = make_dataclass("EepromParams", [(p.name, int) for p in PARAMS], frozen=True)
EepromParams.__module__ = __name__
EepromParams.__doc__ = ("The stored parameter fields, in params_t order (all times in 1 ms "
                        "control ticks); made from firmware/src/params_list.h.")


def checksum(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), as params_checksum() computes it."""
    return binascii.crc_hqx(data, 0xFFFF)


def block(params: object) -> bytes:
    """The EEPROM bytes for `params` (an EepromParams or anything with the same fields,
    such as binding.firmware.FirmwareParams). Range checks are the firmware's."""
    values = tuple(getattr(params, p.name) for p in PARAMS)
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


__all__ = ["BLOCK_BYTES", "EepromParams", "PARAMS", "ParamSpec", "block", "checksum",
           "eeprom_hex", "parse_block", "read_params_list"]
