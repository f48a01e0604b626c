"""The floor: a rigid polyline y(x) that tests can shape (level, steps, slope, random).

The robot walks towards +x starting near x = 0. The floor is a chain of static pymunk segments
through the points (x_m[i], y_m[i]); `height_at(x)` interpolates it for the metrics.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
import pymunk

from maxloop.core.errors import UserError

FLOOR_COLLISION_TYPE = 1
_START_X_M = -20.0
_END_X_M = 2000.0

# What a floor spec can be: the walker meets it within its 200 m floor, and a floor beyond these
# is not one a 0.6 m leg could walk
FLOOR_X_MAX_M = 190.0
FLOOR_RISE_MAX_M = 0.2
FLOOR_SLOPE_MAX_RAD = 0.5
FLOOR_AMPLITUDE_MAX_M = 0.05
FLOOR_HELP = ("level (default) | step:X_M:RISE_M (negative rise: a step down) | "
              "slope:ANGLE_RAD[:START_X_M] | random:SEED[:AMPLITUDE_M]")


@dataclass(frozen=True)
class Floor:
    x_m: tuple[float, ...]
    y_m: tuple[float, ...]
    name: str = "level"

    def __post_init__(self) -> None:
        if len(self.x_m) != len(self.y_m) or len(self.x_m) < 2:
            raise ValueError("a floor needs at least two points and equal x, y lengths")
        if any(b <= a for a, b in zip(self.x_m, self.x_m[1:])):
            raise ValueError("floor x_m must increase strictly")

    # ---- shapes ----------------------------------------------------------------------------
    @classmethod
    def parse(cls, spec: str, option: str = "--floor") -> "Floor":
        """The floor of a spec (FLOOR_HELP), as `--floor` and `maxloop.walk(floor=...)` take it;
        a spec that is not one is a UserError naming `option`."""
        fix = ("use level, step:X_M:RISE_M, slope:ANGLE_RAD[:START_X_M] or random:SEED[:AMPLITUDE_M] "
               f"(x within 0..{FLOOR_X_MAX_M:g} m, a rise within +-{FLOOR_RISE_MAX_M:g} m, a slope within "
               f"+-{FLOOR_SLOPE_MAX_RAD:g} rad, an amplitude within 0..{FLOOR_AMPLITUDE_MAX_M:g} m)")
        if not isinstance(spec, str):
            raise UserError(f"{option} {spec!r} is not a floor spec (a string)", fix)
        kind, _, rest = spec.partition(":")
        try:
            values = [float(v) for v in rest.split(":")] if rest else []
            ranges = {"step": ((0.0, FLOOR_X_MAX_M), (-FLOOR_RISE_MAX_M, FLOOR_RISE_MAX_M)),
                      "slope": ((-FLOOR_SLOPE_MAX_RAD, FLOOR_SLOPE_MAX_RAD), (0.0, FLOOR_X_MAX_M)),
                      "random": ((0.0, float(2 ** 32)), (0.0, FLOOR_AMPLITUDE_MAX_M))}.get(kind, ())
            for value, (lo, hi) in zip(values, ranges):
                if not (math.isfinite(value) and lo <= value <= hi):
                    raise ValueError(f"{value:g} is outside {lo:g}..{hi:g}")
            if kind == "level" and not values:
                return cls.level()
            if kind == "step" and len(values) == 2:
                return cls.steps([values[0]], [values[1]])
            if kind == "slope" and len(values) in (1, 2):
                return cls.slope(*values)
            if kind == "random" and len(values) in (1, 2) and values[0].is_integer():
                return cls.random(int(values[0]), *values[1:])
        except ValueError as err:
            raise UserError(f"{option} {spec}: {err}", fix) from None
        raise UserError(f"{option} {spec} is not a floor", fix)

    @classmethod
    def level(cls, height_m: float = 0.0) -> "Floor":
        return cls((_START_X_M, _END_X_M), (height_m, height_m), "level")

    @classmethod
    def steps(cls, edges_x_m: list[float] | tuple[float, ...],
              rises_m: list[float] | tuple[float, ...]) -> "Floor":
        """Level floor with a vertical step of rises_m[i] (negative = down) at edges_x_m[i]."""
        if len(edges_x_m) != len(rises_m):
            raise ValueError("one rise per step edge")
        xs, ys, h = [_START_X_M], [0.0], 0.0
        for x, rise in sorted(zip(edges_x_m, rises_m)):
            xs += [x, x + 1e-4]  # vertical within 0.1 mm: x must increase strictly
            ys += [h, h + rise]
            h += rise
        xs.append(_END_X_M)
        ys.append(h)
        return cls(tuple(xs), tuple(ys), "steps")

    @classmethod
    def slope(cls, angle_rad: float, start_x_m: float = 0.5) -> "Floor":
        """Level up to start_x_m, then rising at angle_rad (negative = downhill)."""
        end_y = (_END_X_M - start_x_m) * float(np.tan(angle_rad))
        return cls((_START_X_M, start_x_m, _END_X_M), (0.0, 0.0, end_y), "slope")

    @classmethod
    def random(cls, seed: int, amplitude_m: float = 0.005, spacing_m: float = 0.1,
               start_x_m: float = 0.5, length_m: float = 200.0) -> "Floor":
        """Level up to start_x_m, then heights uniform in +-amplitude_m every spacing_m."""
        rng = np.random.default_rng(seed)
        n = int(length_m / spacing_m)
        xs = start_x_m + spacing_m * np.arange(1, n + 1)
        ys = rng.uniform(-amplitude_m, amplitude_m, n)
        return cls((_START_X_M, start_x_m, *xs.tolist(), _END_X_M),
                   (0.0, 0.0, *ys.tolist(), float(ys[-1])), f"random(seed={seed})")

    def roughened(self, rng: np.random.Generator, amplitude_m: float, spacing_m: float,
                  start_x_m: float = 0.5, length_m: float = 200.0) -> "Floor":
        """This floor with micro-roughness added from start_x_m on: heights uniform in
        +-amplitude_m every spacing_m, interpolated between (its own corners, a step's edge
        among them, are kept)."""
        n = int(length_m / spacing_m)
        grid = start_x_m + spacing_m * np.arange(0, n + 1)
        bumps = np.concatenate(([0.0], rng.uniform(-amplitude_m, amplitude_m, n)))
        own = np.asarray(self.x_m)
        j = np.searchsorted(own, grid)
        gap = np.minimum(np.abs(grid - own[np.clip(j - 1, 0, own.size - 1)]),
                         np.abs(grid - own[np.clip(j, 0, own.size - 1)]))
        near = gap < 1e-6
        xs = np.union1d(own, grid[~near])      # no sliver segments beside the floor's own corners
        ys = np.interp(xs, self.x_m, self.y_m) + np.interp(xs, grid, bumps, left=0.0, right=0.0)
        return Floor(tuple(xs.tolist()), tuple(ys.tolist()),
                     f"{self.name}+roughness({amplitude_m * 1e3:g} mm/{spacing_m:g} m)")

    # ---- queries ---------------------------------------------------------------------------
    def height_at(self, x_m: float) -> float:
        return float(np.interp(x_m, self.x_m, self.y_m))

    def add_to(self, space: pymunk.Space, friction: float, elasticity: float) -> list[pymunk.Segment]:
        segments = []
        pts = list(zip(self.x_m, self.y_m))
        for a, b in zip(pts, pts[1:]):
            seg = pymunk.Segment(space.static_body, a, b, 0.0)
            seg.friction = friction
            seg.elasticity = elasticity
            seg.collision_type = FLOOR_COLLISION_TYPE
            segments.append(seg)
        space.add(*segments)
        return segments


class FloorHeight:
    """The floor's height at x, interpolated on its polyline: a cheap scalar for the hot loop."""

    def __init__(self, x_m: tuple[float, ...], y_m: tuple[float, ...]) -> None:
        self._x = list(x_m)
        self._y = list(y_m)
        self._x_array, self._y_array = np.asarray(self._x, dtype=np.float64), np.asarray(self._y, dtype=np.float64)
        flat = all(y == self._y[0] for y in self._y)
        # `height(x)`: the hot loop's call; a level floor needs no search
        self.height = (lambda x, h=self._y[0]: h) if flat else self.__call__

    def __call__(self, x: float) -> float:
        xs, ys = self._x, self._y
        j = bisect.bisect_right(xs, x)
        if j <= 0:
            return ys[0]
        if j >= len(xs):
            return ys[-1]
        x0, x1 = xs[j - 1], xs[j]
        return ys[j - 1] + (ys[j] - ys[j - 1]) * (x - x0) / (x1 - x0)

    def many(self, x: np.ndarray) -> np.ndarray:
        return np.interp(x, self._x_array, self._y_array)
