"""The firmware library's own frames, decoded on the host, against the signals that made them.

The firmware is driven directly (no plant) with encoder pin levels from known joint-angle
trajectories and ADC codes from a known body rate through the gyro model of the parameter
file (`[sensors_model.gyro]`, with its seeded noise). Decoding and unit conversion must give
back those angles to within one encoder count (half a count, read at the middle of the count)
and the rate to within one ADC step plus three
standard deviations of the set noise; no frame may be lost; and the same bytes must survive a
real pseudo-terminal.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import serial

from maxloop.host.link import PtyServer, UartPacer
from maxloop.host.telemetry import TELEMETRY_PERIOD_MS, Decoder, decode_all
from maxloop.host.units import load_units

firmware = pytest.importorskip("maxloop.firmware.firmware")

QUAD_AB = np.array([0b00, 0b01, 0b11, 0b10], dtype=np.uint8)   # count mod 4 -> (B << 1) | A
RUN_MS = 3000
STEP_HZ = 1.2


def _angles(t_s: np.ndarray) -> np.ndarray:
    """Joint angles (hip, inner knee, outer knee) like a walking gait, rad."""
    w = 2 * math.pi * STEP_HZ / 2          # one stride = two steps
    return np.stack([
        0.6 * np.sin(w * t_s),
        0.5 * (1 - np.cos(w * t_s)) ** 2,
        0.4 * (1 - np.cos(w * t_s + 1.0)) ** 2,
    ])


def _rate(t_s: np.ndarray) -> np.ndarray:
    """Body pitch rate, rad/s: smooth swings plus a sharp change at each 'heel strike'."""
    return 1.0 * np.sin(2 * math.pi * STEP_HZ * t_s) + 0.5 * np.sign(np.sin(2 * math.pi * STEP_HZ * t_s))


def _drive(units, seed: int = 7):
    fw = firmware.Firmware()
    fw.reset()
    fast_per_ms = fw.fast_tick_hz // fw.control_tick_hz
    cpr = units.encoders[0].counts_per_rev
    t_fast = np.arange(1, RUN_MS * fast_per_ms + 1) / fw.fast_tick_hz
    x = _angles(t_fast) * cpr / (2 * math.pi)
    counts = np.floor(x).astype(np.int64)                  # (3, n): the ideal encoders
    joint_of = (0, 1, 2, 2)                                 # 2-D model: both outer knees alike
    # the code wheels read 00 at the reset pose (as in sim/plant/sensors/encoder.py): the firmware
    # resets with pins 00 and counts from 0
    reset_counts = np.floor(_angles(np.zeros(1)) * cpr / (2 * math.pi)).astype(np.int64)
    pins = np.zeros(t_fast.size, dtype=np.uint8)
    for enc, j in enumerate(joint_of):
        pins |= QUAD_AB[(counts[j] - reset_counts[j]) & 3] << (2 * enc)
    g = units.gyro
    gp_noise = _gyro_noise_v()
    rng = np.random.default_rng(seed)
    t_ms = np.arange(1, RUN_MS + 1) / 1000.0
    rate = _rate(t_ms)
    volts = g.null_v + g.sensitivity_v_per_rad_s * rate + rng.standard_normal(RUN_MS) * gp_noise
    codes = np.clip(np.floor(volts / g.volts_per_code), 0, (1 << g.adc_bits) - 1).astype(int)
    raw = bytearray()
    for k in range(RUN_MS):
        fw.run_pins(pins[k * fast_per_ms:(k + 1) * fast_per_ms], gyro_adc=int(codes[k]))
        raw += fw.read_uart()
    fw.run(20 * fast_per_ms)                                # let the last frame leave the wire
    raw += fw.read_uart()
    avg = fw.params.gyro_avg_samples
    fw.close()
    return bytes(raw), reset_counts[:, 0], t_fast, rate, avg


def _gyro_noise_v() -> float:
    import tomllib

    from maxloop.host.units import DEFAULT_PARAMS_PATH
    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text())["sensors_model"]["gyro"]["noise_v_rms"]


@pytest.fixture(scope="module")
def driven():
    units = load_units()
    return units, *_drive(units)


def test_no_frame_lost_and_frames_every_20_ms(driven):
    units, raw, *_ = driven
    frames, stats = decode_all(raw)
    assert stats.crc_failures == 0 and stats.bytes_skipped == 0
    assert stats.sequence_gaps == 0 and stats.frames_lost == 0
    ticks = [f.tick_ms for f in frames]
    assert ticks == list(range(TELEMETRY_PERIOD_MS, RUN_MS + 1, TELEMETRY_PERIOD_MS))


def test_decoded_angles_equal_the_true_angles_within_one_count(driven):
    units, raw, _, _, _, _ = driven
    frames, _ = decode_all(raw)
    # firmware counts are zero at reset, in the pose _angles(0)
    u = units.zeroed_at(_angles(np.zeros(1))[(0, 1, 2, 2), 0])
    worst = 0.0
    for f in frames:
        true = _angles(np.array([f.tick_ms / 1000.0]))[:, 0]
        got = u.angles_rad(f.encoder_counts)
        for enc, j in enumerate((0, 1, 2, 2)):
            err_counts = (true[j] - float(got[enc])) / u.encoders[enc].rad_per_count
            worst = max(worst, abs(err_counts))
            # the true angle lies in the count's step, read at its middle: within half a count
            assert abs(err_counts) <= 0.5 + 1e-9, (f.tick_ms, enc, err_counts)
        assert f.encoder_errors == (0, 0, 0, 0)
    assert worst > 0.4                         # the comparison is at count resolution


def test_decoded_body_rate_within_quantisation_plus_three_sigma(driven):
    units, raw, _, _, rate, avg = driven
    frames, _ = decode_all(raw)
    g = units.gyro
    sigma_rad_s = _gyro_noise_v() / g.sensitivity_v_per_rad_s
    tol = g.rad_s_per_code + 3 * sigma_rad_s
    errs = []
    for f in frames:
        # the frame carries the mean over the control ticks tick-avg+1 .. tick (docs/telemetry.md)
        window = rate[f.tick_ms - avg:f.tick_ms]
        errs.append(float(g.rate_rad_s(f.gyro_x16)) - float(window.mean()))
    errs = np.abs(errs)
    assert errs.max() <= tol, (errs.max(), tol)
    # and the error is noise, not a bias: the mean error is far below one ADC step
    assert abs(np.mean(errs)) < g.rad_s_per_code


def test_pty_round_trip_of_the_firmware_stream(driven):
    _, raw, *_ = driven
    with PtyServer() as pty:
        port = serial.Serial(pty.path, 57600, timeout=0.2)
        got = bytearray()

        def read() -> None:
            deadline = time.monotonic() + 15
            while len(got) < len(raw) and time.monotonic() < deadline:
                got.extend(port.read(4096))

        reader = threading.Thread(target=read)
        reader.start()
        pacer = UartPacer(pty, realtime=False)
        for k in range(0, len(raw), 370):
            pacer.send(raw[k:k + 370], t_s=k / 37 * 0.02)
        reader.join(20)
        port.close()
    assert bytes(got) == raw
    d = Decoder()
    assert d.feed(bytes(got)) + d.finish() == decode_all(raw)[0]
