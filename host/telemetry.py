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

A damaged frame still passes the CRC once in 65536. So a frame must also be one the firmware
can send (`implausible`: reserved bits clear, known state and fault codes, the valves its
state allows, tick_ms a frame tick; docs/telemetry.md "Plausibility") and fit between its
neighbours (`discontinuity`: time forward by at most MAX_GAP_MS, seq in step with tick_ms,
counts and counters within what the firmware can do in that time, the same version). A frame
that is not plausible is rejected and counted. Every plausible frame is held back until the
next one has arrived (one frame, 20 ms, of latency; `finish()` yields the last) and is then
yielded if it follows the last frame yielded and the next one follows it; a lone frame
between two that agree without it is rejected (a lucky damaged frame); a break (a reset, a
long outage, another firmware) is yielded once the frame after it confirms it. No rejected
frame is ever yielded, counted in the sequence statistics or used to judge another.

    decoder = Decoder()
    for chunk in chunks:
        for frame in decoder.feed(chunk):
            print(frame.seq, frame.encoder_counts)
    for frame in decoder.finish():          # the last frame, held back for its successor
        print(frame.seq, frame.encoder_counts)
    print(decoder.stats)
"""
from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field, fields
from typing import Iterable

from maxloop.firmware import signals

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
FAULT_NAMES = {0: "none", 1: "no_heel_strike", 2: "switches_stuck", 3: "chatter"}

# Whole frame, little-endian: sync0 sync1 len | format version seq tick | 4 x i16 encoders |
# u16 gyro | inputs valves state fault | u16 steps | 4 x u8 errors | 4 x u8 valve counters |
# flags | u16 crc
_FRAME = struct.Struct("<BBB BBB I 4h H BBBB H 4B 4B B H")
assert _FRAME.size == FRAME_LEN
_SYNC0, _SYNC1 = SYNC[0], SYNC[1]

# ---- what a frame can be (docs/telemetry.md "Plausibility") -------------------------------
_INPUT_BITS = IN_OUTER | IN_INNER | IN_START | IN_OUTER_RAW | IN_INNER_RAW
_FLAG_BITS = 0
for _name, _bit in signals.C_NAMES.items():
    if _name.startswith("FLAG_"):
        _FLAG_BITS |= _bit           # every flag the firmware's one list has
_LATCHES = V_LATCH_OUTER | V_LATCH_INNER
_STATE_FAULT, _STATE_INNER, _STATE_OUTER = 4, 2, 3
MAX_GAP_MS = 1000            # a longer silence needs the next frame to confirm it
COUNTS_PER_MS = 10           # the decoders count at most one edge per 0.1 ms fast tick
SAMPLING_SLACK_MS = 2        # a frame's counts are read over its tick's first ~0.5 ms (PIC)
GYRO_MAX_X16 = 1023 * GYRO_SCALE


def implausible(f: "Frame") -> str | None:
    """Why the firmware cannot have sent `f` (a reason), or None. Per frame, no history."""
    if f.inputs & ~_INPUT_BITS & 0xFF:
        return "reserved inputs bits"
    if f.valves & ~signals.ALL_VALVES & 0xFF:
        return "reserved valves bits"
    if f.flags & ~_FLAG_BITS & 0xFF:
        return "reserved flags bits"
    if f.state not in STATE_NAMES or f.fault not in FAULT_NAMES:
        return "unknown state or fault code"
    if (f.state == _STATE_FAULT) != (f.fault != 0):
        return "fault code without the FAULT state"
    if bool(f.valves & V_FRONT) != (f.state == _STATE_INNER) or \
            bool(f.valves & V_BACK) != (f.state == _STATE_OUTER):
        return "muscle valves that do not match the state"
    if f.valves & _LATCHES and f.state not in (_STATE_INNER, _STATE_OUTER):
        return "a latch released outside walking"
    if f.gyro_x16 > GYRO_MAX_X16:
        return "gyro beyond the 10-bit ADC"
    if f.tick_ms % TELEMETRY_PERIOD_MS:
        return "tick_ms not a frame tick"
    return None


def discontinuity(prev: "Frame", f: "Frame") -> str | None:
    """Why `f` cannot follow `prev` in one run of the firmware (a reason), or None."""
    dt = f.tick_ms - prev.tick_ms
    if dt <= 0:
        return "time went back (a reset?)"
    if dt > MAX_GAP_MS:
        return "a gap longer than MAX_GAP_MS"
    if f.seq != (prev.seq + dt // TELEMETRY_PERIOD_MS) & 0xFF:
        return "seq out of step with tick_ms"
    if f.version != prev.version:
        return "another firmware version"
    for a, b in zip(prev.encoder_counts, f.encoder_counts):
        if abs(((b - a + 0x8000) & 0xFFFF) - 0x8000) > COUNTS_PER_MS * (dt + SAMPLING_SLACK_MS):
            return "an encoder faster than it can be counted"
    for a, b in zip(prev.encoder_errors, f.encoder_errors):
        if b < a or b - a > COUNTS_PER_MS * dt:
            return "an error counter went back or jumped"
    if (f.step_count - prev.step_count) & 0xFFFF > dt:
        return "more steps than control ticks"
    if dt <= 500:
        for a, b in zip(prev.valve_counts, f.valve_counts):
            if (b - a) & 0xFF > dt // 2 + 1:
                return "a valve switched on more often than it can"
    return None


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
    rejected_frames  frames with a good CRC and format that the firmware cannot have sent
                   (implausible, or a discontinuity no later frame confirmed): never yielded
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
    rejected_frames: int = 0
    rejected_by: dict[str, int] = field(default_factory=dict)   # reason -> frames

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {k: getattr(self, k) for k in
                                  ("bytes_in", "frames", "crc_failures", "bytes_skipped",
                                   "sequence_gaps", "frames_lost", "unsupported_frames",
                                   "rejected_frames")}
        out["rejected_by"] = dict(self.rejected_by)
        return out


@dataclass
class Decoder:
    """Streaming frame decoder: feed() it chunks of any size, it returns the frames completed.

    State between calls is only the unconsumed tail of the stream (less than one frame plus a
    sync byte, except while a candidate waits for its last bytes).
    """

    stats: DecoderStats = field(default_factory=DecoderStats)
    plausibility: bool = True     # False: the CRC alone decides (the bench's "before")
    _buf: bytearray = field(default_factory=bytearray, repr=False)
    _last_seq: int | None = field(default=None, repr=False)
    _last: Frame | None = field(default=None, repr=False)      # the last frame yielded
    _held_frames: list[Frame] = field(default_factory=list, repr=False)   # not yet judged

    @property
    def pending(self) -> int:
        """Bytes held back, waiting for more data to decide whether they start a frame."""
        return len(self._buf)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Frame]:
        self.stats.bytes_in += len(chunk)
        self._buf += chunk
        out: list[Frame] = []
        self._scan(out, final=False)
        return out

    def _scan(self, out: list[Frame], final: bool) -> None:
        """Find frames in the buffer. final: the stream has ended, so a candidate that
        cannot complete is abandoned by one byte (a frame of another length may be garbage
        hiding real frames behind it) and the search goes on to the end."""
        buf = self._buf
        n = len(buf)
        i = 0
        skipped = 0
        crc = binascii.crc_hqx
        while True:
            j = buf.find(SYNC, i)
            if j < 0:
                # keep a trailing 0xA5: it may be the first half of a sync split across chunks
                keep = 1 if n > i and buf[n - 1] == _SYNC0 and not final else 0
                skipped += n - keep - i
                i = n - keep
                break
            skipped += j - i
            i = j
            if n - i < 3:
                if final:
                    skipped += n - i
                    i = n
                break
            length = buf[i + 2]
            if length != PAYLOAD_LEN:
                # another length: a frame of another format if its CRC says so (skipped
                # whole), else garbage (one byte)
                end = i + 5 + length
                if end > n and not final:
                    break
                if end <= n and crc(buf[i + 2:end - 2], 0xFFFF) == buf[end - 2] | (buf[end - 1] << 8):
                    self.stats.unsupported_frames += 1
                    skipped += end - i
                    i = end
                    continue
                i += 1
                skipped += 1
                continue
            if n - i < FRAME_LEN:
                if final:                     # a cut frame: the stream ended inside it
                    i += 1
                    skipped += 1
                    continue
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
            self._admit(_parse(buf, i), out)
            i = end
        del buf[:i]
        self.stats.bytes_skipped += skipped

    def _reject(self, frame: Frame, reason: str) -> None:
        self.stats.rejected_frames += 1
        self.stats.bytes_skipped += FRAME_LEN
        self.stats.rejected_by[reason] = self.stats.rejected_by.get(reason, 0) + 1

    def _yield(self, frame: Frame, out: list[Frame]) -> None:
        self._count_sequence(frame.seq)
        self.stats.frames += 1
        self._last = frame
        out.append(frame)

    def _joins(self, frame: Frame) -> bool:
        return self._last is None or discontinuity(self._last, frame) is None

    def _admit(self, frame: Frame, out: list[Frame]) -> None:
        """Judge the frames held back against their neighbours now that `frame` is here
        (module docstring). One held frame C: yielded if `frame` follows it (or it is the
        first frame); if C and `frame` both follow the last frame yielded but not each
        other, one of them is a lucky copy, and the frame after decides (two held); if only
        C follows the last frame, C is yielded and `frame` waits to be judged; if C does not
        follow the last frame and `frame` does not confirm its break, C is rejected."""
        if not self.plausibility:
            self._yield(frame, out)
            return
        why = implausible(frame)
        if why is not None:
            self._reject(frame, why)
            return
        held = self._held_frames
        if not held:
            held.append(frame)
            return
        if len(held) == 2:
            c, d = held
            held.clear()
            if discontinuity(c, frame) is None or discontinuity(d, frame) is not None:
                self._yield(c, out)            # `frame` follows C (or neither): D was the copy
                self._reject(d, "outlier: " + str(discontinuity(c, d)))
            else:
                self._reject(c, "outlier: " + str(discontinuity(d, frame) or discontinuity(c, frame)))
                self._yield(d, out)
            held.append(frame)
            return
        c = held[0]
        if discontinuity(c, frame) is None or self._last is None:
            held[:] = [frame]
            self._yield(c, out)
        elif self._joins(c):
            if self._joins(frame):
                held.append(frame)             # C or `frame`: the next frame decides
            else:
                held[:] = [frame]
                self._yield(c, out)
        else:
            held[:] = [frame]
            self._reject(c, "unconfirmed break: " + str(discontinuity(self._last, c)))  # type: ignore[arg-type]

    def finish(self) -> list[Frame]:
        """End of stream: the buffer is searched to its end (a candidate that cannot
        complete is abandoned by one byte; a cut last frame is skipped); a frame held
        back is yielded if it follows the last one (it has no next to confirm more; of two
        that both follow, the first). Returns the frames yielded."""
        out: list[Frame] = []
        self._scan(out, final=True)
        held = list(self._held_frames)
        self._held_frames.clear()
        if held:
            c = held[0]
            if self._joins(c):
                self._yield(c, out)
            else:
                self._reject(c, "unconfirmed break at the end: "
                             + str(discontinuity(self._last, c)))  # type: ignore[arg-type]
            for d in held[1:]:
                self._reject(d, "outlier: " + str(discontinuity(c, d)))
        return out

    def _count_sequence(self, seq: int) -> None:
        last = self._last_seq
        if last is not None and seq != (last + 1) & 0xFF:
            self.stats.sequence_gaps += 1
            self.stats.frames_lost += (seq - last - 1) & 0xFF
        self._last_seq = seq


def decode_all(data: bytes | bytearray | Iterable[bytes], *,
               plausibility: bool = True) -> tuple[list[Frame], DecoderStats]:
    """Decode a whole recording (bytes, or an iterable of chunks); returns frames and stats.
    plausibility=False: the CRC alone decides (the framing layer, for its tests and bench)."""
    decoder = Decoder(plausibility=plausibility)
    frames: list[Frame] = []
    chunks: Iterable[bytes] = [bytes(data)] if isinstance(data, (bytes, bytearray)) else data
    for chunk in chunks:
        frames.extend(decoder.feed(chunk))
    frames.extend(decoder.finish())
    return frames, decoder.stats
