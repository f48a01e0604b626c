"""Initial states: a manual push near the limit cycle, or standing with the legs almost parallel.

The `InitialState` (sim/plant/state.py) built here gives every body's pose and velocity with the stance foot rolling (its
contact point at rest) on a level floor at height 0 at x = 0, straight latched stance knee,
and the body on the bisector of the legs. The launch figures in the TOML are forward
(clockwise) positive like everything the plant reports; `BodyState` holds pymunk's own
counter-clockwise angles (docs/plant.md).
"""
from __future__ import annotations

import dataclasses
import math
from maxloop.sim.plant.knee import catches_below_rad
from maxloop.sim.plant.params import LaunchParams, MaxParams
from maxloop.sim.plant.state import BodyState, InitialState


def _rot(a: float, x: float, y: float) -> tuple[float, float]:
    c, s = math.cos(a), math.sin(a)
    return c * x - s * y, s * x + c * y


def state_from_launch(p: MaxParams, lp: LaunchParams, kind: str) -> InitialState:
    lt, ls, r, f = p.thigh.length_m, p.shank.length_m, p.foot.radius_m, p.foot.forward_offset_m
    # launch figures are forward (clockwise) positive; pymunk angles counter-clockwise
    th_s, th_w = -lp.stance_leg_angle_rad, -lp.swing_leg_angle_rad
    w_s, w_w = -lp.stance_leg_rate_rad_s, -lp.swing_leg_rate_rad_s
    # stance foot: circle centre at shank-local (f, -(ls - r)) below the knee; contact at x = 0
    cx, cy = _rot(th_s, f, -(lt + ls - r))          # foot centre relative to the hip
    hip_x, hip_y = -cx, r - cy                       # centre straight above the contact (0, 0)
    # rolling: velocity of point q is w x (q - contact)
    def v_about_contact(w: float, qx: float, qy: float) -> tuple[float, float]:
        return -w * qy, w * qx

    hvx, hvy = v_about_contact(w_s, hip_x, hip_y)
    kx, ky = _rot(th_s, 0.0, -lt)
    st_knee = (hip_x + kx, hip_y + ky)
    stance_thigh = BodyState(hip_x, hip_y, th_s, hvx, hvy, w_s)
    svx, svy = v_about_contact(w_s, *st_knee)
    stance_shank = BodyState(st_knee[0], st_knee[1], th_s, svx, svy, w_s)
    # swing leg about the hip; knee flexed by q (shank turned clockwise relative to the thigh)
    q, qd = lp.swing_knee_flexion_rad, lp.swing_knee_rate_rad_s
    kx, ky = _rot(th_w, 0.0, -lt)
    sw_knee = (hip_x + kx, hip_y + ky)
    swing_thigh = BodyState(hip_x, hip_y, th_w, hvx, hvy, w_w)
    kvx, kvy = hvx - w_w * ky, hvy + w_w * kx
    swing_shank = BodyState(sw_knee[0], sw_knee[1], th_w - q, kvx, kvy, w_w - qd)
    psi, psid = 0.5 * (th_s + th_w), 0.5 * (w_s + w_w)
    body = BodyState(hip_x, hip_y, psi, hvx, hvy, psid)
    latched_swing = q < catches_below_rad(p.knee)
    if lp.stance == "inner":
        return InitialState(kind, "inner", body, swing_thigh, swing_shank, stance_thigh,
                            stance_shank, lp.valves, lp.p_front_mpa, lp.p_back_mpa, latched_swing, True)
    return InitialState(kind, "outer", body, stance_thigh, stance_shank, swing_thigh,
                        swing_shank, lp.valves, lp.p_front_mpa, lp.p_back_mpa, True, latched_swing)


def initial_state(p: MaxParams, kind: str = "push",
                  rate_change_rad_s: tuple[float, float] = (0.0, 0.0)) -> InitialState:
    """kind "push": near the limit cycle just after heel strike; "standing": legs almost
    parallel, the moment the operator lets go (FRONT filled, outer knee bent: docs/plant.md).
    `rate_change_rad_s`: (stance, swing) leg rates added to the file's, the launch's scatter
    (sim/loop/spread.py)."""
    if kind not in ("push", "standing"):
        raise ValueError(f"unknown launch kind {kind!r}: use 'push' or 'standing'")
    lp = p.launch_push if kind == "push" else p.launch_standing
    if rate_change_rad_s != (0.0, 0.0):
        lp = dataclasses.replace(lp, stance_leg_rate_rad_s=lp.stance_leg_rate_rad_s + rate_change_rad_s[0],
                                 swing_leg_rate_rad_s=lp.swing_leg_rate_rad_s + rate_change_rad_s[1])
    return state_from_launch(p, lp, kind)
