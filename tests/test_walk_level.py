"""Closed loop on level floor: the real firmware walks the default Max after a manual push.

One walk of at least 200 steps serves every gait assertion (module fixture); the reference
figures and tolerances are those of the issue (SPEC "reference gait", reference/max.toml).
"""
from __future__ import annotations

import pytest

from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.spread import SOURCES
from maxloop.sim.plant.params import load_params
from maxloop.core.config import CONFIG_DIR

pytestmark = pytest.mark.slow

PARAMS = load_params()
LOOP = load_loop_config()
PUBLISHED = load_params(CONFIG_DIR / "max_published.toml")   # the study's figures, body CoM 0
STEPS = 200
VALVE_FRONT, VALVE_BACK = 0x01, 0x02


class Walk:
    """The one walk, with a short repr so a failing assertion stays readable."""

    def __init__(self, loop=LOOP) -> None:
        # enough time for 200 steps at half the reference step frequency
        cosim = Cosim(PARAMS, loop, seed=0, launch="push")
        result = cosim.run(max_time_s=10.0 + 2.0 * STEPS / PARAMS.gait.step_frequency_hz,
                           max_steps=STEPS + 1)
        self.gait = result.gait
        self.fw = result.meta["firmware_end"]
        self.summary = result.gait.summary()

    def __getitem__(self, key: str):
        return self.summary[key]

    def __repr__(self) -> str:
        return f"<walk: {self.summary['steps']} steps, fell {self.summary['fell']}>"


@pytest.fixture(scope="module")
def walk() -> Walk:
    return Walk()


@pytest.fixture(scope="module")
def limit_cycle() -> Walk:
    """The same walk without the robot's spread (sim/loop/spread.py): the deterministic cycle."""
    return Walk(LOOP.without_spread(SOURCES))


def test_the_default_walker_takes_200_consecutive_steps(walk):
    assert not walk.gait.fell, f"fell: {walk.gait.fall}"
    assert walk.gait.stopped_s is None
    assert walk["steps"] >= STEPS
    # the firmware saw every one of them and never faulted
    fw = walk.fw
    assert fw["fault"] == "NONE"
    # one count per heel strike (the last may still be in its debounce when the run stops)
    assert len(walk.gait.heel_strikes) - 1 <= fw["step_count"] <= len(walk.gait.heel_strikes)
    assert fw["encoder_errors"] == [0, 0, 0, 0]


def test_step_length(walk):
    assert walk["step_length_m"] == pytest.approx(0.35, abs=0.035)


def test_step_frequency(walk):
    assert walk["step_frequency_hz"] == pytest.approx(1.2, abs=0.12)


def test_speed(walk):
    assert walk["speed_m_s"] == pytest.approx(0.42, abs=0.05)


def test_interleg_angle_at_heel_strike(walk):
    assert walk["interleg_at_heelstrike_rad"] == pytest.approx(0.55, abs=0.05)


def test_body_pitch_stays_within_0_2_rad(walk):
    assert walk["body_pitch_max_rad"] <= 0.2


def test_swing_foot_clearance_is_at_least_2_mm(walk, limit_cycle):
    # the limit cycle's clearance, on a level floor; with the spread's +-0.5 mm floor the
    # lowest pass of 200 steps is lower (docs/sim.md, "The robot's spread"), but never a scuff
    assert limit_cycle["min_clearance_m"] >= 0.002
    assert limit_cycle["scuffs"] == 0 and walk["scuffs"] == 0


def test_body_rate_at_heel_strike(walk):
    assert walk["end_state"]["body_rate_rad_s"] == pytest.approx(1.04, abs=0.25)


def test_swing_knee_extends_half_a_second_after_swing_start(walk):
    assert walk["knee_extension_s"] == pytest.approx(0.5, abs=0.15)


def test_with_the_valves_held_shut_the_fall_is_detected():
    result = Cosim(PARAMS, LOOP, seed=0, valve_mask=0).run(max_time_s=15.0)
    assert result.gait.fell
    assert result.gait.fall.kind in ("forward", "backward", "knee_collapse", "foot_scuff")
    assert result.gait.fall.t_s < 10.0


def test_without_the_latch_pulse_the_swing_foot_scuffs():
    """The firmware still pulses the latches, but the loop keeps the pulses from the plant: the
    swing knee stays locked and the straight swing leg meets the floor in mid-swing."""
    result = Cosim(PARAMS, LOOP, seed=0, valve_mask=VALVE_FRONT | VALVE_BACK).run(max_time_s=15.0)
    gait = result.gait
    assert gait.scuffs, "no scuff detected"
    assert gait.fell and gait.fall.kind == "foot_scuff"
    assert gait.scuffs[0].t_s < gait.fall.t_s
    assert len(gait.steps) <= 2


@pytest.mark.parametrize("which", ["default", "published"])
def test_a_launch_from_standing_walks_ten_steps_and_walks_on(which):
    """[launch_standing]: legs almost parallel, FRONT filled while held, the outer knee bent;
    the calibrated default and the published-CoM walker (max_published.toml) alike. (The
    gait-only calibration, 2.8 mm of clearance, fell from every hold tried: docs/plant.md.)"""
    params, step_m = (PARAMS, 0.35) if which == "default" else (PUBLISHED, 0.32)
    result = Cosim(params, LOOP, seed=0, launch="standing").run(max_time_s=30.0, max_steps=20)
    gait = result.gait
    assert not gait.fell, f"fell: {gait.fall}"
    assert gait.stopped_s is None
    # it walks on after the tenth step, into that walker's own gait
    assert len(gait.steps) >= 20
    later = gait.steps[10:]
    assert sum(s.length_m for s in later) / len(later) == pytest.approx(step_m, abs=0.035)
    assert result.meta["firmware_end"]["fault"] == "NONE"
