"""How stable is the walker's cycle? Floquet multipliers estimated from perturbed launches.

The study analyses stability on the end states just before heel strike (interleg angle, its
rate, body rate; SPEC "The reference gait"): the cycle is stable when every multiplier of the
step-to-step map lies inside the unit circle. The closed loop has no state we could perturb
and linearise cleanly (the firmware's timers and the sensors are part of it), so this module
measures the map instead:

1. walk the closed loop from `launches` push launches, each with its stance-leg rate, swing-leg
   rate and swing-leg angle scattered by a seeded random amount (`spread` scales it);
2. take the end state x_k of every step whose heel strike is by one foot (`section`: the outer
   or the inner foot; the two legs differ, so the map is stride to stride, two steps);
3. the fixed point x* is the mean end state over the second half of the walks; fit the linear
   map e_{k+1} = A e_k to the deviations e_k = x_k - x* of all walks (least squares, each
   component scaled by its reference tolerance, the launch stride left out, and only the
   pairs whose e_k stands above 3x the scatter of the settled strides: noise-on-noise pairs
   would pull A towards zero);
4. the multipliers are A's eigenvalues; a bootstrap over the walks gives their spread.

The walks are the deterministic walker's: the robot's spread (sim/loop/spread.py) is off, its
launches scattered only as step 1 says. With the spread on, the settled strides scatter by
about 0.3 scaled units (floor micro-roughness, mostly), the noise floor of step 3 rises to
about 1, and 4 launches of 20 s leave 5 stride pairs above it: too few to fit a map.

A multiplier of the stride map is the square of the step-to-step one for a symmetric gait.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from maxloop.core.errors import UserError
from maxloop.sim.loop.spread import without_spread
from maxloop.sim.studies.sweep import check_points, cosim_at
from maxloop.sim.studies.executor import Identity, map_walks

END_STATE = ("end_interleg_rad", "end_interleg_rate_rad_s", "end_body_rate_rad_s")
# Each end-state component in units of its reference tolerance (issue 4: +-0.05 rad,
# the prototype's +-0.6 rad/s scatter, +-0.25 rad/s), so that the fit weighs them alike.
END_STATE_SCALE = np.array([0.05, 0.6, 0.25])
# Launch scatter at spread 1: uniform in +-these (relative for the rates, radians for the angle).
SCATTER = {"stance_leg_rate_rad_s": 0.15, "swing_leg_rate_rad_s": 0.30, "swing_leg_angle_rad": 0.03}
SKIP_STRIDES = 1          # the launch stride is not on the map's domain yet
NOISE_FLOOR_FACTOR = 3.0  # fit only deviations above 3x the settled scatter
MIN_STRIDES = 4           # a walk's strides after the launch's, to enter the fit


@dataclass(frozen=True)
class Walk:
    """One perturbed launch: its launch changes, end states per step, swing foot per step."""

    launch: Mapping[str, float]
    end_states: np.ndarray         # (steps, 3)
    swing_feet: tuple[str, ...]
    fell: bool


def launch_points(doc: Mapping[str, Any], launches: int, spread: float, seed: int) -> list[dict[str, float]]:
    """The launches as sweep points (`launch_push.<key>` values), seeded."""
    base = doc.get("launch_push", {})
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(launches):
        point = {}
        for key, half in SCATTER.items():
            u = rng.uniform(-half, half) * spread
            value = float(base[key]) * (1.0 + u) if key.endswith("rate_rad_s") else float(base[key]) + u
            point[f"launch_push.{key}"] = value
        points.append(point)
    return points


def walk_launch(args: tuple) -> Walk:
    """Worker: one closed-loop walk from a changed push launch (picklable arguments)."""
    from maxloop.firmware.pic import firmware_for

    doc, source, point, seconds, lib, faults, target, max_steps = args
    result = cosim_at(without_spread(doc), source, point, launch="push", faults=faults,
                      firmware=firmware_for(target, lib)).run(max_time_s=seconds, max_steps=max_steps)
    steps = result.gait.steps
    x = np.array([[getattr(s, k) for k in END_STATE] for s in steps]).reshape(-1, 3)
    return Walk(dict(point), x, tuple(s.swing_foot for s in steps), result.gait.fell)


def walk_launches(doc: Mapping[str, Any], source: str, points: Sequence[Mapping[str, float]],
                  seconds: float, jobs: int | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  firmware_lib: str | None = None, scheduler: str | None = None,
                  identity: Identity | None = None, faults: tuple = (),
                  target: str = "host", max_steps: int | None = None) -> list[Walk]:
    """One walk per launch point (sim/studies/executor.py), each point checked before any walks;
    on the host library (`firmware_lib`: another one) or (target "pic") the PIC image in gpsim,
    one per worker process."""
    check_points(doc, points, source, firmware_lib)
    args = [(dict(doc), source, p, seconds, firmware_lib, tuple(faults), target, max_steps) for p in points]
    return list(map_walks(walk_launch, args, jobs, progress, scheduler=scheduler, identity=identity))


@dataclass(frozen=True)
class Multipliers:
    section: str                   # the foot whose heel strikes are the map's section
    fixed_point: np.ndarray        # (3,) end state: interleg, interleg rate, body rate
    eigenvalues: np.ndarray        # (3,) complex, largest magnitude first
    largest_spread: tuple[float, float]   # 5 % and 95 % of the largest |eigenvalue|, bootstrap
    strides: int                   # stride pairs in the fit (above the noise floor)
    walks: int
    noise: float                   # scaled RMS scatter of the settled end states

    @property
    def largest(self) -> float:
        return float(abs(self.eigenvalues[0]))

    @property
    def stable(self) -> bool:
        return self.largest < 1.0


def stride_states(walk: Walk, section: str) -> np.ndarray:
    """End states of the steps ending at a heel strike of `section` ("outer" or "inner")."""
    mask = [foot == section for foot in walk.swing_feet]
    return walk.end_states[mask]


def fit_map(series: Sequence[np.ndarray], fixed_point: np.ndarray,
            floor: float = 0.0) -> tuple[np.ndarray, int]:
    """(A, pairs used): least squares of e_{k+1} = A e_k over all series (deviations scaled as
    END_STATE_SCALE), from the pairs whose e_k is larger than `floor` (scaled norm): pairs in
    the noise carry no information on A and pull it towards zero."""
    before, after = [], []
    for x in series:
        e = (x - fixed_point) / END_STATE_SCALE
        keep = np.linalg.norm(e[:-1], axis=1) > floor
        before.append(e[:-1][keep])
        after.append(e[1:][keep])
    b, a = np.vstack(before), np.vstack(after)
    if len(b) < 6:
        raise UserError(f"only {len(b)} stride pairs to fit the map", "walk longer or from more launches")
    return np.linalg.lstsq(b, a, rcond=None)[0].T, len(b)


def estimate(walks: Sequence[Walk], section: str, *, bootstrap: int = 200, seed: int = 0) -> Multipliers:
    """The multipliers of the stride map at `section`'s heel strikes, from walks that did not fall."""
    standing = [w for w in walks if not w.fell]
    series = [stride_states(w, section)[SKIP_STRIDES:] for w in standing]
    series = [x for x in series if len(x) >= MIN_STRIDES]
    if len(series) < 2:
        raise UserError(f"only {len(series)} of {len(walks)} walks give {MIN_STRIDES} strides "
                        f"after the launch ({len(walks) - len(standing)} fell)",
                        "walk longer (--seconds), or launch with a smaller --spread")
    late = np.vstack([x[len(x) // 2:] for x in series])
    fixed = np.mean(late, axis=0)
    # the noise floor: the scatter of the settled strides (sensor noise, switch timing)
    noise = float(np.sqrt(np.mean(np.sum(((late - fixed) / END_STATE_SCALE) ** 2, axis=1))))
    floor = NOISE_FLOOR_FACTOR * noise
    a, pairs = fit_map(series, fixed, floor)
    eig = _sorted_eig(a)
    rng = np.random.default_rng(seed)
    largest = []
    for _ in range(bootstrap):
        pick = [series[i] for i in rng.integers(0, len(series), len(series))]
        try:
            largest.append(abs(_sorted_eig(fit_map(pick, fixed, floor)[0])[0]))
        except (UserError, np.linalg.LinAlgError):
            continue
    lo, hi = (np.percentile(largest, [5, 95]) if largest else (math.nan, math.nan))
    return Multipliers(section, fixed, eig, (float(lo), float(hi)), pairs, len(series), noise)


def _sorted_eig(a: np.ndarray) -> np.ndarray:
    eig = np.linalg.eigvals(a)
    return eig[np.argsort(-np.abs(eig))]
