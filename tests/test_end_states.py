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
from maxloop.host.end_states import measured_end_states, read_end_states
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


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A `maxloop sim` run directory of the deterministic walker."""
    from maxloop.host.cli import main

    d = tmp_path_factory.mktemp("end_states") / "run"
    assert main(["sim", "--no-spread", "--seconds", "30", "--no-plots", "--out", str(d)]) == 0
    return d


def tool(*args: str):
    import subprocess
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "tools" / "end_states.py"
    return subprocess.run([sys.executable, str(path), *args], capture_output=True, text=True, timeout=300)


def test_a_runs_measured_end_states_are_its_steps(run_dir):
    """The run directory read back: one end state per step of steps.csv, each within a frame
    of the step's touch-down, the angle within a count and what the joint moves in that frame
    (the legs close faster and faster up to the strike, so at most the end rate's worth)."""
    import csv

    ends = read_end_states(run_dir)
    steps = list(csv.DictReader((run_dir / "steps.csv").open()))
    touchdown = [float(s["start_s"]) + float(s["duration_s"]) for s in steps]
    paired = pair_steps(touchdown, [s["swing_foot"] for s in steps], ends.strike_s, ends.striking_foot)
    assert len(steps) >= 30 and -1 not in paired and ends.dropped == 0
    count = 2 * math.pi / 2000
    for s, t, j in zip(steps, touchdown, paired):
        assert 0.0 < t - ends.frame_s[j] <= FRAME_S + TICK_S
        assert abs(ends.interleg_rad[j] - float(s["end_interleg_rad"])) \
            <= count + (FRAME_S + TICK_S) * abs(float(s["end_interleg_rate_rad_s"]))
    out = tool(str(run_dir))
    assert out.returncode == 0, out.stderr
    assert "| both |" in out.stdout and "prototype (Table V)" in out.stdout


def test_a_log_without_frames_is_one_user_error(tmp_path):
    (tmp_path / "telemetry.bin").write_bytes(bytes(range(256)) * 40)
    with pytest.raises(UserError) as err:
        read_end_states(tmp_path)
    assert "not one good telemetry frame" in err.value.cause
    out = tool(str(tmp_path))
    assert out.returncode == 2 and "fix:" in out.stderr and "Traceback" not in out.stderr
    out = tool(str(tmp_path / "missing"))
    assert out.returncode == 2 and "has no telemetry.bin" in out.stderr and "Traceback" not in out.stderr


def test_a_log_without_a_heel_strike_is_one_user_error(run_dir, tmp_path):
    from maxloop.host.step_figures import heel_strikes
    from maxloop.host.telemetry import FRAME_LEN

    launch = (run_dir / "telemetry.bin").read_bytes()[:FRAME_LEN * 10]    # the first 0.2 s
    assert len(heel_strikes(traces_from_frames(decode_all(launch)[0]))) == 0
    (tmp_path / "telemetry.bin").write_bytes(launch)
    with pytest.raises(UserError) as err:
        read_end_states(tmp_path)
    assert "no heel strike" in err.value.cause and str(tmp_path) in err.value.cause
    out = tool(str(tmp_path))
    assert out.returncode == 2 and "no heel strike" in out.stderr and "Traceback" not in out.stderr


def test_a_damaged_log_loses_only_the_damaged_strikes(run_dir, tmp_path):
    """Bytes flipped inside the frames: the decoder drops the damaged frames; a strike whose
    end-state frame or the one before it is gone is dropped, every other one reads as before."""
    import shutil

    ends = read_end_states(run_dir)
    damaged = tmp_path / "run"
    shutil.copytree(run_dir, damaged)
    data = bytearray((damaged / "telemetry.bin").read_bytes())
    rng = np.random.default_rng(7)
    for at in rng.choice(len(data), size=40, replace=False):
        data[at] ^= 0xFF
    (damaged / "telemetry.bin").write_bytes(bytes(data))
    got = read_end_states(damaged)
    assert len(ends) - 40 <= len(got) <= len(ends)
    same = {round(t, 3): k for k, t in enumerate(ends.frame_s)}
    for k, t in enumerate(got.frame_s):
        i = same[round(t, 3)]
        assert got.interleg_rad[k] == ends.interleg_rad[i]
        assert got.interleg_rate_rad_s[k] == ends.interleg_rate_rad_s[i]
        assert got.body_rate_rad_s[k] == ends.body_rate_rad_s[i]


def test_the_measured_spread_table_reads_each_step_twice(tmp_path):
    """tools/spread_table.py --measured: per set the truth, the telemetry of the same steps and
    their difference, whose two parts add up to it."""
    import subprocess
    import sys
    from pathlib import Path

    from maxloop.host.spread_measured import TABLE_FIGURES, walk_truth_and_measured
    from maxloop.sim.studies.spread import SpreadWalk, spread_table

    doc = read_toml(DEFAULT_PARAMS_PATH)
    w = walk_truth_and_measured(SpreadWalk(doc, str(DEFAULT_PARAMS_PATH), ("floor",), 3, 16.0))
    n = len(w["measured.interleg_rad"])
    assert n >= 4 and n + w["unpaired"] == len(w["interleg_rad"])
    for f in ("interleg_rad", "interleg_rate_rad_s", "body_rate_rad_s"):
        np.testing.assert_allclose(np.add(w[f"quantisation.{f}"], w[f"timing.{f}"]), w[f"chain.{f}"],
                                   atol=1e-12)
    rows = spread_table(doc, str(DEFAULT_PARAMS_PATH), [0, 1], 16.0, jobs=1, sets=(("none", ()),),
                        walk=walk_truth_and_measured, figures=TABLE_FIGURES)
    (none,) = rows
    # the telemetry reads the state 10..30 ms before the strike: the legs close slower, the body turns slower
    assert none["chain.interleg_rate_rad_s"][0] > 0 and none["chain.body_rate_rad_s"][0] < 0
    tool = Path(__file__).resolve().parent.parent / "tools" / "spread_table.py"
    out = subprocess.run([sys.executable, str(tool), "--measured", "--seeds", "2", "--seconds", "14",
                          "--jobs", "1", "--floor-levels", "0.0005"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    for label in ("| truth |", "| telemetry |", "| telemetry - truth |", "| of it quantisation |",
                  "| of it timing |"):
        assert out.stdout.count(label) == 1, label
