"""Closed loop: the telemetry of the firmware walking the simulated Max, against the plant.

Every decoded frame's joint angles must equal the plant's at the frame's sampling instant to
within one encoder count, its body rate the plant's (averaged over the same control ticks the
firmware averages) to within one ADC step plus three standard deviations of the gyro's set
noise; no frame may be lost; and the simulation's bytes must cross a real pseudo-terminal
unchanged.
"""
from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
import serial

from maxloop.host.link import PtySink
from maxloop.host.replay import traces_from_frames
from maxloop.host.sim_truth import SimTruth
from maxloop.host.telemetry import decode_all
from maxloop.host.units import load_units

cosim = pytest.importorskip("maxloop.sim.loop.cosim")
from maxloop.sim.loop.config import load_loop_config  # noqa: E402
from maxloop.sim.plant.params import load_params  # noqa: E402

WALK_S = 8.0


def _walk(observers=(), seed: int = 3):
    c = cosim.Cosim(load_params(), load_loop_config(), seed=seed, observers=list(observers))
    return c.run(max_time_s=WALK_S)


@pytest.fixture(scope="module")
def walk():
    r = _walk()
    frames, stats = decode_all(r.uart)
    truth = SimTruth(columns=r.truth, meta=json.loads(json.dumps(r.meta)))
    units = truth.units(load_units())
    return r, frames, stats, truth, units


def test_the_walker_walks_while_we_listen(walk):
    r, frames, *_ = walk
    # the comparison below is only worth something if joints and body really move
    assert len(r.gait.steps) >= 4
    hip = np.array([f.encoder_counts[0] for f in frames])
    assert hip.max() - hip.min() > 200            # > 0.6 rad of interleg swing


def test_no_frame_lost_in_simulation(walk):
    r, frames, stats, truth, units = walk
    assert stats.crc_failures == 0 and stats.bytes_skipped == 0 and stats.frames_lost == 0
    cmp = truth.compare(traces_from_frames(frames), units)
    assert cmp["frames_missing"] == 0
    assert cmp["frames_compared"] == len(frames) == cmp["frames_expected"] - cmp["frames_in_flight_at_end"]
    assert cmp["frames_in_flight_at_end"] <= 1


def test_decoded_joint_angles_equal_the_plant_within_one_count(walk):
    r, frames, stats, truth, units = walk
    cmp = truth.compare(traces_from_frames(frames), units)
    assert cmp["angle_error_max_counts"] < 1.0, cmp
    # read at the middle of its count, a count is never more than half a count off; 1e-6 of
    # a count (3 nrad) allows for rounding where a knee rests exactly on a count edge at its stop
    assert cmp["angle_error_max_counts"] <= 0.5 + 1e-6, cmp


def test_decoded_body_rate_within_quantisation_plus_three_sigma(walk):
    r, frames, stats, truth, units = walk
    cmp = truth.compare(traces_from_frames(frames), units)
    assert cmp["rate_error_max_rad_s"] <= cmp["rate_tolerance_rad_s"], cmp
    assert abs(cmp["rate_error_mean_rad_s"]) < units.gyro.rad_s_per_code
    rates = units.gyro.rate_rad_s(np.array([f.gyro_x16 for f in frames]))
    assert np.ptp(rates) > 1.0                    # the body really pitches


def test_simulation_bytes_cross_a_real_pty(walk):
    r_ref, *_ = walk
    sink = PtySink(realtime=False)
    got = bytearray()
    done = threading.Event()
    port = serial.Serial(sink.path, 57600, timeout=0.1)

    def read() -> None:
        while not done.is_set() or port.in_waiting:
            got.extend(port.read(4096))

    reader = threading.Thread(target=read)
    reader.start()
    try:
        sink.wait_for_reader(timeout_s=5)
        r = _walk(observers=[sink])
        time.sleep(0.3)
    finally:
        done.set()
        reader.join(10)
        port.close()
        sink.close()
    # same seed, same walk: the pty carried exactly the firmware's bytes
    assert r.uart == r_ref.uart
    assert bytes(got) == r.uart
    assert sink.summary()["telemetry_pty"]["bytes_dropped"] == 0
