"""End states as the robot measures them (host/end_states.py) against the plant's truth, and
bad logs.

A deterministic walk (no spread; the gyro's own noise stays) is read twice. Its telemetry end
state before a heel strike is the truth at the end-state frame plus the chain's quantisation,
and that frame lies within one frame period before the touch-down:

- the frame: the last one with the striking foot's switch open, so 0 < t_touchdown - t_frame
  <= 20 ms + one control tick (the switch is sampled once per 1 ms tick, a physics sample of
  the touch-down falls between two);
- interleg angle: each count is read at the middle of its step (+-0.5 count) and the counts
  start from the count of the reset pose (another +-0.5): within 1 count of the truth at the
  frame's tick;
- interleg rate: the two readings share the reset's offset, each floors its angle within one
  count, so their difference over 20 ms is within 1 count / 20 ms (0.157 rad/s) of the
  truth's own difference over the same two ticks;
- body rate: the frame's mean of the last 16 ADC codes, read at the middle of its code,
  is within half a code (of the mean) plus the mean's noise (0.004 V rms a sample over 16
  samples; 5 sigma) of the truth's mean over those 16 ticks;
- against the truth's end state (the last physics sample before the touch-down) add what the
  truth itself moves between those instants and the touch-down (read from the truth trace).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.host.end_states import end_states_from_telemetry, measured_end_states
from maxloop.host.replay import traces_from_frames
from maxloop.host.sim_truth import SimTruth
from maxloop.host.spread_measured import pair_steps
from maxloop.host.telemetry import TELEMETRY_PERIOD_MS, decode_all
from maxloop.host.units import units_from_dict
from maxloop.sim.loop.spread import without_spread

SECONDS = 30.0
FRAME_S = TELEMETRY_PERIOD_MS / 1000.0
TICK_S = 0.001
NOISE_SIGMAS = 5.0


@pytest.fixture(scope="module")
def walk():
    from maxloop.sim.studies.sweep import cosim_at

    doc = without_spread(read_toml(DEFAULT_PARAMS_PATH))
    cosim = cosim_at(doc, str(DEFAULT_PARAMS_PATH), {}, seed=0)
    run = cosim.run(max_time_s=SECONDS)
    units = SimTruth({}, run.meta).units(units_from_dict(doc, str(DEFAULT_PARAMS_PATH)))
    frames, _ = decode_all(run.uart)
    return doc, run, units, measured_end_states(traces_from_frames(frames), units)


def test_every_step_has_its_measured_end_state(walk):
    _, run, _, ends = walk
    steps = run.gait.steps
    paired = pair_steps([s.start_s + s.duration_s for s in steps], [s.swing_foot for s in steps],
                        ends.strike_s, ends.striking_foot)
    assert not run.gait.fell and len(steps) >= 30
    assert ends.dropped == 0 and -1 not in paired
    assert len(set(paired)) == len(paired)


def test_the_measured_end_state_is_the_truth_within_the_quantisation(walk):
    doc, run, units, ends = walk
    c = run.truth
    row = {int(t): i for i, t in enumerate(c["tick_ms"])}
    rate = c["inner_leg_rate_rad_s"] - c["outer_leg_rate_rad_s"]
    t = c["t_s"]
    count = units.encoders[0].rad_per_count
    gyro = doc["sensors_model"]["gyro"]
    n_avg = run.meta["firmware_params"]["gyro_avg_samples"]
    code = units.gyro.rad_s_per_code
    noise = gyro["noise_v_rms"] / gyro["sensitivity_v_per_rad_s"] / math.sqrt(n_avg)
    gyro_bound = 0.5 * code + NOISE_SIGMAS * noise
    steps = run.gait.steps
    paired = pair_steps([s.start_s + s.duration_s for s in steps], [s.swing_foot for s in steps],
                        ends.strike_s, ends.striking_foot)
    late = []
    for s, j in zip(steps, paired):
        touchdown = s.start_s + s.duration_s
        sign = 1.0 if ends.striking_foot[j] == "outer" else -1.0
        e = row[int(round(ends.frame_s[j] * 1000))]
        e1 = row[int(round(ends.frame_s[j] * 1000)) - TELEMETRY_PERIOD_MS]
        late.append(touchdown - ends.frame_s[j])
        assert 0.0 < touchdown - ends.frame_s[j] <= FRAME_S + TICK_S
        # at the frame's instants: the quantisation alone
        angle_at_frame = sign * c["interleg_rad"][e]
        difference = sign * (c["interleg_rad"][e] - c["interleg_rad"][e1]) / FRAME_S
        gyro_mean = float(np.mean(c["body_rate_rad_s"][e - n_avg + 1:e + 1]))
        assert abs(ends.interleg_rad[j] - angle_at_frame) <= count
        assert abs(ends.interleg_rate_rad_s[j] - difference) < count / FRAME_S
        assert abs(ends.body_rate_rad_s[j] - gyro_mean) <= gyro_bound
        # against the end state: plus what the truth moves from those instants to the touch-down
        end = int(np.searchsorted(t, touchdown)) - 1          # the truth's last sample before
        assert t[end] < touchdown <= t[end + 1]
        moved_angle = np.max(np.abs(sign * c["interleg_rad"][e:end + 1] - s.end_interleg_rad))
        moved_rate = np.max(np.abs(sign * rate[e1:end + 1] - s.end_interleg_rate_rad_s))
        moved_body = np.max(np.abs(c["body_rate_rad_s"][e - n_avg + 1:end + 1] - s.end_body_rate_rad_s))
        assert abs(ends.interleg_rad[j] - s.end_interleg_rad) <= count + moved_angle
        assert abs(ends.interleg_rate_rad_s[j] - s.end_interleg_rate_rad_s) < count / FRAME_S + moved_rate
        assert abs(ends.body_rate_rad_s[j] - s.end_body_rate_rad_s) <= gyro_bound + moved_body
    # the frames fall at every phase of the 20 ms before a strike, not at one
    assert max(late) - min(late) > FRAME_S / 2


def test_the_rate_sign_follows_the_striking_foot(walk):
    """Both feet's end states have the truth's sign: the interleg angle positive (swing leg
    ahead), its rate negative (the legs closing before the strike), body rate positive."""
    _, _, _, ends = walk
    for foot in ("outer", "inner"):
        mine = np.array(ends.striking_foot) == foot
        assert mine.sum() >= 10
        assert np.all(ends.interleg_rad[mine] > 0.4)
        assert np.all(ends.interleg_rate_rad_s[mine] < 0)
        assert np.all(ends.body_rate_rad_s[mine] > 0.5)


def test_a_log_without_frames_is_one_user_error(walk):
    _, _, units, _ = walk
    garbage = bytes(range(256)) * 40
    with pytest.raises(UserError) as err:
        end_states_from_telemetry(garbage, units, "garbage.bin")
    assert "no telemetry frame" in err.value.cause and "garbage.bin" in err.value.cause


def test_a_log_without_a_heel_strike_is_one_user_error(walk):
    from maxloop.host.step_figures import heel_strikes
    from maxloop.host.telemetry import FRAME_LEN

    _, run, units, _ = walk
    launch = run.uart[:FRAME_LEN * 10]                       # the first 0.2 s
    assert len(heel_strikes(traces_from_frames(decode_all(launch)[0]))) == 0
    with pytest.raises(UserError) as err:
        end_states_from_telemetry(launch, units, "short.bin")
    assert "no heel strike" in err.value.cause and "short.bin" in err.value.cause


def test_a_damaged_log_loses_only_the_damaged_strikes(walk):
    """Bytes flipped inside the frames: the decoder drops the damaged frames; a strike whose
    end-state frame or the one before it is gone is dropped, every other one is read as before."""
    _, run, units, ends = walk
    data = bytearray(run.uart)
    rng = np.random.default_rng(7)
    for at in rng.choice(len(data), size=40, replace=False):
        data[at] ^= 0xFF
    got = end_states_from_telemetry(bytes(data), units, "damaged.bin")
    assert 0 < len(got) < len(ends) + 1
    assert len(got) >= len(ends) - 40
    same = {round(t, 3): k for k, t in enumerate(ends.frame_s)}
    for k, t in enumerate(got.frame_s):
        i = same[round(t, 3)]
        assert got.interleg_rad[k] == ends.interleg_rad[i]
        assert got.interleg_rate_rad_s[k] == ends.interleg_rate_rad_s[i]
