"""Where the feet are: the one definition of the arc foot's lowest point and of the bisection
error, used by the robot (scalars, at a touch-down) and by the truth trace (whole columns).

Angles are pymunk's own (counter-clockwise), as `Robot.state` holds them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from maxloop.sim.plant.params import MaxParams


def bisection_error_rad(body_a, outer_a, inner_a):
    """Body pitch minus the pitch of the legs' bisector, forward positive, from pymunk angles
    (floats or arrays)."""
    return 0.5 * (outer_a + inner_a) - body_a


@dataclass(frozen=True)
class FootGeometry:
    """Where a foot's arc sits on its shank (docs/plant.md): a circle of `radius_m` centred at
    shank-local (forward_offset, -(shank length - radius)) from the knee, of which the foot is
    the arc within `half_angle_rad` of straight down the shank."""

    centre_x_m: float
    centre_y_m: float
    radius_m: float
    half_angle_rad: float

    @classmethod
    def of(cls, params: "MaxParams") -> "FootGeometry":
        return cls(params.foot.forward_offset_m, -(params.shank.length_m - params.foot.radius_m),
                   params.foot.radius_m, params.foot_arc.half_angle_rad)

    def lowest_points(self, knee_x: np.ndarray, knee_y: np.ndarray,
                      shank_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of the lowest point of the arc, from the knee and pymunk shank angle:
        the point straight below the centre, or the arc's end when that is off the arc."""
        c, s = np.cos(shank_a), np.sin(shank_a)
        cx = knee_x + c * self.centre_x_m - s * self.centre_y_m
        cy = knee_y + s * self.centre_x_m + c * self.centre_y_m
        down = -0.5 * np.pi
        w = shank_a + np.clip(down - shank_a, down - self.half_angle_rad, down + self.half_angle_rad)
        return cx + self.radius_m * np.cos(w), cy + self.radius_m * np.sin(w)
