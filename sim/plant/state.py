"""The state a robot starts from: every body's pose and velocity, valves, pressures, latches.

`BodyState` holds pymunk's own counter-clockwise angles; the launches that build an
`InitialState` from the parameter file's forward-positive figures are in sim/loop/launch.py.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BodyState:
    x_m: float            # position of the body's origin (hip for body and thighs, knee for shanks)
    y_m: float
    angle_rad: float      # pymunk angle, counter-clockwise (= minus the forward angle)
    vx_m_s: float
    vy_m_s: float
    rate_rad_s: float     # pymunk, counter-clockwise


@dataclass(frozen=True)
class InitialState:
    kind: str
    stance: str           # "inner" or "outer"
    body: BodyState
    outer_thigh: BodyState
    outer_shank: BodyState
    inner_thigh: BodyState
    inner_shank: BodyState
    valves: int
    p_front_mpa: float
    p_back_mpa: float
    outer_knee_latched: bool
    inner_knee_latched: bool
