"""The telemetry codec: byte layout, CRC, streaming, resynchronisation, statistics.

These are the framing layer's tests (sync, LEN, CRC, format): their frames carry random
field values no firmware sends, so they decode with the CRC alone (plausibility=False); the
plausibility checks have their own tests (tests/test_telemetry_plausible.py)."""
from __future__ import annotations

import functools
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from maxloop.host import telemetry as tm
from maxloop.host.telemetry import Frame, encode, make_frame

Decoder = functools.partial(tm.Decoder, plausibility=False)
decode_all = functools.partial(tm.decode_all, plausibility=False)


def _frames(n: int, seed: int = 1, seq0: int = 0) -> list[Frame]:
    rng = random.Random(seed)
    return [
        make_frame(
            seq=(seq0 + k) & 0xFF,
            tick_ms=20 * k + 7,
            encoder_counts=tuple(rng.randint(-32768, 32767) for _ in range(4)),
            gyro_x16=rng.randint(0, 1023 * 16),
            inputs=rng.randint(0, 0x37), valves=rng.randint(0, 15),
            state=rng.randint(0, 9), fault=rng.randint(0, 5), step_count=rng.randint(0, 65535),
            encoder_errors=tuple(rng.randint(0, 255) for _ in range(4)),
            valve_counts=tuple(rng.randint(0, 255) for _ in range(4)),
            flags=rng.randint(0, 7),
        )
        for k in range(n)
    ]


def test_crc_check_value_is_the_documented_one():
    assert tm.crc16_ccitt_false(b"123456789") == 0x29B1


def test_encoder_puts_every_field_at_its_documented_offset():
    f = make_frame(version=0x12, seq=0xC3, tick_ms=0x11223344,
                   encoder_counts=(0x0102, -2, 0x7FFF, -32768), gyro_x16=0xABCD,
                   inputs=0x33, valves=0x0F, state=7, fault=3, step_count=0x0506,
                   encoder_errors=(1, 2, 3, 255), valve_counts=(9, 8, 7, 6), flags=0x05)
    b = encode(f)
    assert len(b) == 37
    assert b[0:3] == bytes([0xA5, 0x5A, 32])
    assert b[3] == 1 and b[4] == 0x12 and b[5] == 0xC3
    assert b[6:10] == bytes([0x44, 0x33, 0x22, 0x11])
    assert b[10:18] == bytes([0x02, 0x01, 0xFE, 0xFF, 0xFF, 0x7F, 0x00, 0x80])
    assert b[18:20] == bytes([0xCD, 0xAB])
    assert list(b[20:24]) == [0x33, 0x0F, 7, 3]
    assert b[24:26] == bytes([0x06, 0x05])
    assert list(b[26:30]) == [1, 2, 3, 255]
    assert list(b[30:34]) == [9, 8, 7, 6]
    assert b[34] == 0x05
    crc = tm.crc16_ccitt_false(b[2:35])
    assert b[35] == crc & 0xFF and b[36] == crc >> 8


def test_round_trip_of_extreme_values():
    frames = _frames(200, seed=3)
    got, stats = decode_all(b"".join(map(encode, frames)))
    assert got == frames
    assert stats.frames == 200 and stats.crc_failures == 0 and stats.bytes_skipped == 0
    assert stats.sequence_gaps == 0 and stats.frames_lost == 0


def test_one_byte_at_a_time_gives_the_same_frames():
    frames = _frames(20)
    d = Decoder()
    got = [f for byte in b"".join(map(encode, frames)) for f in d.feed(bytes([byte]))]
    assert got == frames and d.pending == 0


@pytest.mark.parametrize("byte", range(37))
def test_every_single_bit_flip_is_rejected_and_the_next_frame_found(byte):
    before, victim, after = _frames(3, seed=byte)
    for bit in range(8):
        bad = bytearray(encode(victim))
        bad[byte] ^= 1 << bit
        got, stats = decode_all(encode(before) + bytes(bad) + encode(after))
        assert got == [before, after]
        assert stats.bytes_skipped == 37
        assert stats.sequence_gaps == 1 and stats.frames_lost == 1


def test_sync_pattern_inside_a_payload_does_not_mislead_after_garbage():
    # encoder counts 0x5AA5, 0x0020 put "A5 5A 20 00" inside the payload
    f = make_frame(seq=1, encoder_counts=(0x5AA5, 0x20, 0x5AA5, 0x20))
    g = make_frame(seq=2)
    raw = encode(f)
    assert tm.SYNC + bytes([32]) in raw[3:]
    got, stats = decode_all(b"\xa5\x5a\x20\x01" + raw + encode(g))
    assert got == [f, g]
    assert stats.bytes_skipped == 4


def test_sequence_wrap_is_not_a_gap_and_a_lost_frame_is():
    frames = _frames(300, seq0=250)
    got, stats = decode_all(b"".join(map(encode, frames)))
    assert got == frames and stats.sequence_gaps == 0
    kept = frames[:10] + frames[13:]
    _, stats = decode_all(b"".join(map(encode, kept)))
    assert stats.sequence_gaps == 1 and stats.frames_lost == 3


def test_a_split_sync_across_chunks_is_kept():
    f = make_frame(seq=9)
    raw = b"\x00\x11" + encode(f)
    d = Decoder()
    assert d.feed(raw[:3]) == []          # ends in 0xA5
    assert d.pending == 1
    assert d.feed(raw[3:]) == [f]


def test_frame_properties():
    f = make_frame(version=0x21, tick_ms=1500, gyro_x16=8200, inputs=0x07)
    assert f.version_str == "2.1" and f.time_s == 1.5 and f.gyro_adc == 512.5
    assert f.outer and f.inner and f.start


# ---- property: injected damage --------------------------------------------------------

_damage = st.lists(
    st.one_of(
        st.tuples(st.just("flip"), st.integers(0, 10**6), st.integers(0, 7)),
        st.tuples(st.just("drop"), st.integers(0, 10**6), st.integers(1, 40)),
        st.tuples(st.just("garbage"), st.integers(0, 10**6), st.binary(min_size=1, max_size=80)),
    ),
    max_size=8,
)


def _apply(stream: bytes, ops) -> tuple[bytes, list[int]]:
    """Damage `stream`; returns the bytes and, per byte, its original index (-1: garbage)."""
    data = list(stream)
    origin = list(range(len(stream)))
    for kind, pos, arg in ops:
        pos = pos % (len(data) + 1)
        if kind == "flip" and pos < len(data):
            data[pos] ^= 1 << arg        # origin kept: _intact compares the byte values
        elif kind == "drop":
            del data[pos:pos + arg]
            del origin[pos:pos + arg]
        elif kind == "garbage":
            data[pos:pos] = list(arg)
            origin[pos:pos] = [-1] * len(arg)
    return bytes(data), origin


def _intact(stream: bytes, damaged: bytes, origin: list[int], n_frames: int) -> list[int]:
    """Indices of frames whose 37 bytes all survive, unchanged and contiguous."""
    where = {o: k for k, o in enumerate(origin) if o >= 0}
    out = []
    for f in range(n_frames):
        s = f * tm.FRAME_LEN
        k = where.get(s)
        if (k is not None
                and origin[k:k + tm.FRAME_LEN] == list(range(s, s + tm.FRAME_LEN))
                and damaged[k:k + tm.FRAME_LEN] == stream[s:s + tm.FRAME_LEN]):
            out.append(f)
    return out


@settings(max_examples=300, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(ops=_damage, cuts=st.lists(st.integers(0, 2000), max_size=12), seed=st.integers(0, 99))
def test_damaged_stream_yields_exactly_the_intact_frames(ops, cuts, seed):
    frames = _frames(30, seed=seed)
    stream = b"".join(map(encode, frames))
    damaged, origin = _apply(stream, ops)
    decoder = Decoder()
    got: list[Frame] = []
    edges = sorted({c % (len(damaged) + 1) for c in cuts} | {0, len(damaged)})
    for a, b in zip(edges, edges[1:]):
        got.extend(decoder.feed(damaged[a:b]))
    got.extend(decoder.finish())
    # no corrupt frame: what comes out is original frames, in order (garbage may happen to
    # rebuild a damaged frame byte for byte, which is then a correct frame)
    index = {f: k for k, f in enumerate(frames)}
    ks = [index.get(f, -1) for f in got]
    assert -1 not in ks and ks == sorted(set(ks))
    # resynchronised at the first intact frame after every damage: none of them is missed
    assert set(_intact(stream, damaged, origin, len(frames))) <= set(ks)
    s = decoder.stats
    assert s.bytes_in == len(damaged)
    assert s.bytes_skipped + tm.FRAME_LEN * s.frames == s.bytes_in


def test_the_documented_example_frame_decodes_to_its_table():
    # docs/telemetry.md, "Example frame"
    raw = bytes.fromhex("a5 5a 20 01 11 02 3c 00 00 00 05 00 fd ff 00 00 00 00 80 25"
                        "22 05 02 00 00 00 00 00 00 00 01 00 01 00 00 ba 28")
    (f,), stats = decode_all(raw)
    assert stats.crc_failures == 0
    assert (f.seq, f.tick_ms, f.encoder_counts, f.gyro_x16) == (2, 60, (5, -3, 0, 0), 9600)
    assert (f.inputs, f.valves, f.state, f.fault, f.step_count) == (0x22, 0x05, 2, 0, 0)
    assert f.valve_counts == (1, 0, 1, 0) and f.flags == 0 and f.version_str == "1.1"
    assert encode(f) == raw


def test_a_good_frame_of_another_format_is_skipped_whole():
    other = bytearray(encode(make_frame(format=2, seq=1)))
    good = make_frame(seq=2)
    got, stats = decode_all(bytes(other) + encode(good))
    assert got == [good]
    assert stats.unsupported_frames == 1 and stats.crc_failures == 0
    assert stats.bytes_skipped == 37


# ---- frames of another length; the end of a stream ----------------------------------------

def _foreign(length: int, fill: int = 0x33) -> bytes:
    """A valid frame of another length (a later format): sync, LEN, payload, its CRC."""
    body = bytes([length]) + bytes([2]) + bytes([fill]) * (length - 1)
    return tm.SYNC + body + tm.crc16_ccitt_false(body).to_bytes(2, "little")


@pytest.mark.parametrize("length", [1, 20, 31, 33, 40, 255])
def test_a_valid_frame_of_another_length_is_skipped_whole(length):
    """docs/telemetry.md "Finding frames": its CRC says it is a frame, so its payload is
    never searched for frames (its bytes could hold a sync pair)."""
    a, b = _frames(2)
    foreign = _foreign(length, fill=0xA5)
    got, stats = decode_all(encode(a) + foreign + encode(b))
    assert got == [a, b]
    assert stats.unsupported_frames == 1 and stats.bytes_skipped == len(foreign)
    assert stats.crc_failures == 0


def test_a_stream_may_end_in_a_cut_frame():
    """docs/telemetry.md: a recording stopped mid-frame ends in part of one; it is skipped,
    every whole frame before it is yielded (the last one by finish)."""
    frames = _frames(5)
    stream = b"".join(map(encode, frames))
    for cut in range(1, 37):
        got, stats = tm.decode_all(stream[:-cut], plausibility=False)
        assert got == frames[:-1] and stats.bytes_skipped == 37 - cut


def test_garbage_that_looks_like_a_long_frame_does_not_hide_the_last_frames():
    """A sync and a long LEN in garbage: the decoder waits for its bytes; at the end of the
    stream it gives up on it by one byte and finds the whole frames behind it."""
    frames = _frames(3)
    stream = b"\xa5\x5a\xf0\x00" + b"".join(map(encode, frames))
    d = Decoder()
    assert d.feed(stream) == []                       # 4 + 111 bytes < 5 + 240: waiting
    assert d.finish() == frames
    assert d.stats.bytes_skipped == 4 and d.stats.unsupported_frames == 0
