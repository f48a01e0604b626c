"""Which parameters a fit's figures determine (`maxloop fit`'s identifiability report,
docs/fit.md "Identifiability").

From the fit's covariance in scaled coordinates z (one unit = a parameter's finite-difference
step, 3 % of its value by default):

- per parameter its s.d. in units of its step, and its *conditional* s.d. (were every other
  parameter known: 1 / sqrt of the diagonal of the inverse covariance); their ratio, the
  inflation, is how much the correlation with the others costs;
- a verdict: `determined` (s.d. under one step: the telemetry pins it finer than the step the
  Jacobian was taken with), `weakly` (1 to 10 steps), `not determined` (more, or the figures do
  not see it at all);
- the worst-determined direction: the covariance's eigenvector with the largest eigenvalue,
  its s.d., and a profile of the cost along it at -2, -1, 0, 1, 2 of that s.d. (walked, the model's
  figures averaged as in the fit) beside the linearised cost (r + t J v)'(r + t J v): a rise
  that follows the linearisation says the direction is determined as the s.d. says; a flat
  or jagged one, that the s.d. is not to be trusted there.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

DETERMINED_SD_STEPS = 1.0
WEAK_SD_STEPS = 10.0
PROFILE_SD = (-2.0, -1.0, 0.0, 1.0, 2.0)


@dataclass(frozen=True)
class ProfilePoint:
    t_sd: float                     # along the direction, in its s.d.
    z: list[float]
    cost: float                     # walked (inf: the model fell or stopped there)
    linear_cost: float              # (r + J dz)'(r + J dz)


@dataclass(frozen=True)
class Identifiability:
    sd_steps: np.ndarray            # per parameter, s.d. in units of its step (nan: not seen)
    conditional_sd_steps: np.ndarray
    verdicts: tuple[str, ...]
    correlation: np.ndarray
    direction: np.ndarray           # the worst-determined direction, unit vector in z
    direction_sd_steps: float       # the s.d. along it
    profile: tuple[ProfilePoint, ...]

    @property
    def inflation(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sd_steps / self.conditional_sd_steps


def verdict(sd_steps: float) -> str:
    if not math.isfinite(sd_steps) or sd_steps >= WEAK_SD_STEPS:
        return "not determined"
    return "determined" if sd_steps < DETERMINED_SD_STEPS else "weakly"


def worst_direction(cov_z: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit vector, s.d. along it): a parameter the figures do not see (nan) is its own axis
    with an infinite s.d.; else the largest eigenvector of the covariance (sign: its largest
    component positive)."""
    p = len(cov_z)
    unseen = [i for i in range(p) if not math.isfinite(cov_z[i, i])]
    if unseen:
        v = np.zeros(p)
        v[unseen[0]] = 1.0
        return v, math.inf
    w, vecs = np.linalg.eigh(cov_z)
    v = vecs[:, -1]
    v = v if v[np.argmax(np.abs(v))] > 0 else -v
    return v, math.sqrt(max(float(w[-1]), 0.0))


def conditional_sd(cov_z: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Each parameter's s.d. were every other known: 1 / sqrt of the inverse covariance's
    diagonal (nan for a parameter the figures do not see, sd nan)."""
    seen = np.isfinite(sd)
    cond = np.full(len(sd), math.nan)
    if seen.any():
        sub = cov_z[np.ix_(seen, seen)]
        cond[seen] = 1.0 / np.sqrt(np.diag(np.linalg.pinv(sub)))
    return cond


def identify(cov_z: np.ndarray, z: np.ndarray, residuals: np.ndarray, jacobian: np.ndarray,
             evaluate: Callable[[Sequence[np.ndarray]], list["np.ndarray | None"]]) -> Identifiability:
    """The report; `evaluate(points)` walks the profile's points (residual vectors, None where
    the model cannot be compared)."""
    sd = np.sqrt(np.abs(np.diag(cov_z)))
    cond = conditional_sd(cov_z, sd)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_z / np.outer(sd, sd)
    v, sd_v = worst_direction(cov_z)
    # an unseen direction's profile: in steps of the parameter itself
    scale = sd_v if math.isfinite(sd_v) else 1.0
    points = [z + t * scale * v for t in PROFILE_SD]
    walked = evaluate(points)
    profile = []
    for t, pt, r in zip(PROFILE_SD, points, walked):
        lin = residuals + jacobian @ (pt - z)
        cost = float(r @ r) if r is not None and np.all(np.isfinite(r)) else math.inf
        profile.append(ProfilePoint(t, pt.tolist(), cost, float(lin @ lin)))
    return Identifiability(sd, cond, tuple(verdict(float(s)) for s in sd), corr, v, sd_v,
                           tuple(profile))
