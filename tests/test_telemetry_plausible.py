"""A damaged frame that passes the CRC (1 in 65536) is rejected and counted, never used
(docs/telemetry.md "Plausibility"): replay's figures are the same with and without one."""
from __future__ import annotations

import random
import struct

import pytest

from maxloop.host.replay import summarize, traces_from_frames
from maxloop.host.telemetry import (FRAME_LEN, Decoder, crc16_ccitt_false, decode_all, encode,
                            implausible, make_frame)
from maxloop.host.telemetry_gas import replay_section


@pytest.fixture(scope="module")
def walk_stream() -> bytes:
    """The real firmware's telemetry of a 30 s closed-loop walk (1500 frames)."""
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.plant.params import load_params

    return Cosim(load_params(), load_loop_config(), seed=0).run(max_time_s=30.0).uart


def frames_of(stream: bytes) -> list[bytes]:
    return [stream[k:k + FRAME_LEN] for k in range(0, len(stream) - FRAME_LEN + 1, FRAME_LEN)]


def lucky(frame: bytes, changes: dict[int, int]) -> bytes:
    """`frame` with bytes changed and the CRC made to match: a damaged frame the CRC passes."""
    bad = bytearray(frame)
    for pos, value in changes.items():
        bad[pos] = value
    bad[FRAME_LEN - 2:] = struct.pack("<H", crc16_ccitt_false(bytes(bad[2:FRAME_LEN - 2])))
    assert bytes(bad) != frame
    return bytes(bad)


def figures(stream: bytes, plausibility: bool = True) -> dict:
    """replay's summary and CO2 estimate, without the decoder's own byte statistics."""
    frames, stats = decode_all(stream, plausibility=plausibility)
    traces = traces_from_frames(frames)
    out = summarize(traces, stats)
    out["co2_estimate"] = replay_section(traces)
    out["decoder"] = {k: v for k, v in out["decoder"].items()
                      if k not in ("bytes_in", "bytes_skipped", "rejected_frames", "rejected_by")}
    return out


def test_the_walk_stream_is_all_plausible(walk_stream):
    frames, stats = decode_all(walk_stream)
    assert (stats.rejected_frames, stats.bytes_skipped, stats.crc_failures) == (0, 0, 0)
    assert frames == decode_all(walk_stream, plausibility=False)[0]
    assert len(frames) == 1500 - 1 or len(frames) == 1500   # the last may be on the wire


# the damage: (frame byte, new value) pairs; each makes a frame no firmware sends
LUCKY = {
    "tick_ms high byte (the issue's 99.996 % loss)": {9: 0x5C},
    "tick_ms low byte": {6: 0x11},
    "valve switch-on counters": {30: 0x80, 31: 0x77},
    "state and valves": {21: 0x0F},
    "a fault code": {23: 0x09},
    "encoder jump": {11: 0x40},
    "step count": {25: 0x30},
    "reserved flags": {34: 0x80},
    "sequence": {5: 0x33},
}


@pytest.mark.parametrize("kind", sorted(LUCKY))
def test_replay_figures_are_equal_with_and_without_a_lucky_frame(walk_stream, kind):
    frames = frames_of(walk_stream)
    k = 700
    bad = lucky(frames[k], LUCKY[kind])
    injected = b"".join(frames[:k + 1]) + bad + b"".join(frames[k + 1:])
    assert figures(injected) == figures(walk_stream)
    stats = decode_all(injected)[1]
    assert stats.rejected_frames == 1 and stats.crc_failures == 0
    assert stats.bytes_skipped == FRAME_LEN                  # counted, whole
    # the CRC alone takes it, and the figures are wrong (so the test above can fail)
    assert figures(injected, plausibility=False) != figures(walk_stream, plausibility=False)


def test_the_issues_lucky_frame_ruins_a_crc_only_replay(walk_stream):
    """The issue's case, CRC only: one frame with a damaged tick makes replay report almost
    all frames lost; with the checks nothing changes."""
    frames = frames_of(walk_stream)
    bad = lucky(frames[700], {9: 0x5C})
    injected = b"".join(frames[:701]) + bad + b"".join(frames[701:])
    crc_only = figures(injected, plausibility=False)
    assert crc_only["frame_loss_fraction"] > 0.99
    assert figures(injected)["frame_loss_fraction"] == 0.0


def test_random_lucky_frames_are_rejected_but_for_the_measured_few(walk_stream):
    """300 damaged frames (2-6 random bytes changed, CRC made to match) inserted one at a time
    after a random frame: each is rejected, or yielded only when its damage is one a real
    frame can show (a gyro mean, an error counter or a flag within range: the residual that
    docs/telemetry.md measures), and no intact frame is ever lost."""
    frames = frames_of(walk_stream)
    rng = random.Random(3)
    yielded = 0
    for _ in range(300):
        k = rng.randrange(3, len(frames) - 4)
        changes = {pos: rng.randrange(256) for pos in rng.sample(range(3, FRAME_LEN - 2),
                                                                   rng.randint(2, 6))}
        try:
            bad = lucky(frames[k], changes)
        except AssertionError:
            continue
        window = frames[k - 3:k + 1] + [bad] + frames[k + 1:k + 4]
        got, stats = decode_all(b"".join(window))
        got_bytes = [encode(f) for f in got]
        intact = frames[k - 3:k + 1] + frames[k + 1:k + 4]
        assert [b for b in got_bytes if b != bad] == intact         # no intact frame lost
        if bad in got_bytes:
            yielded += 1
            f = got[got_bytes.index(bad)]
            assert implausible(f) is None
        else:   # rejected, or (a damaged format byte) skipped as another format
            assert stats.rejected_frames + stats.unsupported_frames == 1
    assert yielded <= 6, yielded   # measured: 0 of these 300; 1.0 % of 10^5 (docs/telemetry.md)


def test_a_reset_is_a_break_the_next_frame_confirms():
    """Time going back is a firmware reset when the frame after it agrees: both yielded."""
    before = [make_frame(seq=k, tick_ms=20 * (k + 1)) for k in range(5)]
    after = [make_frame(seq=k, tick_ms=20 * (k + 1)) for k in range(3)]
    got, stats = decode_all(b"".join(map(encode, before + after)))
    assert got == before + after and stats.rejected_frames == 0


def test_a_long_outage_is_confirmed_and_a_lone_late_frame_is_not():
    run = [make_frame(seq=k & 0xFF, tick_ms=20 * (k + 1)) for k in range(400)]
    outage = run[:10] + run[300:]                        # 5.8 s lost: a gap, confirmed
    got, stats = decode_all(b"".join(map(encode, outage)))
    assert got == outage and stats.rejected_frames == 0 and stats.frames_lost == 290 % 256   # seq counts mod 256
    lone = run[:10] + [run[300]] + run[10:20]            # one frame from the future
    got, stats = decode_all(b"".join(map(encode, lone)))
    assert got == run[:20] and stats.rejected_frames == 1
    assert list(stats.rejected_by) == ["unconfirmed break: a gap longer than MAX_GAP_MS"]


def test_the_last_frame_waits_for_finish_and_a_break_at_the_end_is_rejected():
    run = [make_frame(seq=k, tick_ms=20 * (k + 1)) for k in range(5)]
    d = Decoder()
    assert d.feed(b"".join(map(encode, run))) == run[:-1]
    assert d.finish() == run[-1:]
    d = Decoder()
    reset = make_frame(seq=0, tick_ms=20)
    assert d.feed(b"".join(map(encode, run + [reset]))) == run
    assert d.finish() == [] and d.stats.rejected_frames == 1


@pytest.mark.parametrize("field,value,reason", [
    ("inputs", 0x08, "reserved inputs bits"),
    ("valves", 0x11, "reserved valves bits"),
    ("flags", 0x40, "reserved flags bits"),
    ("state", 5, "unknown state or fault code"),
    ("fault", 4, "unknown state or fault code"),
    ("fault", 1, "fault code without the FAULT state"),
    ("valves", 0x01, "muscle valves that do not match the state"),
    ("valves", 0x04, "a latch released outside walking"),
    ("gyro_x16", 1023 * 16 + 1, "gyro beyond the 10-bit ADC"),
    ("tick_ms", 30, "tick_ms not a frame tick"),
])
def test_each_documented_rule_rejects_its_frame(field, value, reason):
    good = [make_frame(seq=k, tick_ms=20 * (k + 1)) for k in range(6)]
    bad = make_frame(**{"seq": 3, "tick_ms": 80, field: value})
    assert implausible(bad) == reason
    stream = b"".join(map(encode, good[:3] + [bad] + good[3:]))
    got, stats = decode_all(stream)
    assert got == good and stats.rejected_by == {reason: 1}


def test_maxloop_log_never_writes_a_lucky_frame_as_a_row(walk_stream, tmp_path):
    """The recorder decodes as replay does: the lucky frame is counted in log.json's
    statistics and is no row of telemetry.csv; the raw file keeps every byte."""
    from maxloop.host.recorder import CSV_NAME, Recorder
    from maxloop.host.units import load_units

    frames = frames_of(walk_stream)
    bad = lucky(frames[100], {9: 0x5C})
    injected = b"".join(frames[:101]) + bad + b"".join(frames[101:200])
    r = Recorder(tmp_path / "log", "test", 57600, load_units(None))
    for k in range(0, len(injected), 500):
        r.add(injected[k:k + 500])
    meta = r.close("test")
    rows = (tmp_path / "log" / CSV_NAME).read_text().splitlines()[1:]
    assert len(rows) == 200 and meta["stats"]["rejected_frames"] == 1
    assert [int(x.split(",")[2]) for x in rows] == [f.tick_ms for f in decode_all(b"".join(frames[:200]))[0]]
    assert (tmp_path / "log" / "telemetry.bin").read_bytes() == injected
