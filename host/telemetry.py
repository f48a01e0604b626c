"""Telemetry frames, format 1: the byte layout, a streaming decoder and an encoder.

The firmware sends one 37-byte frame every 20 ms (docs/telemetry.md has the layout byte by
byte). Bytes arrive from a serial line in arbitrary chunks, and a real line loses, flips and
invents bytes, so the decoder finds frames by three checks in turn:

1. the two sync bytes 0xA5 0x5A,
2. the length byte (32 payload bytes for format 1),
3. the CRC-16/CCITT-FALSE over length + payload,

and then reads only format 1 (a good frame of another format is skipped whole and counted).

A candidate that fails a check is abandoned by one byte only, so a true frame starting inside
a corrupt one is still found: after any damage the decoder is back in step at the first intact
frame. A frame whose CRC fails is never yielded.

    decoder = Decoder()
    for chunk in chunks:
        for frame in decoder.feed(chunk):
            print(frame.seq, frame.encoder_counts)
    print(decoder.stats)
"""
from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field, fields
from typing import Iterable

from binding import signals

SYNC = b"\xa5\x5a"
PAYLOAD_LEN = 32
FRAME_LEN = 2 + 1 + PAYLOAD_LEN + 2          # sync, LEN, payload, CRC = 37 bytes
FORMAT = 1
ENCODERS = 4
VALVES = 4
GYRO_SCALE = 16                              # the frame carries mean ADC code x 16

# inputs, valves and flags bytes: the bits are binding/signals.py's (checked against the
# firmware's signals.h whenever a library is loaded), under this codec's names.
IN_OUTER, IN_INNER, IN_START = signals.IN_OUTER, signals.IN_INNER, signals.IN_START
IN_OUTER_RAW, IN_INNER_RAW = signals.IN_OUTER_RAW, signals.IN_INNER_RAW
V_FRONT, V_BACK = signals.VALVE_FRONT, signals.VALVE_BACK
V_LATCH_OUTER, V_LATCH_INNER = signals.VALVE_LATCH_OUTER, signals.VALVE_LATCH_INNER
VALVE_NAMES = tuple(n.lower() for n in signals.VALVE_NAMES)   # in bit order
ENCODER_NAMES = ("hip", "inner_knee", "left_outer_knee", "right_outer_knee")
# flags byte
F_PARAM_REFUSED, F_PARAMS_DEFAULTED = signals.FLAG_PARAM_REFUSED, signals.FLAG_PARAM_DEFAULTS
F_UART_OVERFLOW = signals.FLAG_UART_OVERFLOW
TELEMETRY_PERIOD_MS = 20                     # one frame per 20 control ticks (50 Hz)

# Controller state and fault codes (firmware/src/controller.h, tabulated in docs/telemetry.md)
STATE_NAMES = {0: "idle", 1: "launch", 2: "inner_stance", 3: "outer_stance", 4: "fault"}
FAULT_NAMES = {0: "none", 1: "no_heel_strike", 2: "switches_stuck"}

# Whole frame, little-endian: sync0 sync1 len | format version seq tick | 4 x i16 encoders |
# u16 gyro | inputs valves state fault | u16 steps | 4 x u8 errors | 4 x u8 valve counters |
# flags | u16 crc
_FRAME = struct.Struct("<BBB BBB I 4h H BBBB H 4B 4B B H")
assert _FRAME.size == FRAME_LEN
_SYNC0, _SYNC1 = SYNC[0], SYNC[1]


def crc16_ccitt_false(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, xorout 0.

    binascii.crc_hqx is exactly this polynomial, unreflected, with the initial value given,
    so the C implementation does the work; check value of b"123456789" is 0x29B1.
    """
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded telemetry frame, fields as sent (counts and codes, not physical units).

    host.units turns counts and ADC codes into angles and rates.
    """

    format: int
    version: int                  # (major << 4) | minor
    seq: int                      # 0..255, +1 per frame
    tick_ms: int                  # control ticks (1 kHz) since reset at the sampling instant
    encoder_counts: tuple[int, int, int, int]
    gyro_x16: int                 # mean ADC code x 16
    inputs: int
    valves: int
    state: int
    fault: int
    step_count: int
    encoder_errors: tuple[int, int, int, int]
    valve_counts: tuple[int, int, int, int]
    flags: int

    @property
    def time_s(self) -> float:
        return self.tick_ms / 1000.0

    @property
    def version_str(self) -> str:
        return f"{self.version >> 4}.{self.version & 0x0F}"

    @property
    def gyro_adc(self) -> float:
        """Mean ADC code (0..1023, fractional: the firmware averages)."""
        return self.gyro_x16 / GYRO_SCALE

    @property
    def outer(self) -> bool:
        return bool(self.inputs & IN_OUTER)

    @property
    def inner(self) -> bool:
        return bool(self.inputs & IN_INNER)

    @property
    def start(self) -> bool:
        return bool(self.inputs & IN_START)


FRAME_FIELDS = tuple(f.name for f in fields(Frame))


def encode(frame: Frame) -> bytes:
    """The 37 bytes the firmware would send for `frame` (for tests and tools)."""
    body = _FRAME.pack(
        _SYNC0, _SYNC1, PAYLOAD_LEN,
        frame.format, frame.version, frame.seq, frame.tick_ms,
        *frame.encoder_counts, frame.gyro_x16,
        frame.inputs, frame.valves, frame.state, frame.fault, frame.step_count,
        *frame.encoder_errors, *frame.valve_counts, frame.flags, 0,
    )
    crc = crc16_ccitt_false(body[2:FRAME_LEN - 2])
    return body[:FRAME_LEN - 2] + struct.pack("<H", crc)


def make_frame(**overrides: object) -> Frame:
    """A Frame with neutral defaults (format 1, version 1.0, gyro at mid-scale), for tests."""
    values: dict[str, object] = dict(
        format=FORMAT, version=0x10, seq=0, tick_ms=0, encoder_counts=(0, 0, 0, 0),
        gyro_x16=512 * GYRO_SCALE, inputs=0, valves=0, state=0, fault=0, step_count=0,
        encoder_errors=(0, 0, 0, 0), valve_counts=(0, 0, 0, 0), flags=0,
    )
    values.update(overrides)
    return Frame(**values)  # type: ignore[arg-type]


def _parse(buf: bytes | bytearray, i: int) -> Frame:
    v = _FRAME.unpack_from(buf, i)
    return Frame(
        format=v[3], version=v[4], seq=v[5], tick_ms=v[6],
        encoder_counts=v[7:11], gyro_x16=v[11],
        inputs=v[12], valves=v[13], state=v[14], fault=v[15], step_count=v[16],
        encoder_errors=v[17:21], valve_counts=v[21:25], flags=v[25],
    )


@dataclass
class DecoderStats:
    """What the decoder has seen so far.

    bytes_in       every byte fed
    frames         frames yielded (CRC good)
    crc_failures   candidates with sync and length right but a wrong CRC
    bytes_skipped  bytes that belong to no good frame (garbage, damaged frames); bytes still
                   buffered waiting for the rest of a frame are counted by `pending`
    unsupported_frames  frames with a good CRC but a format other than 1 (skipped whole)
    sequence_gaps  places where the sequence number did not go up by one
    frames_lost    frames missing at those places, from the sequence number (mod 256)
    """

    bytes_in: int = 0
    frames: int = 0
    crc_failures: int = 0
    bytes_skipped: int = 0
    sequence_gaps: int = 0
    frames_lost: int = 0
    unsupported_frames: int = 0

    def as_dict(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in
                ("bytes_in", "frames", "crc_failures", "bytes_skipped", "sequence_gaps",
                 "frames_lost", "unsupported_frames")}


@dataclass
class Decoder:
    """Streaming frame decoder: feed() it chunks of any size, it returns the frames completed.

    State between calls is only the unconsumed tail of the stream (less than one frame plus a
    sync byte, except while a candidate waits for its last bytes).
    """

    stats: DecoderStats = field(default_factory=DecoderStats)
    _buf: bytearray = field(default_factory=bytearray, repr=False)
    _last_seq: int | None = field(default=None, repr=False)

    @property
    def pending(self) -> int:
        """Bytes held back, waiting for more data to decide whether they start a frame."""
        return len(self._buf)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Frame]:
        self.stats.bytes_in += len(chunk)
        buf = self._buf
        buf += chunk
        out: list[Frame] = []
        n = len(buf)
        i = 0
        skipped = 0
        crc = binascii.crc_hqx
        while True:
            j = buf.find(SYNC, i)
            if j < 0:
                # keep a trailing 0xA5: it may be the first half of a sync split across chunks
                keep = 1 if n > i and buf[n - 1] == _SYNC0 else 0
                skipped += n - keep - i
                i = n - keep
                break
            skipped += j - i
            i = j
            if n - i < 3:
                break
            if buf[i + 2] != PAYLOAD_LEN:
                i += 1
                skipped += 1
                continue
            if n - i < FRAME_LEN:
                break
            end = i + FRAME_LEN
            if crc(buf[i + 2:end - 2], 0xFFFF) != buf[end - 2] | (buf[end - 1] << 8):
                self.stats.crc_failures += 1
                i += 1
                skipped += 1
                continue
            if buf[i + 3] != FORMAT:
                # a good frame of another format: not ours to read (docs/telemetry.md)
                self.stats.unsupported_frames += 1
                skipped += FRAME_LEN
                i = end
                continue
            frame = _parse(buf, i)
            self._count_sequence(frame.seq)
            out.append(frame)
            i = end
        del buf[:i]
        self.stats.bytes_skipped += skipped
        self.stats.frames += len(out)
        return out

    def finish(self) -> None:
        """End of stream: whatever is still buffered can never become a frame."""
        self.stats.bytes_skipped += len(self._buf)
        self._buf.clear()

    def _count_sequence(self, seq: int) -> None:
        last = self._last_seq
        if last is not None and seq != (last + 1) & 0xFF:
            self.stats.sequence_gaps += 1
            self.stats.frames_lost += (seq - last - 1) & 0xFF
        self._last_seq = seq


def decode_all(data: bytes | bytearray | Iterable[bytes]) -> tuple[list[Frame], DecoderStats]:
    """Decode a whole recording (bytes, or an iterable of chunks); returns frames and stats."""
    decoder = Decoder()
    frames: list[Frame] = []
    chunks: Iterable[bytes] = [bytes(data)] if isinstance(data, (bytes, bytearray)) else data
    for chunk in chunks:
        frames.extend(decoder.feed(chunk))
    decoder.finish()
    return frames, decoder.stats
