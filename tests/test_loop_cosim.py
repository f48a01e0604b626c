"""The lockstep loop: determinism, sensors against the plant, firmware against the sensors."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from maxloop.core.errors import UserError

from maxloop.host.telemetry import decode_all
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.plant.floor import Floor
from maxloop.sim.loop.launch import initial_state
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.spread import SOURCES
from maxloop.sim.plant.params import load_params
from maxloop.sim.plant.robot import Robot
from maxloop.sim.plant.geometry import FootGeometry

PARAMS = load_params()
LOOP = load_loop_config()                        # the robot's spread on, as in the file
CLEAN = LOOP.without_spread(SOURCES)             # clean switches, exact valves, level floor
RUN_S = 3.0


@pytest.fixture(scope="module")
def run_a():
    return Cosim(PARAMS, LOOP, seed=5).run(max_time_s=RUN_S)


@pytest.fixture(scope="module")
def run_clean():
    return Cosim(PARAMS, CLEAN, seed=5).run(max_time_s=RUN_S)


def test_identical_seed_and_parameters_give_identical_runs(run_a):
    again = Cosim(PARAMS, LOOP, seed=5).run(max_time_s=RUN_S)
    for name, column in run_a.truth.items():
        assert np.array_equal(column, again.truth[name]), name
    assert run_a.uart == again.uart


def test_without_the_spread_another_seed_changes_only_the_sensor_noise_path():
    a = Cosim(PARAMS, CLEAN, seed=5).run(max_time_s=0.2)
    b = Cosim(PARAMS, CLEAN, seed=6).run(max_time_s=0.2)
    assert not np.array_equal(a.truth["gyro_adc"], b.truth["gyro_adc"])
    # the gyro is not in the control path: the plant's motion is the same
    assert np.array_equal(a.truth["hip_x_m"], b.truth["hip_x_m"])


def test_the_firmware_runs_in_the_plant_time(run_a):
    truth = run_a.truth
    assert len(truth["t_s"]) == int(round(RUN_S / PARAMS.physics.step_s))
    assert run_a.meta["firmware_end"]["tick_ms"] == truth["tick_ms"][-1] == round(RUN_S * 1000)


def test_the_firmware_counts_exactly_what_the_encoders_show(run_a):
    truth = run_a.truth
    frames, stats = decode_all(run_a.uart)
    assert stats.crc_failures == 0 and len(frames) >= RUN_S * 50 - 2
    row = {int(t): i for i, t in enumerate(truth["tick_ms"])}
    moved = set()
    for f in frames:
        i = row[f.tick_ms]
        ideal = (truth["enc_hip"][i], truth["enc_inner_knee"][i], truth["enc_outer_knee"][i],
                 truth["enc_outer_knee"][i])
        assert f.encoder_counts == ideal, f.tick_ms
        assert f.encoder_errors == (0, 0, 0, 0)
        moved |= {k for k, c in enumerate(f.encoder_counts) if c != 0}
    assert moved == {0, 1, 2, 3}          # every encoder saw the walk
    # and a count is the joint angle to within one count
    k = LOOP.sensors.encoder.counts_per_rad
    zero = run_a.meta["encoder_zero_rad"]
    decoded = zero["hip"] + truth["enc_hip"] / k
    assert np.all((truth["interleg_rad"] - decoded >= -1e-12) & (truth["interleg_rad"] - decoded < 1 / k))


def test_the_switch_bits_follow_the_foot_forces(run_clean):
    truth, sw = run_clean.truth, LOOP.sensors.foot_switch
    for bit, foot in ((1, "outer"), (2, "inner")):
        closed = (truth["inputs"] & bit) != 0
        force = truth[f"{foot}_force_n"]
        assert not np.any(closed & (force < sw.open_force_n))
        assert not np.any(~closed & (force > sw.close_force_n))


def test_the_launch_hands_the_valves_to_the_firmware(run_clean):
    truth = run_clean.truth
    walking = np.flatnonzero(truth["fw_state"] != 0)
    assert walking.size and truth["t_s"][walking[0]] <= 0.02
    # from then on the plant gets exactly the firmware's valves
    assert np.array_equal(truth["valves"][walking[0]:], truth["fw_valves"][walking[0]:])
    assert truth["valves"][walking[0]] == 5          # inner stance: FRONT + LATCH_OUTER


def test_a_valve_mask_keeps_masked_valves_from_the_plant():
    res = Cosim(PARAMS, LOOP, seed=1, valve_mask=0b0011).run(max_time_s=1.5)     # jitter or not
    t = res.truth
    walking = np.flatnonzero(t["fw_state"] != 0)[0]
    assert np.all(t["valves"][walking:] & 0b1100 == 0)
    assert np.any(t["fw_valves"][walking:] & 0b1100)    # the firmware did pulse the latches


def test_the_recorded_foot_points_are_the_plants():
    robot = Robot(PARAMS, Floor.level(), initial_state(PARAMS, "push"))
    feet = FootGeometry.of(PARAMS)
    dt = PARAMS.physics.step_s
    for _ in range(1500):
        robot.step(dt)
        for shank, point in zip((robot.outer_shank, robot.inner_shank), robot.foot_points()):
            x, y = feet.lowest_points(np.array([shank.position.x]), np.array([shank.position.y]),
                                      np.array([shank.angle]))
            assert (x[0], y[0]) == pytest.approx(point, abs=1e-12)


def test_the_truth_columns_are_the_plants_own_figures():
    """Each truth row, rebuilt from the raw record, equals the plant's snapshot at that step."""
    cosim = Cosim(PARAMS, LOOP, seed=3)
    snaps = []

    class Snap:
        def on_step(self, c):
            if len(c.truth) % 97 == 0:
                snaps.append((len(c.truth) - 1, c.robot.snapshot()))

    cosim.observers.append(Snap())
    truth = cosim.run(max_time_s=1.5).truth
    assert len(snaps) > 10
    for row, snap in snaps:
        for name in ("hip_x_m", "hip_height_m", "body_angle_rad", "body_rate_rad_s",
                     "outer_leg_angle_rad", "inner_leg_angle_rad", "outer_leg_rate_rad_s",
                     "inner_leg_rate_rad_s", "interleg_rad", "outer_knee_rad", "inner_knee_rad",
                     "outer_foot_x_m", "inner_foot_height_m", "outer_force_n", "inner_force_n",
                     "bisection_error_rad", "p_front_mpa", "p_back_mpa"):
            assert truth[name][row] == pytest.approx(getattr(snap, name), abs=1e-9), name
        assert truth["outer_latched"][row] == snap.outer_latched
        assert truth["valves"][row] == snap.valves


@pytest.mark.parametrize("floor", [Floor.level(0.01), Floor.steps([1.0, 2.0], [0.02, -0.03]),
                                   Floor.slope(0.05), Floor.random(3)])
def test_the_loops_floor_height_is_the_floors(floor):
    from maxloop.sim.plant.floor import FloorHeight
    fh = FloorHeight(floor.x_m, floor.y_m)
    for x in np.linspace(-1.0, 30.0, 777):
        assert fh(float(x)) == pytest.approx(floor.height_at(float(x)), abs=1e-12)
    xs = np.linspace(-1.0, 30.0, 50)
    assert fh.many(xs) == pytest.approx([floor.height_at(float(x)) for x in xs], abs=1e-12)


@pytest.mark.parametrize("step_s,words", [(0.002, "is not in (0, 1 ms]"),
                                          (0.00015, "not a whole number of firmware fast ticks")])
def test_a_physics_step_the_loop_cannot_keep_in_lockstep_is_refused(step_s, words):
    params = PARAMS.replace(physics=dataclasses.replace(PARAMS.physics, step_s=step_s))
    with pytest.raises(UserError) as err:
        Cosim(params, LOOP)
    assert words in str(err.value)


def test_the_loops_online_step_tracker_agrees_with_a_replay_of_the_trace(run_a):
    from maxloop.sim.loop.gait import analyse
    replay = analyse(run_a.truth, LOOP.gait)
    assert [h.index for h in replay.heel_strikes] == [h.index for h in run_a.gait.heel_strikes]
    assert len(replay.heel_strikes) >= 2
    online, offline = run_a.gait.summary(), replay.summary()
    assert online.keys() == offline.keys()
    for key, value in online.items():
        if isinstance(value, float):     # landing points: plant's foot_points vs the record's
            assert offline[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert offline[key] == value, key


def test_with_bouncing_switches_the_firmware_still_counts_each_heel_strike_once():
    loop = dataclasses.replace(LOOP, spread=dataclasses.replace(LOOP.spread, switch_bounce_s=0.003))
    res = Cosim(PARAMS, loop, seed=4).run(max_time_s=12.0, max_steps=8)
    # the switches did bounce: level pulses shorter than the firmware's 5 ms debounce
    short = 0
    for bit in (1, 2):
        level = (res.truth["inputs"] & bit) != 0
        edges = np.flatnonzero(np.diff(level.astype(np.int8)) != 0)
        short += np.count_nonzero(np.diff(edges) < 5)
    assert short >= len(res.gait.heel_strikes) / 2
    assert not res.gait.fell and len(res.gait.steps) == 8
    counted = res.meta["firmware_end"]["step_count"]
    assert len(res.gait.heel_strikes) - 1 <= counted <= len(res.gait.heel_strikes)
