"""Parameters of the point-mass walker, loaded from `sim/config/pointmass.toml`.

Scaled units throughout: lengths in leg lengths, masses as fractions of (pelvis + body),
gravity 1, time in sqrt(leg / g). Angles in radians.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maxloop.core.config import CONFIG_DIR, read_toml
from maxloop.core.errors import UserError

DEFAULT_CONFIG_PATH = CONFIG_DIR / "pointmass.toml"

_PARAM_KEYS = ("foot_mass", "body_mass", "body_length", "hip_spring", "slope_rad")
_CYCLE_KEYS = ("theta0_rad", "phi0_rad", "theta0_rate", "phi0_rate")


@dataclass(frozen=True)
class PointMassParams:
    """Table I of the study (scaled units).

    foot_mass:   m_f, each foot (fraction of pelvis + body mass)
    body_mass:   m_b, body point mass; the pelvis (hip) carries 1 - m_b
    body_length: l_b, hip to body mass (leg lengths)
    hip_spring:  k, torsional spring on the interleg angle phi (scaled torque per rad)
    slope_rad:   gamma, slope angle (rad, downhill in the walking direction)
    """

    foot_mass: float
    body_mass: float
    body_length: float
    hip_spring: float
    slope_rad: float

    @property
    def hip_mass(self) -> float:
        return 1.0 - self.body_mass

    @property
    def total_mass(self) -> float:
        """Pelvis + body + both feet."""
        return 1.0 + 2.0 * self.foot_mass

    def replace(self, **changes: float) -> "PointMassParams":
        return validated(dataclasses.replace(self, **changes))


@dataclass(frozen=True)
class ReferenceCycle:
    """Table II: the published limit cycle, states just after heel strike."""

    theta0_rad: float
    phi0_rad: float
    theta0_rate: float
    phi0_rate: float

    def state(self) -> np.ndarray:
        """As the step-map state (theta0, theta0_rate, phi0_rate)."""
        return np.array([self.theta0_rad, self.theta0_rate, self.phi0_rate])


def validated(p: PointMassParams) -> PointMassParams:
    problems = [f"{f.name} {getattr(p, f.name)} must be a finite number"
                for f in dataclasses.fields(p) if isinstance(getattr(p, f.name), float)
                and not math.isfinite(getattr(p, f.name))]
    if problems:                      # a nan passes every comparison below, and spins a solver
        raise UserError("bad point-mass parameters: " + "; ".join(problems),
                        "correct the values in the parameter file or on the command line")
    if not 0.0 <= p.body_mass < 1.0:
        problems.append(f"body_mass {p.body_mass} must be in [0, 1) (the pelvis carries 1 - m_b)")
    if not 0.0 <= p.foot_mass <= 10.0:
        problems.append(f"foot_mass {p.foot_mass} must be in [0, 10] (scaled by the pelvis's)")
    if not 0.0 <= p.body_length <= 10.0:
        problems.append(f"body_length {p.body_length} must be in [0, 10] leg lengths")
    if not 0.0 <= p.hip_spring <= 100.0:
        problems.append(f"hip_spring {p.hip_spring} must be in [0, 100]")
    if not -0.5 < p.slope_rad < 0.5:
        problems.append(f"slope_rad {p.slope_rad} must be a small angle in (-0.5, 0.5) rad")
    if problems:
        raise UserError("bad point-mass parameters: " + "; ".join(problems),
                        "correct the values in the parameter file or on the command line")
    return p


def _read(path: Path) -> dict:
    return read_toml(path, what="point-mass parameter file", example=DEFAULT_CONFIG_PATH)


def _section(data: dict, name: str, keys: tuple[str, ...], path: Path) -> dict[str, float]:
    table = data.get(name)
    if not isinstance(table, dict):
        raise UserError(f"{path} has no [{name}] table", f"add [{name}] with {', '.join(keys)}")
    missing = [k for k in keys if k not in table]
    if missing:
        raise UserError(f"{path} [{name}] lacks {', '.join(missing)}",
                        f"add the missing keys (see {DEFAULT_CONFIG_PATH})")
    try:
        return {k: float(table[k]) for k in keys}
    except (TypeError, ValueError):
        raise UserError(f"{path} [{name}] has a non-numeric value", "use plain numbers") from None


def load_params(path: Path | str | None = None) -> PointMassParams:
    """Table I parameters from the TOML file (the default: `sim/config/pointmass.toml`)."""
    path = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    return validated(PointMassParams(**_section(_read(path), "parameters", _PARAM_KEYS, path)))


def load_reference_cycle(path: Path | str | None = None) -> ReferenceCycle:
    """Table II limit cycle from the TOML file."""
    path = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    return ReferenceCycle(**_section(_read(path), "limit_cycle", _CYCLE_KEYS, path))
