"""The signal bits Python shares with the firmware: the one Python place they are written.

The firmware's own list is `firmware/src/signals.h`; the host library exports it and
`binding.firmware` checks `C_NAMES` against it whenever it loads a library (a mismatch is a
`LibraryMismatch`, a UserError). Plain constants, so the plant and the telemetry codec can
import them without loading a library. Layout in docs/architecture.md, "Signals".
"""
from __future__ import annotations

# `inputs` byte handed to the firmware (1 = closed / pressed)
IN_OUTER = 0x01
IN_INNER = 0x02
IN_START = 0x04
INPUTS = (IN_OUTER, IN_INNER, IN_START)   # bit order
# telemetry `inputs` byte only: the raw (undebounced) foot switches
IN_OUTER_RAW = 0x10
IN_INNER_RAW = 0x20

# `valves` byte (1 = energised)
VALVE_FRONT = 0x01          # muscles pulling the outer legs forward relative to the body
VALVE_BACK = 0x02           # their antagonists
VALVE_LATCH_OUTER = 0x04    # outer knee latch cylinder pressurised = latch released
VALVE_LATCH_INNER = 0x08    # inner knee latch released
VALVES = (VALVE_FRONT, VALVE_BACK, VALVE_LATCH_OUTER, VALVE_LATCH_INNER)   # bit order
VALVE_NAMES = ("FRONT", "BACK", "LATCH_OUTER", "LATCH_INNER")
ALL_VALVES = VALVE_FRONT | VALVE_BACK | VALVE_LATCH_OUTER | VALVE_LATCH_INNER

# telemetry `flags` byte
FLAG_PARAM_REFUSED = 0x01   # a parameter block was refused (out of range)
FLAG_PARAM_DEFAULTS = 0x02  # stored block blank/corrupt/refused: defaults in use
FLAG_UART_OVERFLOW = 0x04   # a frame was dropped for lack of queue room
FLAG_CONTROL_OVERRUN = 0x08  # a control tick ended after the next one was due (the PIC resets)


def bit_number(mask: int) -> int:
    """The bit number of a one-bit mask (VALVE_BACK -> 1)."""
    if mask <= 0 or mask & (mask - 1):
        raise ValueError(f"{mask:#x} is not a one-bit mask")
    return mask.bit_length() - 1


# Every constant above under its C name in signals.h (the same names), for the check against
# the library.
C_NAMES: dict[str, int] = {
    name: value for name, value in dict(globals()).items()
    if name.startswith(("IN_", "VALVE_", "FLAG_")) and type(value) is int
}
