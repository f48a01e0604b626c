"""Physics checks of the plant: energy, rolling, chain linkage, muscles, pneumatics, floor.

Each test states the physical fact and the tolerance that follows from it."""
from __future__ import annotations

import dataclasses
import math

import pymunk
import pytest

from oracle.chain import ChainLinkage
from maxloop.sim.plant.floor import Floor
from maxloop.sim.loop.launch import initial_state, state_from_launch
from oracle.muscle import MuscleModel
from maxloop.sim.plant.params import load_params
from maxloop.sim.plant.pneumatics import BACK, FRONT, LATCH_INNER, LATCH_OUTER
from oracle.pneumatics import Pneumatics
from maxloop.sim.plant.robot import Robot

P = load_params()
# the knee without its friction, damping and latch play (sim/plant/knee.py; tests/test_plant_knee.py)
IDEAL_KNEE = dataclasses.replace(P.knee, latch_play_rad=0.0, coulomb_friction_nm=0.0,
                                 viscous_damping_nms_rad=0.0)


def _hanging_robot(p, dt_note="", **robot_kw) -> Robot:
    """Max hung by its hip from a frictionless pin, legs apart and at rest, no floor."""
    lp = dataclasses.replace(P.launch_push, stance_leg_angle_rad=-0.3, swing_leg_angle_rad=0.4,
                             stance_leg_rate_rad_s=0.0, swing_leg_rate_rad_s=0.0,
                             swing_knee_flexion_rad=0.0, valves=0)
    robot = Robot(p, Floor.level(), state_from_launch(p, lp, "test"), floor_on=False, **robot_kw)
    robot.space.add(pymunk.PivotJoint(robot.space.static_body, robot.body, robot.body.position))
    return robot


def _kinetic(robot: Robot) -> float:
    return sum(b.kinetic_energy for b in (robot.body, robot.outer_thigh, robot.inner_thigh,
                                          robot.outer_shank, robot.inner_shank))


def test_energy_is_kept_without_muscles_impacts_friction_or_damping():
    """Muscles off, no floor (no impacts, no friction), knees latched (workless constraints),
    chains elastic and undamped: kinetic + potential + chain energy is constant. The explicit
    chain spring needs a step well inside its stability limit (0.125 ms here). Tolerance: 0.5 %
    of the largest kinetic energy of the swing, over 1.5 s (about one leg swing period)."""
    chain = dataclasses.replace(P.chain, straight_damping_nms_rad=0.0, crossed_damping_nms_rad=0.0)
    robot = _hanging_robot(P.replace(chain=chain, knee=IDEAL_KNEE), muscles_on=False)
    e0, worst, ke_max = robot.energy_j(), 0.0, 0.0
    for _ in range(12000):
        robot.step(1.25e-4)
        worst = max(worst, abs(robot.energy_j() - e0))
        ke_max = max(ke_max, _kinetic(robot))
    assert ke_max > 0.5                       # it really swung
    assert worst < 0.005 * ke_max


def test_energy_balance_with_chain_damping_at_the_production_step():
    """At the default 1 ms step with damped chains, energy lost equals the chain dampers'
    work (integrated c * de/dt^2): the balance is kept to 1 % of the largest kinetic energy.
    The knees without friction, damping or play (tests/test_plant_knee.py has those)."""
    robot = _hanging_robot(P.replace(knee=IDEAL_KNEE), muscles_on=False)
    c = robot.chain.damping_nms_rad
    e0, dissipated, worst, ke_max = robot.energy_j(), 0.0, 0.0, 0.0
    dt = P.physics.step_s
    for _ in range(1500):
        robot.step(dt)
        ed = (robot.outer_thigh.angular_velocity + robot.inner_thigh.angular_velocity
              - 2.0 * robot.body.angular_velocity)
        dissipated += c * ed * ed * dt
        worst = max(worst, abs(robot.energy_j() + dissipated - e0))
        ke_max = max(ke_max, _kinetic(robot))
    assert ke_max > 0.5
    assert worst < 0.01 * ke_max


def test_stance_foot_rolls_without_slip_or_bounce():
    """Released from the push state with the valves held, the stance foot rolls: its arc
    centre moves by -radius * (change of shank angle) to 1 mm, and the foot never leaves the
    floor by more than 0.5 mm, for the first 0.3 s of the step."""
    robot = Robot(P, Floor.level(), initial_state(P, "push"))
    shank, r = robot.inner_shank, P.foot.radius_m
    c0, a0 = shank.local_to_world(robot._foot_centre), shank.angle
    for _ in range(300):
        robot.step(P.physics.step_s)
        c = shank.local_to_world(robot._foot_centre)
        assert abs((c.x - c0.x) + r * (shank.angle - a0)) < 1e-3
        assert robot.snapshot().inner_foot_height_m < 5e-4
    assert shank.angle - a0 < -0.1           # it did roll forward (clockwise)


def test_chain_linkage_series_stiffness_slack_and_equal_opposite_torques():
    c = P.chain
    link = ChainLinkage.from_params(P)
    k = 1.0 / (1.0 / c.straight_stiffness_nm_rad + 1.0 / c.crossed_stiffness_nm_rad)
    assert link.stiffness_nm_rad == pytest.approx(k)
    slack = dataclasses.replace(c, straight_slack_rad=0.01, crossed_slack_rad=0.03)
    loose = ChainLinkage.from_params(P.replace(chain=slack))
    assert loose.torque_nm(0.019, 0.0) == 0.0                 # inside +-(0.01+0.03)/2
    assert loose.torque_nm(0.03, 0.0) == pytest.approx(k * 0.01)
    assert loose.torque_nm(-0.03, 0.0) == pytest.approx(-k * 0.01)


def _angular_momentum(robot: Robot) -> float:
    total = 0.0
    for b in (robot.body, robot.outer_thigh, robot.inner_thigh, robot.outer_shank, robot.inner_shank):
        c = b.local_to_world(b.center_of_gravity)
        v = b.velocity
        total += b.moment * b.angular_velocity + b.mass * (c.x * v.y - c.y * v.x)
    return total


def test_chain_and_muscle_torques_are_equal_and_opposite():
    """Floating free without gravity, the chains (body turned 0.05 rad off the bisector) and
    the muscles (FRONT high) act strongly, yet only inside the robot: its angular momentum
    stays what it was (zero) to 1e-3 of the momentum the parts swap. A torque applied to one
    body without its reaction would change it by ~0.1 N m s in every step; the residue the
    pymunk solver leaves with no force element at all is ~5e-5 N m s over this run.)"""
    p = P.replace(physics=dataclasses.replace(P.physics, gravity_m_s2=0.0))
    lp = dataclasses.replace(P.launch_push, stance_leg_rate_rad_s=0.0, swing_leg_rate_rad_s=0.0,
                             swing_knee_flexion_rad=0.0, valves=FRONT)
    robot = Robot(p, Floor.level(), state_from_launch(p, lp, "test"), floor_on=False)
    hip = robot.body.position
    robot.body.angle += 0.05          # turned about its hip pin (pymunk turns about the cog)
    robot.body.position = hip
    robot.sync()                      # the robot reads its bodies once a step: after a hand move too
    assert abs(_angular_momentum(robot)) < 1e-12
    largest = 0.0
    for _ in range(300):
        robot.step(p.physics.step_s)
        largest = max(largest, abs(robot.body.moment * robot.body.angular_velocity))
        assert abs(_angular_momentum(robot)) < 1e-3 * max(largest, 0.1)
    assert largest > 0.01


def test_muscle_spring_preload_end_range_and_pull_only():
    m = MuscleModel.from_params(P)
    f = P.muscle_fit
    # linear spring proportional to pressure in the working range
    assert m.force_n(0.01, 0.0, 0.6) == pytest.approx(f.stiffness_per_mpa_n_m * 0.6 * 0.01)
    assert m.force_n(0.01, 0.0, 0.24) == pytest.approx(0.4 * m.force_n(0.01, 0.0, 0.6))
    # a muscle only pulls
    assert m.force_n(-0.01, -1.0, 0.6) == 0.0
    # beyond maximal extension (leg 0.35 rad from the body) much stiffer and damped
    d_max = f.preload_m + P.muscles.moment_arm_m * P.muscles.leg_to_body_limit_rad
    slope_in = m.force_n(d_max - 0.001, 0.0, 0.6) - m.force_n(d_max - 0.002, 0.0, 0.6)
    slope_out = m.force_n(d_max + 0.002, 0.0, 0.6) - m.force_n(d_max + 0.001, 0.0, 0.6)
    assert slope_out > 3.0 * slope_in
    assert m.force_n(d_max + 0.001, 0.1, 0.6) > m.force_n(d_max + 0.001, 0.0, 0.6)
    assert m.force_n(d_max - 0.001, 0.1, 0.6) == m.force_n(d_max - 0.001, 0.0, 0.6)
    # antagonists at equal pressure balance with the leg along the body
    assert m.torque_nm(0.0, 0.0, 0.42, 0.42) == pytest.approx(0.0)
    # FRONT high pulls the outer legs forward (counter-clockwise in pymunk: positive torque)
    assert m.torque_nm(0.0, 0.0, 0.6, 0.24) > 0.0
    # contraction runs 0 .. extension range between the two stops
    lim = P.muscles.leg_to_body_limit_rad
    assert m.contractions(-lim)[0] == pytest.approx(0.0)
    assert m.contractions(lim)[0] == pytest.approx(P.muscles.extension_range)


def test_pressure_first_order_fill_and_vent_and_latch_delay():
    tau = P.muscle_fit.fill_time_constant_s
    pn = Pneumatics(P, 0)
    assert pn.p_front_mpa == pytest.approx(P.pneumatics.relief_mpa)
    dt, t = 1e-3, 0.0
    pn.set_valves(FRONT | LATCH_OUTER, t)
    n = int(round(tau / dt))
    for _ in range(n):
        pn.step(dt, t)
        t += dt
    lo, hi = P.pneumatics.relief_mpa, P.pneumatics.stage2_mpa
    assert pn.p_front_mpa == pytest.approx(hi - (hi - lo) * math.exp(-n * dt / tau), rel=1e-9)
    assert pn.p_back_mpa == pytest.approx(lo)
    assert pn.outer_cylinder_on and not pn.inner_cylinder_on
    assert pn.latch_strokes_outer == 1 and pn.fills_front == 1
    pn.set_valves(BACK, t)
    for _ in range(10 * n):
        pn.step(dt, t)
        t += dt
    assert pn.p_front_mpa == pytest.approx(lo, abs=1e-4)      # vented to relief, not below
    assert pn.p_back_mpa == pytest.approx(hi, abs=1e-4)
    kinds = [e[1] for e in pn.events]
    assert kinds == ["fill", "latch_release", "vent", "fill", "latch_return"]
    # the cylinder follows its valve only after the delay
    pn2 = Pneumatics(P, 0)
    pn2.set_valves(LATCH_INNER, 0.0)
    steps = int(P.latch.cylinder_delay_s / dt)
    for k in range(steps - 1):
        pn2.step(dt, k * dt)
    assert not pn2.inner_cylinder_on
    pn2.step(dt, (steps - 1) * dt)
    pn2.step(dt, steps * dt)
    assert pn2.inner_cylinder_on


def test_knee_latch_releases_with_its_cylinder_and_catches_at_extension():
    """Hanging, FRONT pulls the outer legs forward; with LATCH_OUTER pressurised the outer knee
    flexes; after the valve closes the latch catches once the knee is back at full extension
    and then holds it straight. The stop is a constraint that acts once it is reached, so the
    knee may overshoot by the travel of one step at the speed it arrived with; beyond that it
    stays within the catch band. A rigid latch (no play: tests/test_plant_knee.py has it)."""
    robot = _hanging_robot(P.replace(knee=IDEAL_KNEE))
    dt = P.physics.step_s
    robot.set_valves(FRONT | LATCH_OUTER)
    flexed = 0.0
    for _ in range(100):
        robot.step(dt)
        flexed = max(flexed, robot.snapshot().outer_knee_rad)
    assert not robot.outer_latched and flexed > 0.05
    robot.set_valves(FRONT)
    arrival_rate = 0.0
    for _ in range(3000):
        arrival_rate = abs(robot.outer_thigh.angular_velocity - robot.outer_shank.angular_velocity)
        robot.step(dt)
        if robot.outer_latched:
            break
    assert robot.outer_latched
    bound = 1.2 * arrival_rate * dt + P.knee.latch_catch_rad
    for _ in range(500):
        robot.step(dt)
        assert abs(robot.snapshot().outer_knee_rad) < bound


@pytest.mark.parametrize("floor,x,y", [
    (Floor.level(0.0), 3.0, 0.0),
    (Floor.steps([1.0, 2.0], [0.02, -0.05]), 1.5, 0.02),
    (Floor.steps([1.0, 2.0], [0.02, -0.05]), 2.5, -0.03),
    (Floor.slope(0.05, start_x_m=0.5), 1.5, math.tan(0.05)),
])
def test_floor_shapes(floor, x, y):
    assert floor.height_at(x) == pytest.approx(y, abs=1e-6)
    assert floor.height_at(0.0) == pytest.approx(0.0)


def test_random_floor_is_seeded_and_bounded():
    a, b, c = Floor.random(3), Floor.random(3), Floor.random(4)
    assert a == b and a != c
    assert max(abs(v) for v in a.y_m) <= 0.005
    assert a.height_at(0.0) == 0.0


def test_push_launch_state_rolls_on_its_stance_foot_with_the_body_on_the_bisector():
    """The launch state: stance (inner) foot on the floor at x = 0 with its contact point at
    rest (rolling), the body on the bisector, angles in the documented forward-positive sense."""
    lp = P.launch_push
    robot = Robot(P, Floor.level(), initial_state(P, "push"))
    s = robot.snapshot()
    assert s.inner_foot_x_m == pytest.approx(0.0, abs=1e-9)
    assert s.inner_foot_height_m == pytest.approx(0.0, abs=1e-9)
    assert s.outer_foot_height_m > -1e-3
    assert s.inner_leg_angle_rad == pytest.approx(lp.stance_leg_angle_rad)
    assert s.outer_leg_angle_rad == pytest.approx(lp.swing_leg_angle_rad)
    assert s.interleg_rad == pytest.approx(s.inner_leg_angle_rad - s.outer_leg_angle_rad)
    assert s.bisection_error_rad == pytest.approx(0.0, abs=1e-12)
    assert s.body_angle_rad == pytest.approx(0.5 * (s.inner_leg_angle_rad + s.outer_leg_angle_rad))
    assert s.body_rate_rad_s == pytest.approx(0.5 * (lp.stance_leg_rate_rad_s + lp.swing_leg_rate_rad_s))
    assert robot.joint_angles_rad()[0] == pytest.approx(s.interleg_rad)
    # contact point of the rolling foot at rest; the hip moves forward
    shank = robot.inner_shank
    v = shank.velocity_at_world_point((s.inner_foot_x_m, s.inner_foot_y_m))
    assert math.hypot(v.x, v.y) < 1e-9
    assert s.hip_vx_m_s > 0.3
    assert (s.p_front_mpa, s.p_back_mpa) == (lp.p_front_mpa, lp.p_back_mpa)
