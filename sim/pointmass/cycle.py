"""Limit cycles of the step map: Newton fixed point, Floquet multipliers, gait figures."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from maxloop.sim.pointmass.params import PointMassParams
from maxloop.sim.pointmass.stepmap import step

NEWTON_TOL = 1e-10      # |P^n(z) - z| at convergence (scaled units)
JACOBIAN_STEP = 1e-6    # central finite-difference step on z


class NoCycle(Exception):
    """Newton iteration did not find a periodic gait (the walker fell, or no convergence)."""


def _map_n(z, p: PointMassParams, period: int):
    steps = []
    for _ in range(period):
        s = step(z, p)
        if not s.ok:
            return None, steps
        steps.append(s)
        z = s.z1
        if z[0] <= 0.0:
            return None, steps
    return z, steps


def map_jacobian(z, p: PointMassParams, period: int = 1, h: float = JACOBIAN_STEP) -> np.ndarray:
    """d P^period / dz by central differences (3x3)."""
    z = np.asarray(z, dtype=float)
    jac = np.zeros((3, 3))
    for i in range(3):
        dz = np.zeros(3)
        dz[i] = h
        zp, _ = _map_n(z + dz, p, period)
        zm, _ = _map_n(z - dz, p, period)
        if zp is None or zm is None:
            raise NoCycle("the walker falls next to the cycle (cannot differentiate the map)")
        jac[:, i] = (zp - zm) / (2.0 * h)
    return jac


def fixed_point(z_guess, p: PointMassParams, period: int = 1, tol: float = NEWTON_TOL,
                max_iter: int = 30) -> np.ndarray:
    """Newton iteration on P^period(z) - z = 0 from z_guess (damped when a step falls)."""
    z = np.asarray(z_guess, dtype=float).copy()
    for _ in range(max_iter):
        pz, _ = _map_n(z, p, period)
        if pz is None:
            raise NoCycle(f"the walker falls from {z}")
        res = pz - z
        if np.max(np.abs(res)) < tol:
            return z
        jac = map_jacobian(z, p, period)
        dz = np.linalg.solve(jac - np.eye(3), -res)
        lam = 1.0
        while lam > 1e-3:     # backtrack when the full Newton step leaves the walking region
            trial = z + lam * dz
            if trial[0] > 0.0 and _map_n(trial, p, period)[0] is not None:
                break
            lam *= 0.5
        z = z + lam * dz
    raise NoCycle(f"Newton did not converge to |residual| < {tol} in {max_iter} iterations")


def floquet_multipliers(z_star, p: PointMassParams, period: int = 1) -> np.ndarray:
    """Eigenvalues of the linearised step map at the fixed point, sorted by modulus (largest first)."""
    eig = np.linalg.eigvals(map_jacobian(z_star, p, period))
    return eig[np.argsort(-np.abs(eig))]


@dataclass(frozen=True)
class Gait:
    """A period-n gait and its figures (scaled units: leg lengths, sqrt(leg/g) time)."""

    period: int
    theta0_rad: float
    theta0_rate: float
    phi0_rate: float
    step_length: float           # mean over the period
    step_time: float             # mean over the period
    speed: float                 # step length / step time
    specific_resistance: float   # impact loss / (weight x distance), equals sin(gamma)
    multipliers: tuple[complex, ...]
    old_foot_liftoff_rate: float  # normal velocity of the old stance foot after impact (> 0: lifts off)

    @property
    def state(self) -> np.ndarray:
        return np.array([self.theta0_rad, self.theta0_rate, self.phi0_rate])

    @property
    def max_multiplier(self) -> float:
        return float(max(abs(m) for m in self.multipliers))

    @property
    def stable(self) -> bool:
        return self.max_multiplier < 1.0

    def as_dict(self) -> dict:
        d = asdict(self)
        d["multipliers"] = [[float(m.real), float(m.imag)] for m in self.multipliers]
        d["multiplier_moduli"] = [float(abs(m)) for m in self.multipliers]
        d["stable"] = self.stable
        return d


def gait(z_guess, p: PointMassParams, period: int = 1) -> Gait:
    """Find the period-n gait near z_guess and its figures."""
    z = fixed_point(z_guess, p, period)
    _, steps = _map_n(z, p, period)
    lengths = [s.step_length for s in steps]
    times = [s.step_time for s in steps]
    loss = sum(s.impact["kinetic_energy_before"] - s.impact["kinetic_energy_after"] for s in steps)
    distance = sum(lengths)
    mult = floquet_multipliers(z, p, period)
    return Gait(
        period=period, theta0_rad=float(z[0]), theta0_rate=float(z[1]), phi0_rate=float(z[2]),
        step_length=float(np.mean(lengths)), step_time=float(np.mean(times)),
        speed=float(distance / sum(times)),
        specific_resistance=float(loss / (p.total_mass * distance)),
        multipliers=tuple(complex(m) for m in mult),
        old_foot_liftoff_rate=float(min(s.impact["old_stance_foot_rate_normal"] for s in steps)),
    )
