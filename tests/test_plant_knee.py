"""The knee as built (sim/plant/knee.py) and the latch cylinder's delay
(tests/oracle/latch_cylinder.py): Coulomb friction brakes a knee with its torque and holds it
below that torque, viscous damping decays its rate exponentially, a latched knee moves within
the latch's play and no further, and a release pulse that reaches the cylinder late is late,
never lost."""
from __future__ import annotations

import dataclasses
import math

import pymunk
import pytest

from maxloop.sim.plant.engine import library, new_loop, ref
from maxloop.sim.plant.floor import Floor
from maxloop.sim.plant.knee import add_knee_dissipation
from maxloop.sim.plant.params import load_params
from maxloop.sim.plant.pneumatics import LATCH_OUTER, Pneumatics
from maxloop.sim.loop.launch import state_from_launch
from maxloop.sim.plant.robot import Robot
from oracle.latch_cylinder import CylinderDelay

P = load_params()
DT = P.physics.step_s
MOMENT = 0.02           # kg m^2 of the test shank about its knee pin


def _pinned_shank(friction_nm: float, damping_nms_rad: float):
    """A shank on a pin at a fixed thigh (the static body), no gravity: the knee's own torques only."""
    space = pymunk.Space()
    shank = pymunk.Body(1.0, MOMENT)
    space.add(shank, pymunk.PivotJoint(space.static_body, shank, (0.0, 0.0)))
    knee = dataclasses.replace(P.knee, coulomb_friction_nm=friction_nm,
                               viscous_damping_nms_rad=damping_nms_rad)
    added = add_knee_dissipation(space, knee, ((space.static_body, shank),))
    return space, shank, added


def _spin(space, shank, torque_nm: float, steps: int) -> None:
    for _ in range(steps):
        shank.torque = torque_nm          # pymunk clears it after every step
        space.step(DT)


def test_coulomb_friction_holds_below_its_torque_and_brakes_with_it_above():
    space, shank, added = _pinned_shank(0.1, 0.0)
    assert len(added) == 1
    _spin(space, shank, 0.09, 500)                        # below the friction torque: still
    assert abs(shank.angular_velocity) < 1e-9 and abs(shank.angle) < 1e-9
    _spin(space, shank, 0.3, 500)                         # above: accelerates with the rest
    assert shank.angular_velocity == pytest.approx((0.3 - 0.1) / MOMENT * 0.5, rel=1e-3)
    w0 = shank.angular_velocity                           # coasting: brakes at T / I ...
    _spin(space, shank, 0.0, 100)
    assert shank.angular_velocity == pytest.approx(w0 - 0.1 / MOMENT * 0.1, rel=1e-3)
    _spin(space, shank, 0.0, 2000)                        # ... and stops, for good
    assert shank.angular_velocity == pytest.approx(0.0, abs=1e-9)


def test_viscous_damping_decays_the_knee_rate_exponentially():
    space, shank, added = _pinned_shank(0.0, 0.01)
    assert len(added) == 1
    shank.angular_velocity = 5.0
    _spin(space, shank, 0.0, 1000)                        # 1 s: e^(-c t / I) = e^-0.5
    assert shank.angular_velocity == pytest.approx(5.0 * math.exp(-0.01 * 1.0 / MOMENT), rel=1e-3)


def test_no_friction_and_no_damping_add_no_constraint():
    assert _pinned_shank(0.0, 0.0)[2] == []


def _falling_robot(play_rad: float) -> Robot:
    """Max in free fall (no floor), both knees latched, the outer shank spun to flex its knee:
    gravity moves nothing relative to anything else, only the knee's own constraints act."""
    knee = dataclasses.replace(P.knee, latch_play_rad=play_rad, coulomb_friction_nm=0.0,
                               viscous_damping_nms_rad=0.0)
    p = P.replace(knee=knee)
    lp = dataclasses.replace(p.launch_push, swing_knee_flexion_rad=0.0, swing_knee_rate_rad_s=0.0,
                             valves=0)
    robot = Robot(p, Floor.level(), state_from_launch(p, lp, "test"), floor_on=False,
                  muscles_on=False)
    assert robot.outer_latched and robot.inner_latched
    # flexion = thigh angle - shank angle (pymunk's): spinning the shank clockwise flexes it
    robot.outer_shank.angular_velocity = robot.outer_thigh.angular_velocity - 2.0
    robot.sync()
    return robot


@pytest.mark.parametrize("play_rad", [0.0, 0.05])
def test_a_latched_knee_moves_within_the_latch_play_and_no_further(play_rad):
    robot = _falling_robot(play_rad)
    most = 0.0
    for _ in range(300):
        robot.step(DT)
        most = max(most, robot.snapshot().outer_knee_rad)
        assert robot.outer_latched
    # the limit joint acts once reached: it may be overshot by one step's travel at 2 rad/s
    assert play_rad - 1e-3 <= most <= play_rad + 1.1 * 2.0 * DT


def test_a_release_shorter_than_the_delay_arrives_late_and_whole():
    """A 10 ms pulse through a 20 ms delay: the cylinder is pressurised 20..30 ms."""
    cyl = CylinderDelay(0.02, False)
    cyl.valve_edge(True, 0.0)
    cyl.valve_edge(False, 0.01)
    released = []
    for k in range(1, 41):
        cyl.step(k * 1e-3)                  # the step that ends at k ms
        if cyl.on:
            released.append(k)
    assert released[0] == 20 and released[-1] == 29 and len(released) == 10


@pytest.mark.parametrize("delay_s", [0.02, 0.06, 0.08])
def test_a_latch_release_is_as_long_as_the_pulse_whatever_the_delay(delay_s):
    """The firmware's 60 ms latch pulse through the cylinder's delay, the delay equal to the
    pulse included (there the old model cancelled the release and every walk fell): the
    engine's pneumatics (sim/native/pneumatics.c), stepped alone."""
    pn = Pneumatics(P.replace(latch=dataclasses.replace(P.latch, cylinder_delay_s=delay_s)), new_loop(), 0)
    pn.use_step(DT)
    step, c_side = library().ml_pneumatics_step, ref(pn._c)
    t, released = 0.0, []
    pn.set_valves(LATCH_OUTER, t)
    for k in range(300):
        if k == 60:
            pn.set_valves(0, t)
        step(c_side, DT, t)
        t += DT
        if pn.outer_cylinder_on:
            released.append(k)
    assert len(released) == 60 and released[0] == round(delay_s / DT) - 1
    assert [e[1] for e in pn.events] == ["latch_release", "latch_return"]
    assert pn.latch_strokes_outer == 1


def _deterministic_walk(p, seconds: float = 20.0):
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.loop.spread import SOURCES
    import numpy as np
    r = Cosim(p, load_loop_config().without_spread(SOURCES), seed=0).run(max_time_s=seconds)
    t, hs = r.truth, r.gait.heel_strikes
    flex = [float(np.max(t["outer_knee_rad"][a.index:b.index]))
            for a, b in zip(hs[:-1], hs[1:]) if b.foot == "outer"][3:]
    clearance = [s.min_clearance_m for s in r.gait.steady if s.swing_foot == "outer"]
    return r.gait, float(np.mean(flex)), float(np.mean(clearance))


def test_the_knee_as_built_bends_the_outer_knee_less_and_clears_the_floor_by_less():
    """The study: the prototype's outer knees bend less than predicted ("friction and damping
    in the knee joint"), which lowers the foot clearance. Measured (docs/plant.md, "The knee as
    built, measured"): 0.643 -> 0.600 rad, 5.0 -> 2.7 mm; asserted: each at least 5 % and 1 mm
    lower, and both walkers walk."""
    knee = dataclasses.replace(P.knee, latch_play_rad=0.05, coulomb_friction_nm=0.02,
                               viscous_damping_nms_rad=0.005)
    ideal = dataclasses.replace(P.knee, latch_play_rad=0.0, coulomb_friction_nm=0.0,
                                viscous_damping_nms_rad=0.0)
    g0, flex0, clear0 = _deterministic_walk(P.replace(knee=ideal))
    g1, flex1, clear1 = _deterministic_walk(P.replace(knee=knee))
    assert not g0.fell and not g1.fell
    assert flex1 < 0.95 * flex0 and clear1 < clear0 - 0.001


def test_a_latch_delay_as_long_as_the_release_pulse_still_walks():
    """At a delay equal to the firmware's 60 ms latch pulse the old cylinder model cancelled
    every release and the walker fell within a few steps; the release now comes late, whole."""
    p = P.replace(latch=dataclasses.replace(P.latch, cylinder_delay_s=0.06))
    gait, flex, _ = _deterministic_walk(p)
    assert not gait.fell and len(gait.steps) >= 20 and flex > 0.3
