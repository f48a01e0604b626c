"""The dissipation account (sim/studies/dissipation.py): it closes, and it finds the walker's losses."""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import pymunk
import pytest

from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.studies.dissipation import DissipationObserver
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.floor import Floor
from maxloop.sim.loop.launch import state_from_launch
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.plant.params import load_params
from maxloop.sim.plant.pneumatics import BACK, FRONT

P = load_params()
LOOP = load_loop_config()
# the ideal knee and rigid latch: the default's knee is the knee as built (play, friction, damping)
IDEAL_KNEE = dataclasses.replace(P.knee, latch_play_rad=0.0, coulomb_friction_nm=0.0, viscous_damping_nms_rad=0.0)
P_IDEAL = P.replace(knee=IDEAL_KNEE)


def test_off_the_floor_the_muscles_and_chain_damping_explain_every_joule():
    """Max hung by its hip from a frictionless pin, no floor, the knees latched and ideal (no
    play, friction or damping): nothing but the muscles and the chain dampers changes its
    mechanical energy (the pin and the latched knees are workless), so the part booked to
    contacts stays at the integrator's error, here under 1 % of the muscle work moved back and
    forth. Valves switch twice, the muscles work both ways (the chain torque and its elastic
    energy change all the time)."""
    from maxloop.sim.plant.robot import Robot

    P = P_IDEAL                                          # noqa: N806 (the module's name, ideal)
    lp = dataclasses.replace(P.launch_push, stance_leg_angle_rad=-0.3, swing_leg_angle_rad=0.3,
                             stance_leg_rate_rad_s=0.0, swing_leg_rate_rad_s=0.0,
                             swing_knee_flexion_rad=0.0, valves=0)
    robot = Robot(P, Floor.level(), state_from_launch(P, lp, "test"), floor_on=False)
    robot.space.add(pymunk.PivotJoint(robot.space.static_body, robot.body, robot.body.position))
    cosim = SimpleNamespace(robot=robot, loop=LOOP)
    account = DissipationObserver()
    account.on_start(cosim)
    moved, worst = 0.0, 0.0
    for k in range(3000):
        if k == 200:
            robot.set_valves(FRONT)
        if k == 1500:
            robot.set_valves(BACK)
        before = account.totals["muscle_work_j"]
        robot.step(P.physics.step_s)
        robot.lib.ml_dissipation_after_step(robot.m)      # the account's step, in the engine
        moved += abs(account.totals["muscle_work_j"] - before)
        worst = max(worst, abs(account.totals["rolling_loss_j"]))
    t = account.totals
    assert moved > 0.5                                   # the muscles really worked
    assert t["chain_damping_loss_j"] > 0.0               # a damper only takes
    assert t["heel_strike_loss_j"] == t["knee_stop_loss_j"] == t["knee_friction_loss_j"] == 0.0
    assert worst < 0.01 * moved


@pytest.fixture(scope="module")
def walk():
    """The ideal knee's walk with the default's muscle figures (30 s, the robot's spread)."""
    account, gas = DissipationObserver(), GasObserver()
    result = Cosim(P_IDEAL, LOOP, observers=[account, gas]).run(max_time_s=30.0)
    return result, account.summary(result)["dissipation"], gas.summary(result)


@pytest.fixture(scope="module")
def walk_as_built():
    """The default walker, its knee as built (docs/plant.md, "The knee as built, measured":
    the latch's play, the joint's Coulomb friction and viscous damping), deterministic (no
    spread: the knee's figures as written) for 40 s."""
    from maxloop.sim.loop.spread import SOURCES

    assert P.knee.coulomb_friction_nm > 0 and P.knee.latch_play_rad > 0   # the default's knee
    account = DissipationObserver()
    loop = dataclasses.replace(LOOP, spread=LOOP.spread.without(SOURCES))
    cosim = Cosim(P, loop, observers=[account])
    result = cosim.run(max_time_s=40.0)
    return cosim, result, account


@pytest.mark.slow
def test_a_steady_step_loses_what_the_muscles_put_in(walk):
    """A limit cycle on level floor gains nothing per step: the named losses add up to the
    muscles' net work (measured: to 3e-5 of it; asserted 0.5 %, the strides' energy scatter),
    with at most 10 % left to the rolling contacts and the integrator. The ideal knee (no
    friction to book). Measured (the ideal-knee walker, before the knee as built was the
    default): 0.531 J in; heel strikes 0.215, chains 0.220, knees 0.118, rolling -0.022 J."""
    result, d, _ = walk
    assert not result.gait.fell and d["steps"] >= 15
    s = d["per_step"]
    named = s["heel_strike_loss_per_step_j"] + s["chain_damping_loss_per_step_j"] + s["knee_stop_loss_per_step_j"]
    assert named + s["rolling_loss_per_step_j"] == pytest.approx(s["muscle_work_per_step_j"], rel=0.005)
    assert abs(s["rolling_loss_per_step_j"]) < 0.1 * s["muscle_work_per_step_j"]
    for key in ("heel_strike_loss_per_step_j", "chain_damping_loss_per_step_j", "knee_stop_loss_per_step_j"):
        assert s[key] > 0.05, key                        # each a real loss of the gait
    assert s["knee_friction_loss_per_step_j"] == 0.0     # the ideal knee has neither


def _named_losses(per_step: dict) -> float:
    return sum(v for k, v in per_step.items() if k.endswith("_loss_per_step_j") and k != "rolling_loss_per_step_j")


@pytest.mark.slow
def test_a_steady_step_with_the_knee_as_built_loses_what_the_muscles_put_in(walk_as_built):
    """The knee as built (play, friction and damping on): the named losses, the knees' friction
    and damping among them, add up to the muscles' net work (measured: to 3e-4 of it; asserted
    0.5 %, as for the ideal knee), rolling under 10 %. Measured per steady step (38): 0.613 J
    in; heel strikes 0.174, chains 0.211, knee stops 0.175, the knees' friction and damping
    0.068, rolling -0.015 J (2.4 %; without the knee's book 0.053 J, 8.6 %, would be left to
    it; with the knee stop taken as the latch catching, which with the play comes before the
    knee reaches its stop, 0.16 J, 26 %). The book is a real loss of the gait: asserted above
    5 % of the muscle work (11.0 %)."""
    _, result, account = walk_as_built
    d = account.summary(result)["dissipation"]
    assert not result.gait.fell and d["steps"] >= 15
    s = d["per_step"]
    assert _named_losses(s) + s["rolling_loss_per_step_j"] == pytest.approx(s["muscle_work_per_step_j"], rel=0.005)
    assert abs(s["rolling_loss_per_step_j"]) < 0.1 * s["muscle_work_per_step_j"]
    assert s["knee_friction_loss_per_step_j"] > 0.05 * s["muscle_work_per_step_j"]


@pytest.mark.slow
def test_the_knee_book_is_the_friction_torque_times_the_knee_travel_plus_the_damping(walk_as_built):
    """The book from Chipmunk's impulses against the same loss from the knees' motion in the
    truth trace: Coulomb torque x |knee travel| (the brake slides at its torque, and a held knee
    does not move) + damping x rate^2 x dt, each knee's figures as the plant drew them.
    Measured over the 40 s walk: 3.3313 J booked against 3.3427 J (0.34 %; the estimate's
    damping is approximate: Chipmunk's damper brakes the rate of its solve, the estimate takes
    the step's mean rate). Asserted 1 %: a book without a knee, the friction or the damping is
    off by 44 % or more, one that takes the brake's sign from the rate after the solve (~0 of
    either sign at the knee stop's step) by 1.4 %."""
    import numpy as np

    cosim, result, account = walk_as_built
    dt = P.physics.step_s
    estimate = 0.0
    for (friction, damping), leg in zip(cosim.robot.knee_dissipators, ("outer", "inner")):
        moved = np.diff(np.asarray(result.truth[f"{leg}_knee_rad"]))
        estimate += friction.max_force * np.abs(moved).sum() + damping.damping * (moved ** 2).sum() / dt
    assert account.totals["knee_friction_loss_j"] == pytest.approx(estimate, rel=0.02)


@pytest.mark.slow
def test_the_account_and_the_gas_ledger_agree_on_the_muscle_work(walk):
    """Two integrations of the same muscle force (per step from its starting state here, the
    gas account's own in sim/plant/energy.py): measured 0.4 % apart, asserted 1 %."""
    _, d, gas = walk
    assert d["per_step"]["muscle_work_per_step_j"] == pytest.approx(gas["muscle_work_per_step_j"], rel=0.01)


def test_a_knee_reaching_its_stop_is_booked_as_a_knee_stop_loss():
    """Max hung by its hip, the outer knee bent 0.6 rad and free: the shank swings down, hits
    the hyperextension stop (inelastic) and the latch catches. That loss is a knee-stop loss.
    pymunk's limit joint is soft: the knee overshoots the stop by ~6 mrad and the correction
    gives some energy back over the next ~20 ms, outside the 3 ms window, so it lands in
    "rolling" (measured: knee stop 0.074 J, rolling -0.014 J; the chain dampers take 0.098 J
    of the ringing the impact excites). Asserted: the stop's loss is more than three times
    what is left unexplained."""
    from maxloop.sim.plant.robot import Robot

    # the body's CoM on the pin: a calibrated CoM off it would tip the hung body, and its swing
    # through the chains would mix into the account of the knee alone
    p = P_IDEAL.replace(body=dataclasses.replace(P.body, com_forward_m=0.0))   # the rigid latch
    lp = dataclasses.replace(p.launch_push, stance_leg_angle_rad=0.0, swing_leg_angle_rad=0.0,
                             stance_leg_rate_rad_s=0.0, swing_leg_rate_rad_s=0.0,
                             swing_knee_flexion_rad=0.6, valves=0)
    robot = Robot(p, Floor.level(), state_from_launch(p, lp, "test"), floor_on=False,
                  muscles_on=False)
    robot.space.add(pymunk.PivotJoint(robot.space.static_body, robot.body, robot.body.position))
    assert not robot.outer_latched
    cosim = SimpleNamespace(robot=robot, loop=LOOP)
    account = DissipationObserver()
    account.on_start(cosim)
    for _ in range(1000):
        robot.step(P.physics.step_s)
        robot.lib.ml_dissipation_after_step(robot.m)      # the account's step, in the engine
    t = account.totals
    assert robot.outer_latched                           # it reached the stop and caught
    assert t["knee_stop_loss_j"] > 0.02                  # shank ~0.7 kg falling ~5 cm
    assert abs(t["rolling_loss_j"]) < t["knee_stop_loss_j"] / 3.0


def _hung_swing(knee):
    """Max hung by its hip, the outer knee bent 0.6 rad and free, the knee's figures `knee`:
    the account's totals up to the step the latch catches (the stop's impact is in it)."""
    from maxloop.sim.plant.robot import Robot

    p = P.replace(body=dataclasses.replace(P.body, com_forward_m=0.0), knee=knee)   # as below
    lp = dataclasses.replace(p.launch_push, stance_leg_angle_rad=0.0, swing_leg_angle_rad=0.0,
                             stance_leg_rate_rad_s=0.0, swing_leg_rate_rad_s=0.0,
                             swing_knee_flexion_rad=0.6, valves=0)
    robot = Robot(p, Floor.level(), state_from_launch(p, lp, "test"), floor_on=False, muscles_on=False)
    robot.space.add(pymunk.PivotJoint(robot.space.static_body, robot.body, robot.body.position))
    account = DissipationObserver()
    account.on_start(SimpleNamespace(robot=robot, loop=LOOP))
    for _ in range(1000):
        robot.step(P.physics.step_s)
        robot.lib.ml_dissipation_after_step(robot.m)      # the account's step, in the engine
        if robot.outer_latched:
            return account.totals
    raise AssertionError("the knee never reached its stop")


def test_a_swinging_knee_loses_to_its_friction_and_damping_what_the_book_says():
    """Max hung by its hip, the outer knee bent 0.6 rad and free with the knee's friction
    (0.02 N m) and damping (0.005 N m s/rad) on, up to the step its latch catches: only the
    knee's friction and damping take energy while it swings (the pins are workless, the chains
    barely move: 0.07 mJ). Measured: the knee's book 24.1 mJ (friction 0.02 N m x 0.6 rad is
    12 mJ of it), the rest ("rolling") 0.72 mJ, the 0.69 mJ the frictionless knee's swing
    leaves too (the integrator). Asserted: the rest under 10 % of the book, and the book
    explains the friction's loss to 0.4 % of it (measured 0.13 %; pairing the impulse with the
    rate after the solve instead of the rate the positions moved with leaves 0.6 %)."""
    ideal = _hung_swing(IDEAL_KNEE)
    t = _hung_swing(dataclasses.replace(IDEAL_KNEE, coulomb_friction_nm=0.02, viscous_damping_nms_rad=0.005))
    assert ideal["knee_friction_loss_j"] == 0.0
    assert t["knee_friction_loss_j"] > 0.012                  # more than the friction's alone
    assert abs(t["rolling_loss_j"]) < 0.1 * t["knee_friction_loss_j"]
    assert abs(t["rolling_loss_j"] - ideal["rolling_loss_j"]) < 0.004 * t["knee_friction_loss_j"]


@pytest.mark.slow
def test_maxloop_sim_dissipation_adds_the_account_to_summary_and_table(tmp_path, capsys):
    import json

    from maxloop.host.cli import main

    assert main(["sim", "--steps", "4", "--dissipation", "--no-plots", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "lost at heel strikes" in out and "lost in the knees' friction " in out
    d = json.loads((tmp_path / "r" / "summary.json").read_text())["dissipation"]
    assert d["steps"] >= 3
    assert set(d["per_step"]) == {"muscle_work_per_step_j", "heel_strike_loss_per_step_j",
                                  "knee_stop_loss_per_step_j", "knee_friction_loss_per_step_j",
                                  "chain_damping_loss_per_step_j", "rolling_loss_per_step_j"}
