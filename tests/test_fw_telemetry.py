"""Telemetry frames, decoded by tests/fw_support.decode_frames (written from
docs/telemetry.md alone), carry exactly the inputs and outputs that produced them, at 50 Hz."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from fw_support import (
    FRAME_BYTES,
    crc16_ccitt_false,
    decode_frames,
    quadrature_pins,
)
from maxloop.firmware.firmware import FLAG_UART_OVERFLOW, Firmware

DOC = Path(__file__).resolve().parents[1] / "docs" / "telemetry.md"
BAUD = 57_600


def test_crc_is_ccitt_false_and_matches_the_firmware(fw):
    assert crc16_ccitt_false(b"123456789") == 0x29B1  # the documented check value
    p = fw.params
    block = b"".join(getattr(p, s.name).to_bytes(s.size_bytes, "little")
                     for s in fw.param_specs)           # struct order, little-endian
    assert fw.params_checksum(p) == crc16_ccitt_false(block)


def test_frames_come_every_20_control_ticks_with_consecutive_sequence_numbers(fw):
    fw.run(10 * 3000)  # 3 s
    frames, skipped = decode_frames(fw.read_uart())
    assert skipped == 0
    assert [f.tick_ms for f in frames] == [20 * (k + 1) for k in range(len(frames))]
    assert len(frames) == 149  # the 150th (tick 3000) is still on the wire
    assert [f.seq for f in frames] == [k & 0xFF for k in range(149)]
    assert {(f.format, f.version) for f in frames} == {(1, 0x11)}   # format 1, firmware 1.1


def test_a_frame_is_on_the_wire_for_6_4_ms_of_its_20_ms(fw):
    airtime_ticks = FRAME_BYTES * 10 * fw.fast_tick_hz / BAUD  # 64.2 fast ticks = 6.42 ms
    assert airtime_ticks < 0.35 * 20 * 10
    fw.run(10 * 20)  # frame sampled in fast tick 200, its first bit starts in that tick
    # the last stop bit ends ceil(64.2) fast ticks later counting that one: 6.4 ms
    fw.run(int(airtime_ticks) - 1)
    assert len(fw.read_uart()) == FRAME_BYTES - 1
    fw.run(1)
    assert len(fw.read_uart()) == 1
    assert fw.outputs().uart_queued == 0


def test_frames_carry_the_outputs_of_their_sampling_tick():
    """Walk through launch, steps, encoder motion, gyro changes and a fault; at every 20th
    control tick record the library's outputs, then compare with the decoded frames."""
    fw = Firmware()
    # strikes 150-200 ms apart with a random hip: the plausibility rules off (their own
    # tests are test_fw_strikes.py), so the script walks both stances
    fw.set_params(min_stance_ms=50, strike_hip_counts=0)
    rng = np.random.default_rng(11)
    expected = {}
    counts = np.zeros(4, dtype=np.int64)
    script = (
        [dict(inner=True, start=True)] * 30 + [dict(start=False)] * 100
        + [dict(outer=True)] * 150 + [dict(inner=False)] * 200 + [dict(inner=True)] * 150
        + [dict(outer=False)] * 2500
    )
    for tick, inputs in enumerate(script, start=1):
        fw.set_inputs(gyro_adc=int(rng.integers(0, 1024)), **inputs)
        # one edge at most per fast tick, on some control ticks only
        ticks = counts + rng.integers(-1, 2, size=(10, 4)).cumsum(axis=0) * (rng.random() < 0.3)
        fw.run_pins(quadrature_pins(ticks))
        counts = ticks[-1]
        if tick % 20 == 0:
            expected[tick] = fw.outputs()
    frames, skipped = decode_frames(fw.read_uart())
    assert skipped == 0 and len(frames) >= len(expected) - 1
    states = set()
    for f in frames:
        o = expected[f.tick_ms]
        assert f.encoder_counts == o.encoder_counts
        assert (f.inputs, f.valves, f.state, f.fault, f.flags) == (
            o.inputs, o.valves, int(o.state), int(o.fault), o.flags)
        assert f.step_count == o.step_count
        assert f.encoder_errors == o.encoder_errors
        assert f.valve_switch_ons == o.valve_switch_ons
        states.add((f.state, f.fault))
    assert states >= {(2, 0), (3, 0), (4, 1)}  # walked both stances, then fell
    assert any(f.encoder_counts != (0, 0, 0, 0) for f in frames)


def _frames_for_codes(fw, codes):
    for code in codes:
        fw.set_inputs(gyro_adc=int(code))
        fw.run(10)
    fw.run(100)
    return decode_frames(fw.read_uart())[0]


@pytest.mark.parametrize("n", [1, 4, 16])
def test_gyro_field_is_16_times_the_mean_of_the_last_n_adc_codes(fw, n):
    fw.set_params(gyro_avg_samples=n)
    fw.reset()  # start from the stored block: n in force from the first period
    codes = np.random.default_rng(n).integers(0, 1024, size=200)
    frames = _frames_for_codes(fw, codes)
    assert len(frames) == 10
    for f in frames:
        window = codes[f.tick_ms - n : f.tick_ms]  # ticks tick_ms-n+1 .. tick_ms
        assert f.gyro_x16 == int(window.sum()) * 16 // n


def test_a_live_gyro_averaging_change_applies_from_the_next_period(fw):
    codes = np.random.default_rng(9).integers(0, 1024, size=200)
    for code in codes[:30]:                 # mid-way through the second period
        fw.set_inputs(gyro_adc=int(code))
        fw.run(10)
    fw.set_params(gyro_avg_samples=2)
    frames = _frames_for_codes(fw, codes[30:])
    by_tick = {f.tick_ms: f.gyro_x16 for f in frames}
    assert by_tick[40] == int(codes[24:40].sum())          # still 16 samples (x16/16)
    assert by_tick[60] == int(codes[58:60].sum()) * 8      # 2 samples from then on


def test_a_full_queue_drops_whole_frames_and_raises_the_flag(fw):
    fw.hold_uart(True)          # like a deasserted CTS: nothing leaves the queue
    fw.run(10 * 100)            # 5 frames due, room for one (64-byte queue, 37-byte frame)
    assert fw.outputs().uart_queued == FRAME_BYTES
    assert fw.flags & FLAG_UART_OVERFLOW
    fw.hold_uart(False)
    fw.run(10 * 100)
    frames, skipped = decode_frames(fw.read_uart())
    assert skipped == 0                       # never a partial frame on the wire
    assert [f.seq for f in frames][:2] == [0, 5]   # frames 1-4 dropped, gap visible
    assert all(f.flags & FLAG_UART_OVERFLOW for f in frames[1:])


def test_the_example_frame_in_the_document_is_what_the_firmware_sends(fw):
    """Replay the scenario described under "Example frame" in docs/telemetry.md."""
    text = DOC.read_text()
    block = text.split("## Example frame", 1)[1].split("```", 2)[1]
    documented = bytes.fromhex(" ".join(re.findall(r"\b[0-9a-f]{2}\b", block)))
    assert len(documented) == FRAME_BYTES
    fw.set_inputs(inner=True, start=True, gyro_adc=600)
    fw.run(10 * 30)
    fw.set_inputs(start=False)
    hip = np.arange(1, 6)                 # 5 counts forward
    knee = -np.arange(1, 4)               # then the inner knee 3 back
    counts = np.zeros((8, 4), dtype=np.int64)
    counts[:5, 0] = hip
    counts[5:, 0] = 5
    counts[5:, 1] = knee
    fw.run_pins(quadrature_pins(counts))
    fw.run(10 * 40)
    stream = fw.read_uart()
    frames, skipped = decode_frames(stream)
    assert skipped == 0 and frames[2].seq == 2   # frames are back to back from byte 0
    assert stream[2 * FRAME_BYTES : 3 * FRAME_BYTES] == documented
