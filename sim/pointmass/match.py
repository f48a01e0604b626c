"""The match solver: for a changed body, the hip spring k and slope gamma that give a target
step length and step time, and the Floquet multipliers of the gait that results."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from maxloop.sim.pointmass.cycle import Gait, NoCycle, gait
from maxloop.sim.pointmass.params import PointMassParams

MATCH_TOL = 1e-8        # residual on step length and step time (scaled units)


class NoMatch(Exception):
    """No (k, gamma) was found that gives the target gait."""


@dataclass(frozen=True)
class Match:
    params: PointMassParams        # body as asked, with the k and gamma found
    gait: Gait
    target_step_length: float
    target_step_time: float

    @property
    def hip_spring(self) -> float:
        return self.params.hip_spring

    @property
    def slope_rad(self) -> float:
        return self.params.slope_rad


def _solve(p: PointMassParams, k_gamma0, z0, length: float, time: float):
    state = {"z": np.asarray(z0, float)}

    def residual(kg):
        k, gam = kg
        if k < 0.0 or not 0.0 < gam < 0.4:
            return np.array([1.0, 1.0])
        try:
            g = gait(state["z"], p.replace(hip_spring=float(k), slope_rad=float(gam)))
        except NoCycle:
            return np.array([1.0, 1.0])
        state["z"] = g.state
        return np.array([g.step_length - length, g.step_time - time])

    sol = root(residual, np.asarray(k_gamma0, float), method="hybr", options={"xtol": 1e-12})
    res = residual(sol.x)
    if np.max(np.abs(res)) > MATCH_TOL:
        raise NoMatch(f"no k, gamma found (residual {np.max(np.abs(res)):.2e} at k={sol.x[0]:.4f}, "
                      f"gamma={sol.x[1]:.4f})")
    return sol.x, state["z"]


def match(base: PointMassParams, z_base, body: dict[str, float], step_length: float, step_time: float,
          stages: int = 12, progress: Callable[[int], None] | None = None) -> Match:
    """Change the body of `base` to `body` (any of body_mass, body_length, foot_mass) and find
    the hip spring and slope that keep step length and step time at the targets.

    Homotopy: the body is moved to the target in `stages` equal steps, each solve warm-started
    from the last (k, gamma) and fixed point, starting from the base gait z_base."""
    allowed = {"body_mass", "body_length", "foot_mass"}
    bad = set(body) - allowed
    if bad:
        raise ValueError(f"match changes only {sorted(allowed)}, not {sorted(bad)}")
    kg = np.array([base.hip_spring, base.slope_rad])
    z = np.asarray(z_base, float)
    done, dfrac = 0.0, 1.0 / stages
    while done < 1.0 - 1e-12:
        frac = min(1.0, done + dfrac)
        changes = {name: getattr(base, name) + frac * (v - getattr(base, name)) for name, v in body.items()}
        try:
            kg, z = _solve(base.replace(**changes), kg, z, step_length, step_time)
        except NoMatch:
            if dfrac < 1.0 / (64 * stages):
                raise
            dfrac *= 0.5          # the body changed too much for one stage: smaller stages
            continue
        done = frac
        if progress:
            progress(1)
    final = base.replace(**body, hip_spring=float(kg[0]), slope_rad=float(kg[1]))
    g = gait(z, final)
    return Match(final, g, step_length, step_time)
