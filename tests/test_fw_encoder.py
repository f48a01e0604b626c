"""Quadrature decoding: exact for motion up to the rated speed, a missed edge is counted as an
error, never silently mis-counted. Rated speed: half an edge per fast tick (docs/firmware.md),
5000 counts/s = 15.7 rad/s at 2000 counts/rev."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fw_support import quadrature_pins

RATED_COUNTS_PER_TICK = 0.5


def _wrap16(c: np.ndarray) -> tuple[int, ...]:
    return tuple(int(x) for x in ((c + 32768) % 65536) - 32768)


def _profile(rng: np.random.Generator, ticks: int, vmax: float) -> np.ndarray:
    """Counts per tick (ticks, 4) of four independent random motions with |v| <= vmax
    counts/tick: a random walk of the velocity, reflected at the bound."""
    dv = rng.normal(0.0, vmax / 50, size=(ticks, 4))
    v = np.cumsum(dv, axis=0)
    v = vmax * (2 / math.pi) * np.arcsin(np.sin(v * math.pi / (2 * vmax)))  # triangle fold
    angle = np.cumsum(v, axis=0) + rng.uniform(0, 1, size=4)
    return np.floor(angle).astype(np.int64) - np.floor(angle[0]).astype(np.int64)


@pytest.mark.parametrize("seed", range(5))
def test_random_motion_up_to_rated_speed_is_decoded_exactly(fw, seed):
    rng = np.random.default_rng(seed)
    counts = _profile(rng, 30_000, RATED_COUNTS_PER_TICK)
    assert np.abs(np.diff(counts, axis=0)).max() <= 1
    pins = quadrature_pins(counts)
    assert counts[0].tolist() == [0, 0, 0, 0]  # the reset position: pins 0
    # in physics-step sized batches, checking every batch
    for start in range(0, len(pins), 1000):
        fw.run_pins(pins[start : start + 1000])
        o = fw.outputs()
        assert o.encoder_counts == _wrap16(counts[start + 999] - counts[0])
        assert o.encoder_errors == (0, 0, 0, 0)


def test_ideal_signals_are_exact_up_to_one_edge_per_tick(fw):
    ticks = np.arange(20_000)
    counts = np.stack([np.floor(ticks * v) for v in (0.99, -0.99, 0.73, -0.5)], axis=1)
    fw.run_pins(quadrature_pins(counts.astype(np.int64)))
    o = fw.outputs()
    assert o.encoder_counts == _wrap16(counts[-1])
    assert o.encoder_errors == (0, 0, 0, 0)


@pytest.mark.parametrize("v", [1.3, -1.7])
def test_overspeed_raises_the_error_counter_by_the_missed_edges(fw, v):
    """Between one and two edges per tick, a jump of two edges changes both channels: the
    firmware leaves the count and counts an error, so the count falls short by exactly two
    edges per error."""
    ticks = np.arange(200)
    c = np.floor(ticks * v).astype(np.int64)
    counts = np.stack([c, np.zeros_like(c), c, np.zeros_like(c)], axis=1)
    fw.run_pins(quadrature_pins(counts))
    o = fw.outputs()
    jumps_of_two = int(np.sum(np.abs(np.diff(c)) == 2))
    assert jumps_of_two > 0
    assert o.encoder_errors == (jumps_of_two, 0, jumps_of_two, 0)
    assert abs(int(c[-1]) - o.encoder_counts[0]) == 2 * jumps_of_two
    assert o.encoder_counts[1] == 0 and o.encoder_counts[3] == 0


def test_error_counter_saturates_at_255(fw):
    pins = np.tile(np.array([0x00, 0xFF], dtype=np.uint8), 200)  # every tick: all A and B flip
    fw.run_pins(pins)
    o = fw.outputs()
    assert o.encoder_errors == (255, 255, 255, 255)
    assert o.encoder_counts == (0, 0, 0, 0)


@pytest.mark.parametrize("i", range(4))
def test_each_encoder_counts_on_its_own_pins_in_its_own_sense(fw, i):
    fwd = np.zeros((9, 4), dtype=np.int64)
    fwd[:, i] = np.arange(9)                        # 8 edges forward: A leads B
    fw.run_pins(quadrature_pins(fwd))
    expected = [0, 0, 0, 0]
    expected[i] = 8
    assert fw.outputs().encoder_counts == tuple(expected)
    back = np.zeros((12, 4), dtype=np.int64)
    back[:, i] = 8 - np.arange(12)                  # then 11 back
    fw.run_pins(quadrature_pins(back))
    expected[i] = -3
    assert fw.outputs().encoder_counts == tuple(expected)


def test_counts_wrap_as_signed_16_bit(fw):
    c = np.arange(40_001, dtype=np.int64)
    counts = np.stack([c, -c, np.zeros_like(c), np.zeros_like(c)], axis=1)
    fw.run_pins(quadrature_pins(counts))
    assert fw.outputs().encoder_counts == (40_000 - 65_536, 65_536 - 40_000, 0, 0)


def test_the_pins_at_reset_are_the_zero_position(fw):
    start = np.array([[137, -6, 2, 3]], dtype=np.int64)        # any joint pose at power-on
    fw.reset(encoder_pins=int(quadrature_pins(start)[0]))
    path = start + np.arange(1, 11)[:, None] * np.array([1, -1, 0, 1])
    fw.run_pins(quadrature_pins(path))
    o = fw.outputs()
    assert o.encoder_counts == (10, -10, 0, 10) and o.encoder_errors == (0, 0, 0, 0)
