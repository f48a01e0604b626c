"""Parameter studies: continuation of the period-one gait, and the attractor the walker
actually settles on (period one, two, more, or a fall) as the hip spring k is lowered."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

from maxloop.sim.pointmass.cycle import Gait, NoCycle, gait
from maxloop.sim.pointmass.params import PointMassParams
from maxloop.sim.pointmass.stepmap import step

SWEEPABLE = ("hip_spring", "body_mass", "body_length", "foot_mass", "slope_rad")
# Largest continuation step per parameter: bigger jumps can land Newton on the other
# period-one branch (there are two, a long and a short step, as in the simplest walker).
MAX_CONTINUATION_STEP = {"hip_spring": 0.02, "body_mass": 0.05, "body_length": 0.05,
                         "foot_mass": 0.02, "slope_rad": 0.005}
MAX_STATE_JUMP = 0.1       # a continuation step that moves the fixed point more has left the branch
PERIOD_TOL = 1e-9      # |z_n - z_{n-p}| below which the attractor has period p (map accuracy ~1e-10)
MAX_PERIOD = 32
SETTLING_DISTANCE = 1e-3   # still converging onto a stable period-one cycle within this


@dataclass(frozen=True)
class Attractor:
    """What the walker settles on after `transient` steps from a start state."""

    period: int | None            # 1, 2, 4...; None when aperiodic (up to MAX_PERIOD) or fallen
    fell: str | None              # fall reason, or None
    theta0_samples: tuple[float, ...]  # theta0 of the recorded steps (bifurcation diagram)
    last_state: tuple[float, float, float]


def _period(zs: np.ndarray) -> int | None:
    for q in range(1, min(MAX_PERIOD, len(zs) - 2) + 1):
        if all(np.max(np.abs(zs[-j] - zs[-j - q])) < PERIOD_TOL for j in (1, 2)):
            return q
    return None


def attractor(z0, p: PointMassParams, transient: int = 150, record: int = 64,
              max_steps: int = 800) -> Attractor:
    """Iterate the map: `transient` steps, then windows of `record` steps until the orbit
    repeats with some period (or max_steps is reached: period None, aperiodic/slow)."""
    z = np.asarray(z0, float)
    zs: list[np.ndarray] = []
    for n in range(max_steps):
        if z[0] <= 0.0:
            return Attractor(None, "no forward step", tuple(), tuple(z))
        s = step(z, p)
        if not s.ok:
            return Attractor(None, s.fall, tuple(), tuple(z))
        z = s.z1
        if n >= transient:
            zs.append(z)
            if len(zs) == record:
                period = _period(np.array(zs))
                if period is not None or n + record >= max_steps:
                    break
                zs = []
    arr = np.array(zs)
    return Attractor(_period(arr), None, tuple(float(v) for v in arr[:, 0]), tuple(float(v) for v in arr[-1]))


@dataclass(frozen=True)
class SweepPoint:
    value: float
    gait: Gait | None           # period-one gait by continuation (stable or not); None if lost
    attractor: Attractor | None

    def as_dict(self) -> dict:
        return {"value": self.value,
                "period_one": self.gait.as_dict() if self.gait else None,
                "attractor": asdict(self.attractor) if self.attractor else None}


def _continue_to(p: PointMassParams, name: str, v_from: float | None, v_to: float, z) -> Gait | None:
    """Period-one gait at name = v_to by continuation from v_from (where the cycle is z), in
    steps of at most MAX_CONTINUATION_STEP, halved (down to 1/16) when Newton fails."""
    if v_from is None:
        try:
            return gait(z, p.replace(**{name: v_to}))
        except NoCycle:
            return None
    h_max = MAX_CONTINUATION_STEP[name]
    h, u, g = h_max, v_from, None
    while abs(v_to - u) > 1e-15:
        nxt = v_to if abs(v_to - u) <= h else u + np.sign(v_to - u) * h
        try:
            g = gait(z, p.replace(**{name: float(nxt)}))
            if np.max(np.abs(g.state - z)) > MAX_STATE_JUMP:
                raise NoCycle("jumped to another branch")
        except NoCycle:
            if h < h_max / 16:
                return None
            h *= 0.5
            continue
        u, z = nxt, g.state
    return g


def continue_gait(p: PointMassParams, name: str, values, z_start,
                  with_attractor: bool = False,
                  progress: Callable[[int], None] | None = None,
                  transient: int = 150, record: int = 64) -> list[SweepPoint]:
    """Follow the period-one gait as parameter `name` runs through `values` (warm-started
    Newton); optionally also iterate the map to find the attractor at each value."""
    if name not in SWEEPABLE:
        raise ValueError(f"cannot sweep {name}; choose one of {SWEEPABLE}")
    z_cycle = np.asarray(z_start, float)
    z_attr = z_cycle.copy()
    out = []
    v_prev = None
    for v in values:
        q = p.replace(**{name: float(v)})
        g = None
        if z_cycle is not None:
            g = _continue_to(p, name, v_prev, float(v), z_cycle)
            z_cycle = None if g is None else g.state
        a = None
        if with_attractor:
            start = z_attr if z_attr is not None else z_cycle
            if start is not None:
                # nudge off an unstable cycle so the iteration reveals the attractor
                a = attractor(np.asarray(start) * (1.0 + 1e-4), q, transient, record)
                if (a.fell is None and a.period != 1 and g is not None and g.stable
                        and np.max(np.abs(np.array(a.last_state) - g.state)) < SETTLING_DISTANCE):
                    # near a stable period-one cycle whose multiplier is close to -1 the
                    # orbit still alternates, converging linearly, when the window ends
                    a = Attractor(1, None, a.theta0_samples, a.last_state)
                z_attr = np.array(a.last_state) if a.fell is None else None
        out.append(SweepPoint(float(v), g, a))
        v_prev = v
        if progress:
            progress(1)
    return out


@dataclass(frozen=True)
class KSweep:
    points: list[SweepPoint]
    k_period_one_lost: float | None    # max |multiplier| crosses 1 (refined)
    lost_multiplier: complex | None    # the multiplier that leaves the unit circle there
    k_lowest_walking: float | None     # lowest k (refined) at which the iteration still walks
    k_first_fall: float | None         # just below it the walker falls
    periods_seen: dict[int | None, list[float]]

    @property
    def k_lowest_periodic(self) -> float | None:
        """Lowest swept k whose attractor is a stable periodic gait (any period)."""
        ks = [k for q, v in self.periods_seen.items() if q is not None for k in v]
        return min(ks) if ks else None

    def as_dict(self) -> dict:
        return {
            "k_period_one_lost": self.k_period_one_lost,
            "lost_multiplier": None if self.lost_multiplier is None else
            [float(self.lost_multiplier.real), float(self.lost_multiplier.imag)],
            "k_lowest_walking": self.k_lowest_walking,
            "k_first_fall": self.k_first_fall,
            "k_lowest_periodic": self.k_lowest_periodic,
            "periods_seen": {str(k): v for k, v in self.periods_seen.items()},
            "points": [pt.as_dict() for pt in self.points],
        }


def _max_mult(p: PointMassParams, k: float, z) -> float:
    return gait(z, p.replace(hip_spring=k)).max_multiplier


def sweep_k(p: PointMassParams, z_start, k_values, refine: bool = True,
            progress: Callable[[int], None] | None = None,
            transient: int = 150, record: int = 64) -> KSweep:
    """Lower the hip spring through k_values (descending): track the period-one gait and its
    multipliers, find the attractor at each k, and locate where period one loses stability
    and below which no walking attractor is found."""
    pts = continue_gait(p, "hip_spring", k_values, z_start, with_attractor=True, progress=progress,
                        transient=transient, record=record)
    k_lost, lost_mult = None, None
    for a, b in zip(pts, pts[1:]):
        if a.gait and b.gait and a.gait.stable and not b.gait.stable:
            k_lost = b.value
            if refine:
                try:
                    k_lost = brentq(lambda k: _max_mult(p, k, a.gait.state) - 1.0, b.value, a.value, xtol=1e-5)
                except (ValueError, NoCycle):
                    pass
            try:
                lost_mult = gait(a.gait.state, p.replace(hip_spring=k_lost)).multipliers[0]
            except NoCycle:
                lost_mult = b.gait.multipliers[0]
            break
        if a.gait and b.gait is None and a.gait.stable:
            k_lost = b.value
            break
    k_walk, k_fall = None, None
    for a, b in zip(pts, pts[1:]):
        if a.attractor and a.attractor.fell is None and (b.attractor is None or b.attractor.fell):
            k_walk, k_fall = a.value, b.value
            if refine:
                z = np.array(a.attractor.last_state)
                lo, hi = b.value, a.value
                for _ in range(8):
                    mid = 0.5 * (lo + hi)
                    at = attractor(z, p.replace(hip_spring=mid))
                    if at.fell is None:
                        hi, z = mid, np.array(at.last_state)
                    else:
                        lo = mid
                k_walk, k_fall = hi, lo
            break
    periods: dict[int | None, list[float]] = {}
    for pt in pts:
        if pt.attractor and pt.attractor.fell is None:
            periods.setdefault(pt.attractor.period, []).append(pt.value)
    return KSweep(pts, k_lost, lost_mult, k_walk, k_fall, periods)
