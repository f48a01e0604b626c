"""The interleg-rate window: starts on the end-state section at the fixed point with only the
interleg rate changed, and whether the walker comes back to its cycle (issue 23, item 2).

The study says the interleg rate just before heel strike hardly matters: the muscles drive the
interleg angle to its end position whatever the swing leg's initial velocity. On the section
(sim/studies/endstate.py) a state is three numbers, and which two are held while the interleg
rate φ̇ moves decides what the change is (with the bisecting hip, ψ̇ = (ξ̇ + swing rate) / 2 and
φ̇ = ξ̇ − swing rate):

- `body`: the body rate ψ̇ held, as in the study's end-state coordinates (φ, φ̇, ψ̇): the
  stance leg's rate moves by φ̇/2 and the swing leg's by −φ̇/2. A change of φ̇ is then a change
  of the walker's forward speed, its kinetic energy;
- `stance`: the stance leg's rate ξ̇ held: only the swing leg's rate moves, what the muscles
  act on;
- `swing`: the swing leg's rate held: only the stance leg's rate moves.

Each start walks as the basin's do (sim/studies/basin.py `walk_from`: the deterministic walker,
`walks` when it is back within RETURN_TOL of the fixed point on two crossings in a row).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping, Sequence

from maxloop.core.errors import UserError
from maxloop.sim.studies.basin import StartSpec, walk_from
from maxloop.sim.studies.endstate import EndState

HOLDS = ("body", "stance", "swing")
# the issue's range of interleg rates just before heel strike, rad/s
ISSUE_RATES_RAD_S = tuple(-2.0 + 0.25 * k for k in range(9))


def start_at_rate(fixed: EndState, interleg_rate_rad_s: float, hold: str) -> EndState:
    """The fixed point with its interleg rate set to `interleg_rate_rad_s`, `hold` kept."""
    if hold == "body":
        psi = fixed.body_rate_rad_s
        xi = psi + 0.5 * interleg_rate_rad_s
    elif hold == "stance":
        xi = fixed.stance_rate_rad_s
        psi = xi - 0.5 * interleg_rate_rad_s
    elif hold == "swing":
        swing = fixed.swing_rate_rad_s
        xi = swing + interleg_rate_rad_s
        psi = 0.5 * (xi + swing)
    else:
        raise UserError(f"hold {hold!r}: no such state", f"hold one of {', '.join(HOLDS)}")
    return replace(fixed, body_rate_rad_s=psi, stance_rate_rad_s=xi)


def rate_window(doc: Mapping[str, Any], source: str, fixed: EndState, hold: str,
                rates_rad_s: Sequence[float] = ISSUE_RATES_RAD_S, max_strides: int = 10) -> list[dict[str, Any]]:
    """One row per interleg rate: the start and its outcome (basin.walk_from)."""
    rows = []
    for rate in rates_rad_s:
        start = start_at_rate(fixed, rate, hold)
        out = walk_from(StartSpec(doc=doc, source=source, start=start, fixed=fixed, max_strides=max_strides))
        rows.append({"hold": hold, "interleg_rate_rad_s": rate, "body_rate_rad_s": start.body_rate_rad_s,
                     "stance_rate_rad_s": start.stance_rate_rad_s, "swing_rate_rad_s": start.swing_rate_rad_s,
                     "outcome": out["outcome"], "strides": out["strides"]})
    return rows
