"""The ideal plastic impact of the five-link model, to check pymunk's impacts against.

The study's model treats heel strike and knee strike as instantaneous, fully inelastic
impacts of rigid bodies under ideal constraints (hip and knee pivots, locked knees, the
bisecting hip, the feet rolling without slip). Such an impact maps the velocities v before
it to the M-orthogonal projection onto the constraints J v = 0 that hold after it:

    v+ = v- - M^-1 J^T (J M^-1 J^T)^-1 J v-      (M: masses and moments of the five bodies)

and the energy it takes is KE(v-) - KE(v+). pymunk instead resolves contacts and joints with
iterated impulses over a physics step, and our chains are compliant force elements, so the
same event spreads over some milliseconds; `tests/test_plant_impacts.py` checks that what it
loses over the following 50 ms matches this (docs/plant.md, "Impacts").

Velocities are world-frame (vx, vy, omega) per body, counter-clockwise positive (pymunk's).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

BODY, OUTER_THIGH, INNER_THIGH, OUTER_SHANK, INNER_SHANK = range(5)
THIGH_OF_SHANK = {OUTER_SHANK: OUTER_THIGH, INNER_SHANK: INNER_THIGH}


@dataclass(frozen=True)
class RigidState:
    """The five bodies at one instant: what an impact needs (world frame, SI)."""

    mass_kg: np.ndarray          # (5,)
    moment_kgm2: np.ndarray      # (5,)
    com_m: np.ndarray            # (5, 2) centres of mass
    velocity_m_s: np.ndarray     # (5, 2) of the centres of mass
    omega_rad_s: np.ndarray      # (5,) counter-clockwise
    hip_m: np.ndarray            # (2,)
    knees_m: np.ndarray          # (2, 2) outer, inner
    feet_m: np.ndarray           # (2, 2) lowest point of each foot arc: outer, inner

    @property
    def kinetic_energy_j(self) -> float:
        return float(0.5 * np.sum(self.mass_kg * np.sum(self.velocity_m_s ** 2, axis=1))
                     + 0.5 * np.sum(self.moment_kgm2 * self.omega_rad_s ** 2))

    def with_velocities(self, v: np.ndarray) -> "RigidState":
        """The same bodies moving with v = (vx, vy, omega) per body in turn, (15,)."""
        per_body = v.reshape(5, 3)
        return dataclasses.replace(self, velocity_m_s=per_body[:, :2], omega_rad_s=per_body[:, 2])


def rigid_state(robot) -> RigidState:
    """The plant's bodies (sim/robot.Robot) as a RigidState."""
    bodies = (robot.body, robot.outer_thigh, robot.inner_thigh, robot.outer_shank, robot.inner_shank)
    com = [tuple(b.local_to_world(b.center_of_gravity)) for b in bodies]
    vel = [tuple(b.velocity) for b in bodies]          # pymunk: of the centre of gravity
    lt = robot.params.thigh.length_m
    knees = [t.local_to_world((0.0, -lt)) for t in (robot.outer_thigh, robot.inner_thigh)]
    return RigidState(
        mass_kg=np.array([b.mass for b in bodies]), moment_kgm2=np.array([b.moment for b in bodies]),
        com_m=np.array(com), velocity_m_s=np.array(vel),
        omega_rad_s=np.array([b.angular_velocity for b in bodies]),
        hip_m=np.array(tuple(robot.body.position)), knees_m=np.array([(k.x, k.y) for k in knees]),
        feet_m=np.array(robot.foot_points()))


@dataclass(frozen=True)
class ImpactResult:
    energy_before_j: float
    energy_after_j: float
    velocity_after: np.ndarray          # (15,): vx, vy, omega of each body in turn
    foot_velocity_after_m_s: np.ndarray  # (2, 2) of the outer and inner foot points

    @property
    def loss_j(self) -> float:
        return self.energy_before_j - self.energy_after_j


def plastic_impact(s: RigidState, *, feet_on_floor: tuple[bool, bool],
                   knees_locked: tuple[bool, bool] = (True, True),
                   bisecting: bool = True) -> ImpactResult:
    """The velocities after an ideal plastic impact with these constraints holding after it:
    hip and knee pivots always; `knees_locked` (outer, inner); `feet_on_floor` (outer, inner:
    that foot point at rest, no slip, no bounce); `bisecting` (outer + inner = 2 body angle
    rate, the ideal chains)."""
    rows: list[np.ndarray] = []

    def point_row(body: int, p: np.ndarray, axis: int, sign: float, row: np.ndarray) -> None:
        # velocity of the material point p of `body` along `axis`: v + omega x (p - c)
        r = p - s.com_m[body]
        row[3 * body + axis] += sign
        row[3 * body + 2] += sign * (-r[1] if axis == 0 else r[0])

    def pivot(a: int, b: int, p: np.ndarray) -> None:
        for axis in (0, 1):
            row = np.zeros(15)
            point_row(a, p, axis, 1.0, row)
            point_row(b, p, axis, -1.0, row)
            rows.append(row)

    def angle_rows(weights: dict[int, float]) -> None:
        row = np.zeros(15)
        for body, w in weights.items():
            row[3 * body + 2] = w
        rows.append(row)

    pivot(BODY, OUTER_THIGH, s.hip_m)
    pivot(BODY, INNER_THIGH, s.hip_m)
    for k, shank in enumerate((OUTER_SHANK, INNER_SHANK)):
        thigh = THIGH_OF_SHANK[shank]
        pivot(thigh, shank, s.knees_m[k])
        if knees_locked[k]:
            angle_rows({thigh: 1.0, shank: -1.0})
    if bisecting:
        angle_rows({OUTER_THIGH: 1.0, INNER_THIGH: 1.0, BODY: -2.0})
    for k, shank in enumerate((OUTER_SHANK, INNER_SHANK)):
        if feet_on_floor[k]:
            for axis in (0, 1):
                row = np.zeros(15)
                point_row(shank, s.feet_m[k], axis, 1.0, row)
                rows.append(row)

    m_inv = (1.0 / np.stack([s.mass_kg, s.mass_kg, s.moment_kgm2], axis=1)).ravel()
    v = np.column_stack([s.velocity_m_s, s.omega_rad_s]).ravel()
    j = np.array(rows)
    a = (j * m_inv) @ j.T
    impulse = np.linalg.lstsq(a, j @ v, rcond=None)[0]     # lstsq: redundant rows are harmless
    v_after = v - m_inv * (j.T @ impulse)
    after = v_after.reshape(5, 3)
    feet_v = []
    for k, shank in enumerate((OUTER_SHANK, INNER_SHANK)):
        r = s.feet_m[k] - s.com_m[shank]
        w = after[shank, 2]
        feet_v.append((after[shank, 0] - w * r[1], after[shank, 1] + w * r[0]))
    return ImpactResult(s.kinetic_energy_j, s.with_velocities(v_after).kinetic_energy_j, v_after,
                        np.array(feet_v))
