"""Max as a pymunk model: body, outer and inner thigh and shank, arc feet, knees, latches,
chain-driven bisecting hip and hip muscles, on a floor.

Conventions (docs/plant.md): x forward (the robot walks to +x), y up. Pymunk's own angles are
counter-clockwise; everything this module reports uses one sense of rotation, clockwise =
forward positive: body pitch (0 upright, + leaning forward), thigh angles (0 hanging, + with
the knee ahead of the hip and the foot behind), their rates, the gyro's rate. Knee angles are
flexion, >= 0, 0 at the hyperextension stop. The interleg angle is inner minus outer leg.

`step(dt_s)` applies the muscle and chain torques as explicit force elements, advances the
pneumatics, takes one pymunk step and reads the five bodies' poses and rates back once
(`state`, see `STATE_FIELDS`); every reader of this step (the force elements of the next one, the
latches, the sensors, the truth row) takes its figures from that read. After moving bodies by
hand, call `sync()` so that `state` sees it.

`sync` and the torques go through Chipmunk's own accessors (pymunk's private cffi layer), as
does the native loop (sim/loop/native.py, which steps this robot's space from C); measured
here (docs/architecture.md, "The hot loop"): the twenty figures by
`pymunk.batch.get_space_bodies` cost 2.35 us a step against 2.0 us by 15 accessor calls;
pymunk's public `Body.torque` setter 0.61 us a call against 0.21 us, and a
`pymunk.batch.set_space_bodies` of the torques 2.1 us; the feet's contact impulses by
`pymunk.batch.get_space_arbiters` 2.4 us against the post-solve callbacks' ~1.5 us.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib as _cp

from maxloop.sim.plant.chain import ChainLinkage
from maxloop.sim.plant.floor import FLOOR_COLLISION_TYPE, Floor
from maxloop.sim.plant.geometry import FootGeometry, bisection_error_rad
from maxloop.sim.plant.knee import add_knee_dissipation, latched_min_rad
from maxloop.sim.plant.state import BodyState, InitialState
from maxloop.sim.plant.muscle import MuscleModel
from maxloop.sim.plant.params import MaxParams
from maxloop.sim.plant.pneumatics import Pneumatics

FOOT_OUTER_COLLISION_TYPE = 2
FOOT_INNER_COLLISION_TYPE = 3
ROBOT_GROUP = 1
# Collision segments along the body and the thighs (radius; distance of their hip end from
# the hip), so that a fallen robot's links rest on the floor. The robot's own shapes share one
# group and never collide with each other. Model geometry, not a published figure.
LINK_SHAPE_RADIUS_M = 0.01
LINK_SHAPE_HIP_GAP_M = 0.05

# `Robot.state`, read once a step: pymunk's angle `_a` (counter-clockwise, rad) and angular
# velocity `_w` (rad/s) of every body, and the origin position `_x`, `_y` (m) of the body (the
# hip) and of the shanks (the knees); the thighs' origins are the hip too.
STATE_FIELDS = ("body_a", "body_x", "body_y", "body_w", "outer_thigh_a", "outer_thigh_w",
                "inner_thigh_a", "inner_thigh_w", "outer_shank_a", "outer_shank_x",
                "outer_shank_y", "outer_shank_w", "inner_shank_a", "inner_shank_x",
                "inner_shank_y", "inner_shank_w")
(BODY_A, BODY_X, BODY_Y, BODY_W, OUTER_THIGH_A, OUTER_THIGH_W, INNER_THIGH_A, INNER_THIGH_W,
 OUTER_SHANK_A, OUTER_SHANK_X, OUTER_SHANK_Y, OUTER_SHANK_W, INNER_SHANK_A, INNER_SHANK_X,
 INNER_SHANK_Y, INNER_SHANK_W) = range(len(STATE_FIELDS))
# `Robot.truth_row()`: what the plant hands the truth trace after each step (sim/loop/trace.py).
TRUTH_ROW = (("t_s",) + STATE_FIELDS
             + ("outer_force_n", "inner_force_n", "p_front_mpa", "p_back_mpa",
                "outer_latched", "inner_latched"))


@dataclass(frozen=True)
class Snapshot:
    """The state metrics need. Absolute angles clockwise = forward positive (docs/plant.md)."""
    t_s: float
    hip_x_m: float
    hip_y_m: float
    hip_height_m: float            # above the floor straight below the hip
    hip_vx_m_s: float
    body_angle_rad: float          # pitch, 0 upright, forward positive
    body_rate_rad_s: float         # forward positive (what the gyro senses)
    outer_leg_angle_rad: float     # thigh, 0 hanging, forward positive (knee ahead of hip)
    inner_leg_angle_rad: float
    outer_leg_rate_rad_s: float
    inner_leg_rate_rad_s: float
    interleg_rad: float            # inner minus outer leg angle (the hip encoder's angle)
    outer_knee_rad: float          # flexion >= 0, 0 at the hyperextension stop
    inner_knee_rad: float
    outer_foot_x_m: float          # lowest point of the foot arc
    outer_foot_y_m: float
    inner_foot_x_m: float
    inner_foot_y_m: float
    outer_foot_height_m: float     # lowest point above the floor straight below it
    inner_foot_height_m: float
    outer_force_n: float           # contact normal force on the floor
    inner_force_n: float
    bisection_error_rad: float     # body pitch minus the legs' bisector (forward positive)
    chain_torque_nm: float
    p_front_mpa: float
    p_back_mpa: float
    outer_latched: bool
    inner_latched: bool
    valves: int


class Robot:
    """The plant. See module text for conventions; docs/plant.md for the physics."""

    def __init__(self, params: MaxParams, floor: Floor, state: InitialState, *,
                 muscles_on: bool = True, chain_on: bool = True, floor_on: bool = True) -> None:
        p = self.params = params
        self.floor = floor
        self.t_s = 0.0
        self.muscles_on, self.chain_on = muscles_on, chain_on
        space = self.space = pymunk.Space()
        space.gravity = (0.0, -p.physics.gravity_m_s2)
        space.iterations = p.physics.solver_iterations
        space.collision_slop = p.physics.collision_slop_m
        self._r_foot = p.foot.radius_m
        lt, ls = p.thigh.length_m, p.shank.length_m
        flt = pymunk.ShapeFilter(group=ROBOT_GROUP)
        fr, el = p.contact.friction, p.contact.elasticity

        def make(mass, inertia, cog, st: BodyState) -> pymunk.Body:
            b = pymunk.Body(mass, inertia)
            b.center_of_gravity = cog
            b.angle = st.angle_rad          # before position: pymunk turns about the cog
            b.position = (st.x_m, st.y_m)
            cx, cy = cog
            c, s = math.cos(st.angle_rad), math.sin(st.angle_rad)
            rx, ry = c * cx - s * cy, s * cx + c * cy       # cog offset in the world
            b.velocity = (st.vx_m_s - st.rate_rad_s * ry, st.vy_m_s + st.rate_rad_s * rx)
            b.angular_velocity = st.rate_rad_s
            space.add(b)
            return b

        def link_shape(b: pymunk.Body, a, bpt) -> None:
            seg = pymunk.Segment(b, a, bpt, LINK_SHAPE_RADIUS_M)
            seg.filter, seg.friction, seg.elasticity = flt, fr, el
            space.add(seg)

        bd, th, sh = p.body, p.thigh, p.shank
        self.body = make(bd.mass_kg, bd.inertia_kgm2, (bd.com_forward_m, bd.com_above_hip_m), state.body)
        link_shape(self.body, (0.0, LINK_SHAPE_HIP_GAP_M), (0.0, bd.length_m))
        self.outer_thigh = make(th.mass_kg, th.inertia_kgm2, (th.com_forward_m, -th.com_below_hip_m), state.outer_thigh)
        self.inner_thigh = make(th.mass_kg, th.inertia_kgm2, (th.com_forward_m, -th.com_below_hip_m), state.inner_thigh)
        self.outer_shank = make(sh.mass_kg, sh.inertia_kgm2, (sh.com_forward_m, -sh.com_below_knee_m), state.outer_shank)
        self.inner_shank = make(sh.mass_kg, sh.inertia_kgm2, (sh.com_forward_m, -sh.com_below_knee_m), state.inner_shank)
        for thigh in (self.outer_thigh, self.inner_thigh):
            link_shape(thigh, (0.0, -LINK_SHAPE_HIP_GAP_M), (0.0, -lt))
        self._foot_centre = (p.foot.forward_offset_m, -(ls - p.foot.radius_m))
        self.feet = FootGeometry.of(p)
        self._arc_half = p.foot_arc.half_angle_rad
        self.outer_foot = self._foot(self.outer_shank, FOOT_OUTER_COLLISION_TYPE, flt, fr, el)
        self.inner_foot = self._foot(self.inner_shank, FOOT_INNER_COLLISION_TYPE, flt, fr, el)

        hip = self.body.position
        space.add(pymunk.PivotJoint(self.body, self.outer_thigh, hip),
                  pymunk.PivotJoint(self.body, self.inner_thigh, hip))
        for thigh, shank in ((self.outer_thigh, self.outer_shank), (self.inner_thigh, self.inner_shank)):
            space.add(pymunk.PivotJoint(thigh, shank, thigh.local_to_world((0.0, -lt))))
        # knee: shank.angle - thigh.angle = -flexion in [-max_flexion, 0]; latched: [-play, 0]
        self._max_flex = p.knee.max_flexion_rad
        self._catch = p.knee.latch_catch_rad
        self._latched_min = latched_min_rad(p.knee)
        self.outer_knee = pymunk.RotaryLimitJoint(self.outer_thigh, self.outer_shank, -self._max_flex, 0.0)
        self.inner_knee = pymunk.RotaryLimitJoint(self.inner_thigh, self.inner_shank, -self._max_flex, 0.0)
        space.add(self.outer_knee, self.inner_knee)
        self.knee_dissipation = add_knee_dissipation(
            space, p.knee, ((self.outer_thigh, self.outer_shank), (self.inner_thigh, self.inner_shank)))
        self.outer_latched = self.inner_latched = False
        if state.outer_knee_latched:
            self._latch(self.outer_knee, True)
            self.outer_latched = True
        if state.inner_knee_latched:
            self._latch(self.inner_knee, True)
            self.inner_latched = True

        self.floor_segments = floor.add_to(space, fr, el) if floor_on else []
        self.muscle = MuscleModel.from_params(p)
        self.chain = ChainLinkage.from_params(p)
        self.pneumatics = Pneumatics(p, state.valves, state.p_front_mpa, state.p_back_mpa)
        # the force elements' torques over the last step: muscles on the outer legs, chain T
        self.muscle_torque_nm = self.chain_torque_nm = 0.0
        # foot contact impulses, summed by pymunk's post-solve callbacks during each step
        self._impulse = [0.0, 0.0]
        self.foot_forces_n = (0.0, 0.0)        # (outer, inner) N over the last step
        space.on_collision(FOOT_OUTER_COLLISION_TYPE, FLOOR_COLLISION_TYPE,
                           post_solve=self._post_solve, data=0)
        space.on_collision(FOOT_INNER_COLLISION_TYPE, FLOOR_COLLISION_TYPE,
                           post_solve=self._post_solve, data=1)
        # raw Chipmunk handles (body, outer thigh, inner thigh, outer shank, inner shank) for
        # per-step reads, here and in the co-simulation's truth record: pymunk's properties
        # wrap the same calls but build a Python object per read
        self.chipmunk_bodies = (self.body._body, self.outer_thigh._body, self.inner_thigh._body,
                                self.outer_shank._body, self.inner_shank._body)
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

    def _foot(self, shank, ctype, flt, fr, el) -> pymunk.Poly:
        """The arc foot: a convex polygon of arc_vertices points on the arc and its chord.

        Only an arc of +-half_angle about the shank axis exists: knee flexion turns it away
        from the floor, which is what gives the swing foot its clearance."""
        cx, cy = self._foot_centre
        h, n, r = self._arc_half, self.params.foot_arc.vertices, self._r_foot
        pts = [(cx + r * math.cos(-0.5 * math.pi - h + 2.0 * h * k / (n - 1)),
                cy + r * math.sin(-0.5 * math.pi - h + 2.0 * h * k / (n - 1))) for k in range(n)]
        c = pymunk.Poly(shank, pts)
        c.filter, c.friction, c.elasticity, c.collision_type = flt, fr, el, ctype
        self.space.add(c)
        return c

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
        # (with their play, sim/plant/knee.py)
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

    # ---- what sensors and metrics read --------------------------------------------------
    def joint_angles_rad(self) -> tuple[float, float, float]:
        """(hip interleg = inner minus outer leg angle, inner knee flexion, outer knee flexion).

        Leg angles forward (clockwise) positive, so interleg = outer pymunk angle - inner."""
        st = self.state
        oa, ia = st[OUTER_THIGH_A], st[INNER_THIGH_A]
        return oa - ia, ia - st[INNER_SHANK_A], oa - st[OUTER_SHANK_A]

    def body_rate_rad_s(self) -> float:
        """Upper-body pitch rate, forward positive."""
        return -self.state[BODY_W]

    def foot_normal_force_n(self) -> tuple[float, float]:
        """(outer, inner) normal contact force of each foot on the floor in the last step, N."""
        return self.foot_forces_n

    def truth_row(self) -> tuple:
        """This step's figures for the truth trace, named by TRUTH_ROW."""
        pn = self.pneumatics
        return ((self.t_s,) + self.state + self.foot_forces_n
                + (pn.p_front_mpa, pn.p_back_mpa, self.outer_latched, self.inner_latched))

    def muscle_contractions(self) -> tuple[float, float]:
        """(FRONT, BACK) muscle contraction, 0 at maximal extension (sim/plant/muscle.py)."""
        return self.muscle.contractions(self.outer_thigh.angle - self.body.angle)

    def bisection_error_rad(self) -> float:
        """Body pitch minus the pitch of the legs' bisector (forward positive)."""
        st = self.state
        return bisection_error_rad(st[BODY_A], st[OUTER_THIGH_A], st[INNER_THIGH_A])

    def foot_points(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Lowest point of each foot arc in the world, (outer, inner)."""
        st = self.state
        x, y = self.feet.lowest_points(np.array((st[OUTER_SHANK_X], st[INNER_SHANK_X])),
                                       np.array((st[OUTER_SHANK_Y], st[INNER_SHANK_Y])),
                                       np.array((st[OUTER_SHANK_A], st[INNER_SHANK_A])))
        return (float(x[0]), float(y[0])), (float(x[1]), float(y[1]))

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

    def snapshot(self) -> Snapshot:
        b, o, i = self.body, self.outer_thigh, self.inner_thigh
        (ox, oy), (ix, iy) = self.foot_points()
        fl, pn = self.floor, self.pneumatics
        hip = b.position
        ba, oa, ia = b.angle, o.angle, i.angle
        bv, ov, iv = b.angular_velocity, o.angular_velocity, i.angular_velocity
        fo, fi = self.foot_normal_force_n()
        e = oa + ia - 2.0 * ba
        return Snapshot(
            t_s=self.t_s, hip_x_m=hip.x, hip_y_m=hip.y, hip_height_m=hip.y - fl.height_at(hip.x),
            hip_vx_m_s=o.velocity_at_local_point((0.0, 0.0)).x,
            body_angle_rad=-ba, body_rate_rad_s=-bv,
            outer_leg_angle_rad=-oa, inner_leg_angle_rad=-ia,
            outer_leg_rate_rad_s=-ov, inner_leg_rate_rad_s=-iv,
            interleg_rad=oa - ia,
            outer_knee_rad=oa - self.outer_shank.angle,
            inner_knee_rad=ia - self.inner_shank.angle,
            outer_foot_x_m=ox, outer_foot_y_m=oy, inner_foot_x_m=ix, inner_foot_y_m=iy,
            outer_foot_height_m=oy - fl.height_at(ox), inner_foot_height_m=iy - fl.height_at(ix),
            outer_force_n=fo, inner_force_n=fi,
            bisection_error_rad=0.5 * e,
            chain_torque_nm=self.chain.torque_nm(e, ov + iv - 2.0 * bv),
            p_front_mpa=pn.p_front_mpa, p_back_mpa=pn.p_back_mpa,
            outer_latched=self.outer_latched, inner_latched=self.inner_latched,
            valves=pn.valves)
