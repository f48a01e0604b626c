"""Max as a pymunk model: body, outer and inner thigh and shank, arc feet, knees, latches,
chain-driven bisecting hip and hip muscles, on a floor.

Conventions (docs/plant.md): x forward (the robot walks to +x), y up. Pymunk's own angles are
counter-clockwise; everything this module reports uses one sense of rotation, clockwise =
forward positive: body pitch (0 upright, + leaning forward), thigh angles (0 hanging, + with
the knee ahead of the hip and the foot behind), their rates, the gyro's rate. Knee angles are
flexion, >= 0, 0 at the hyperextension stop. The interleg angle is inner minus outer leg.

The walk's state lives in the engine's struct (sim/native/native.h), which the robot
allocates: it builds the pymunk space, writes the parameters and the initial state into the
struct once, and reads the state back through views (`state`, see `STATE_FIELDS`, `t_s`,
the foot forces, the latches, the torques). `step(dt_s)` is the engine's plant step
(sim/native/loop.c `ml_plant_step`: force elements, pneumatics, one Chipmunk step, the
bodies read back, latches); its oracle is tests/oracle/robot.py. After moving bodies by hand,
call `sync()` so that `state` sees it.

The engine steps pymunk's own space through Chipmunk's functions and handles (pymunk's private
cffi layer, for their addresses: pymunk's public API has no C-level handle); its contact
impulses come from post-solve callbacks in C on the feet's collision handlers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi as _cp_ffi
from pymunk._chipmunk_cffi import lib as _cp

from maxloop.sim.plant.chain import ChainLinkage
from maxloop.sim.plant.engine import address, ffi, library, new_loop, ref, set_function
from maxloop.sim.plant.floor import FLOOR_COLLISION_TYPE, Floor
from maxloop.sim.plant.geometry import FootGeometry, bisection_error_rad
from maxloop.sim.plant.knee import add_knee_dissipation, catches_below_rad, knee_dissipators, latched_min_rad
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
# what the plant hands the truth trace after each step (sim/loop/trace.py; loop.c `record`)
TRUTH_ROW = (("t_s",) + STATE_FIELDS
             + ("outer_force_n", "inner_force_n", "p_front_mpa", "p_back_mpa",
                "outer_latched", "inner_latched"))
# the Chipmunk function behind each field of native.h's ml_chipmunk
CHIPMUNK_FUNCTIONS = {
    "space_step": "cpSpaceStep", "body_angle": "cpBodyGetAngle", "body_position": "cpBodyGetPosition",
    "body_angular_velocity": "cpBodyGetAngularVelocity", "body_set_torque": "cpBodySetTorque",
    "rotary_limit_set_min": "cpRotaryLimitJointSetMin", "arbiter_total_impulse": "cpArbiterTotalImpulse",
    "arbiter_normal": "cpArbiterGetNormal", "body_apply_impulse_at_world_point": "cpBodyApplyImpulseAtWorldPoint",
    "body_local_to_world": "cpBodyLocalToWorld", "body_center_of_gravity": "cpBodyGetCenterOfGravity",
    "body_velocity": "cpBodyGetVelocity", "constraint_impulse": "cpConstraintGetImpulse"}


def _cp_address(cdata) -> int:
    return int(_cp_ffi.cast("uintptr_t", cdata))


def _void(address_: int):
    return ffi.cast("void *", address_)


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
        self.lib = library()
        m = self.m = new_loop()          # the walk's state (sim/native/native.h)
        m.t_s = 0.0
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
        self._catch = catches_below_rad(p.knee)
        self._latched_min = latched_min_rad(p.knee)
        self.outer_knee = pymunk.RotaryLimitJoint(self.outer_thigh, self.outer_shank, -self._max_flex, 0.0)
        self.inner_knee = pymunk.RotaryLimitJoint(self.inner_thigh, self.inner_shank, -self._max_flex, 0.0)
        space.add(self.outer_knee, self.inner_knee)
        m.max_flexion_rad, m.latch_catches_below_rad, m.latch_play_rad = self._max_flex, self._catch, p.knee.latch_play_rad
        self.knee_dissipation = add_knee_dissipation(
            space, p.knee, ((self.outer_thigh, self.outer_shank), (self.inner_thigh, self.inner_shank)))
        # (outer, inner) knee's (friction, damping) constraint or None
        self.knee_dissipators = tuple(knee_dissipators(self.knee_dissipation, thigh)
                                      for thigh in (self.outer_thigh, self.inner_thigh))
        if state.outer_knee_latched:
            self._latch(self.outer_knee, True)
            m.outer_latched = 1
        if state.inner_knee_latched:
            self._latch(self.inner_knee, True)
            m.inner_latched = 1
        self.floor_segments = floor.add_to(space, fr, el) if floor_on else []
        mu, c_mu = MuscleModel.from_params(p), m.muscle
        self.muscle = mu
        for name in ("arm_m", "limit_rad", "stiffness_per_mpa_n_m", "end_stiffness_n_m", "preload_m",
                     "end_damping_n_s_m", "force_zero_mpa"):
            setattr(c_mu, name, getattr(mu, name))
        c_mu.on = muscles_on
        ch = ChainLinkage.from_params(p)
        m.chain.stiffness_nm_rad, m.chain.damping_nms_rad, m.chain.half_slack_rad = (
            ch.stiffness_nm_rad, ch.damping_nms_rad, ch.half_slack_rad)
        m.chain.on = chain_on
        self.pneumatics = Pneumatics(p, m, state.valves, state.p_front_mpa, state.p_back_mpa)
        # raw Chipmunk handles (body, outer thigh, inner thigh, outer shank, inner shank)
        self.chipmunk_bodies = (self.body._body, self.outer_thigh._body, self.inner_thigh._body,
                                self.outer_shank._body, self.inner_shank._body)
        for field, name in CHIPMUNK_FUNCTIONS.items():
            set_function(m.cp, field, _cp_address(_cp_ffi.addressof(_cp, name)))
        m.space = _void(_cp_address(space._space))
        for j, body in enumerate(self.chipmunk_bodies):
            m.bodies[j] = _void(_cp_address(body))
        for j, knee in enumerate((self.outer_knee, self.inner_knee)):
            m.knees[j] = _void(_cp_address(knee._constraint))
        for j, (friction, damping) in enumerate(self.knee_dissipators):
            if friction is not None:
                m.knee_friction[j] = _void(_cp_address(friction._constraint))
            if damping is not None:
                m.knee_damping[j] = _void(_cp_address(damping._constraint))
        # the bodies' masses and moments for the plant's energy (sim/native/dissipation.c)
        d = m.dissipation
        for j, body in enumerate((self.body, self.outer_thigh, self.inner_thigh, self.outer_shank, self.inner_shank)):
            d.mass_kg[j], d.moment_kg_m2[j] = body.mass, body.moment
        d.gravity_m_s2 = p.physics.gravity_m_s2
        # the feet's contact impulses, summed in each step by the engine's post-solve callback
        post_solve = _cp_ffi.cast("cpCollisionPostSolveFunc", address(self.lib.ml_loop_post_solve))
        self._handlers = []
        for foot, ctype in enumerate((FOOT_OUTER_COLLISION_TYPE, FOOT_INNER_COLLISION_TYPE)):
            sink = m.sinks[foot]
            sink.loop, sink.foot = m, foot
            h = _cp.cpSpaceAddCollisionHandler(space._space, ctype, FLOOR_COLLISION_TYPE)
            h.postSolveFunc, h.userData = post_solve, _cp_ffi.cast("void *", address(ref(sink)))
            self._handlers.append(h)
        self.sync()

    # ---- views of the engine's state ------------------------------------------------------
    t_s = property(lambda self: self.m.t_s, doc="the plant's time, s")
    state = property(lambda self: tuple(self.m.state), doc="STATE_FIELDS after the last step")
    foot_forces_n = property(lambda self: (self.m.forces_n[0], self.m.forces_n[1]),
                             doc="(outer, inner) N over the last step")
    outer_latched = property(lambda self: bool(self.m.outer_latched))
    inner_latched = property(lambda self: bool(self.m.inner_latched))
    muscle_torque_nm = property(lambda self: self.m.muscle_torque_nm,
                                doc="the muscles' torque on the outer legs over the last step")
    chain_torque_nm = property(lambda self: self.m.chain_torque_nm, doc="the chains' T over the last step")

    @property
    def chain(self) -> ChainLinkage:
        """The chains' parameters as the engine has them now (a fault can wear them)."""
        c = self.m.chain
        return ChainLinkage(c.stiffness_nm_rad, c.damping_nms_rad, c.half_slack_rad)

    def sync(self) -> tuple[float, ...]:
        """Read every body's angle, rate and (hip, knees) position into `state` (STATE_FIELDS)."""
        self.lib.ml_loop_read_bodies(self.m)
        return self.state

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

    def _latch(self, knee: pymunk.RotaryLimitJoint, on: bool) -> None:
        knee.min = self._latched_min if on else -self._max_flex

    # ---- inputs and the step ------------------------------------------------------------
    def set_valves(self, valves_bitmask: int) -> None:
        self.pneumatics.set_valves(valves_bitmask, self.m.t_s)

    def step(self, dt_s: float) -> tuple[float, ...]:
        """The engine's plant step of dt_s (<= 1 ms): force elements, pneumatics, one pymunk
        step, the bodies read back, latches. Returns the new `state`."""
        m = self.m
        m.dt_s = dt_s
        self.pneumatics.use_step(dt_s)
        if self.pneumatics.room < 8:         # a step adds at most ML_EVENTS_PER_STEP events
            self.pneumatics.drain()
        self.lib.ml_plant_step(m)
        return self.state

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
        return self.lib.ml_plant_energy_j(self.m)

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
            chain_torque_nm=self.lib.ml_chain_torque_nm(ref(self.m.chain), e, ov + iv - 2.0 * bv),
            p_front_mpa=pn.p_front_mpa, p_back_mpa=pn.p_back_mpa,
            outer_latched=self.outer_latched, inner_latched=self.inner_latched,
            valves=pn.valves)
