"""The oracle of the engine's plant step (sim/native/loop.c `ml_plant_step`, force_elements.c,
pneumatics.c): the robot as the Python loop stepped it, step by step.

The pymunk model (bodies, shapes, joints, floor; its conventions in sim/plant/robot.py's module
text) is the product's, built by sim/plant/robot.py's Robot; this class takes its space and
bodies, gives the feet's collision handlers pymunk's own post-solve callbacks in Python
instead of the engine's, and steps it in Python: `step(dt_s)` applies the muscle and chain
torques as explicit force elements, advances the pneumatics, takes one pymunk step and reads
the five bodies' poses and rates back once (`state`), then the latches.
"""
from __future__ import annotations

import pymunk
from pymunk._chipmunk_cffi import lib as _cp

from maxloop.sim.plant import robot as product
from maxloop.sim.plant.floor import FLOOR_COLLISION_TYPE, Floor
from maxloop.sim.plant.knee import catches_below_rad, latched_min_rad
from maxloop.sim.plant.params import MaxParams
from maxloop.sim.plant.robot import (FOOT_INNER_COLLISION_TYPE, FOOT_OUTER_COLLISION_TYPE, INNER_SHANK_A,
                                     INNER_THIGH_A, OUTER_SHANK_A, OUTER_THIGH_A)
from maxloop.sim.plant.state import InitialState
from oracle.chain import ChainLinkage
from oracle.muscle import MuscleModel
from oracle.pneumatics import Pneumatics


class Robot:
    """The plant, stepped in Python (see the module text)."""

    def __init__(self, params: MaxParams, floor: Floor, state: InitialState, *,
                 muscles_on: bool = True, chain_on: bool = True, floor_on: bool = True) -> None:
        built = self._built = product.Robot(params, floor, state, muscles_on=muscles_on, chain_on=chain_on,
                                            floor_on=floor_on)
        self.params, self.floor, self.space, self.feet = params, floor, built.space, built.feet
        self.body, self.outer_thigh, self.inner_thigh = built.body, built.outer_thigh, built.inner_thigh
        self.outer_shank, self.inner_shank = built.outer_shank, built.inner_shank
        self.outer_knee, self.inner_knee = built.outer_knee, built.inner_knee
        self.knee_dissipators = built.knee_dissipators      # the knees' friction and damping
        self.chipmunk_bodies = built.chipmunk_bodies
        self._max_flex, self._catch = params.knee.max_flexion_rad, catches_below_rad(params.knee)
        self._latched_min = latched_min_rad(params.knee)     # the latch's play (sim/plant/knee.py)
        self.t_s = 0.0
        self.muscles_on, self.chain_on = muscles_on, chain_on
        self.outer_latched, self.inner_latched = state.outer_knee_latched, state.inner_knee_latched
        self.muscle = MuscleModel.from_params(params)
        self.chain = ChainLinkage.from_params(params)
        self.pneumatics = Pneumatics(params, state.valves, state.p_front_mpa, state.p_back_mpa)
        # the force elements' torques over the last step: muscles on the outer legs, chain T
        self.muscle_torque_nm = self.chain_torque_nm = 0.0
        # foot contact impulses, summed by pymunk's post-solve callbacks during each step
        self._impulse = [0.0, 0.0]
        self.foot_forces_n = (0.0, 0.0)        # (outer, inner) N over the last step
        self.space.on_collision(FOOT_OUTER_COLLISION_TYPE, FLOOR_COLLISION_TYPE,
                                post_solve=self._post_solve, data=0)
        self.space.on_collision(FOOT_INNER_COLLISION_TYPE, FLOOR_COLLISION_TYPE,
                                post_solve=self._post_solve, data=1)
        self.state: tuple[float, ...] = ()
        self.sync()

    def sync(self) -> tuple[float, ...]:
        """Read every body's angle, rate and (hip, knees) position into `state` (STATE_FIELDS)."""
        get_a, get_p, get_w = _cp.cpBodyGetAngle, _cp.cpBodyGetPosition, _cp.cpBodyGetAngularVelocity
        b, o, i, os_, is_ = self.chipmunk_bodies
        pb, pos, pis = get_p(b), get_p(os_), get_p(is_)
        self.state = state = (get_a(b), pb.x, pb.y, get_w(b), get_a(o), get_w(o), get_a(i), get_w(i),
                              get_a(os_), pos.x, pos.y, get_w(os_), get_a(is_), pis.x, pis.y, get_w(is_))
        return state

    def _post_solve(self, arb: pymunk.Arbiter, space: pymunk.Space, which: int) -> None:
        imp, n = arb.total_impulse, arb.normal
        self._impulse[which] += abs(imp.x * n.x + imp.y * n.y)

    def _latch(self, knee: pymunk.RotaryLimitJoint, on: bool) -> None:
        knee.min = self._latched_min if on else -self._max_flex

    # ---- inputs and the step ------------------------------------------------------------
    def set_valves(self, valves_bitmask: int) -> None:
        self.pneumatics.set_valves(valves_bitmask, self.t_s)

    def step(self, dt_s: float) -> tuple[float, ...]:
        """Force elements, pneumatics, one pymunk step of dt_s (<= 1 ms), the bodies read
        back, latches. Returns the new `state`."""
        pb, po, pi, _, _ = self.chipmunk_bodies
        set_t = _cp.cpBodySetTorque
        pa, _, _, pv, oa, ov, ia, iv = self.state[:8]
        pn = self.pneumatics
        pn.step(dt_s, self.t_s)
        tm = self.muscle.torque_nm(oa - pa, ov - pv, pn.p_front_mpa, pn.p_back_mpa) if self.muscles_on else 0.0
        tc = self.chain.torque_nm(oa + ia - 2.0 * pa, ov + iv - 2.0 * pv) if self.chain_on else 0.0
        set_t(po, tm - tc)
        set_t(pi, -tc)
        set_t(pb, 2.0 * tc - tm)
        self.muscle_torque_nm, self.chain_torque_nm = tm, tc    # held for the step (sim/studies/dissipation.py)
        imp = self._impulse
        imp[0] = imp[1] = 0.0
        self.space.step(dt_s)
        self.t_s += dt_s
        self.foot_forces_n = (imp[0] / dt_s, imp[1] / dt_s)   # read by the sensors and the trace
        state = self.sync()
        # knee latches: released while the cylinder is pressurised, catch at full extension
        if self.outer_latched:
            if pn.outer_cylinder_on:
                self.outer_knee.min = -self._max_flex
                self.outer_latched = False
        elif not pn.outer_cylinder_on and state[OUTER_THIGH_A] - state[OUTER_SHANK_A] < self._catch:
            self.outer_knee.min = self._latched_min
            self.outer_latched = True
        if self.inner_latched:
            if pn.inner_cylinder_on:
                self.inner_knee.min = -self._max_flex
                self.inner_latched = False
        elif not pn.inner_cylinder_on and state[INNER_THIGH_A] - state[INNER_SHANK_A] < self._catch:
            self.inner_knee.min = self._latched_min
            self.inner_latched = True
        return state

    # ---- what sensors and metrics read: the product's readings of a state ---------------
    joint_angles_rad = product.Robot.joint_angles_rad
    body_rate_rad_s = product.Robot.body_rate_rad_s
    foot_normal_force_n = product.Robot.foot_normal_force_n
    muscle_contractions = product.Robot.muscle_contractions
    foot_points = product.Robot.foot_points

    def truth_row(self) -> tuple:
        """This step's figures for the truth trace, named by TRUTH_ROW."""
        pn = self.pneumatics
        return ((self.t_s,) + self.state + self.foot_forces_n
                + (pn.p_front_mpa, pn.p_back_mpa, self.outer_latched, self.inner_latched))

    def energy_j(self) -> float:
        """Kinetic + gravitational + chain elastic energy (muscle springs excluded)."""
        g = self.params.physics.gravity_m_s2
        e = 0.0
        for bd in (self.body, self.outer_thigh, self.inner_thigh, self.outer_shank, self.inner_shank):
            v = bd.velocity
            e += 0.5 * bd.mass * (v.x * v.x + v.y * v.y) + 0.5 * bd.moment * bd.angular_velocity ** 2
            e += bd.mass * g * bd.local_to_world(bd.center_of_gravity).y
        if self.chain_on:
            e += self.chain.energy_j(self.outer_thigh.angle + self.inner_thigh.angle - 2.0 * self.body.angle)
        return e
