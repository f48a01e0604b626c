"""The dissipation account's rows in `maxloop sim --dissipation`'s table; the account itself is
sim/plant/dissipation.py (an observer the native loop walks in C)."""
from __future__ import annotations

from typing import Any

from maxloop.sim.plant.dissipation import DissipationObserver  # noqa: F401  (the studies' name for it)

# (label, per-step key, digits) of the lines `maxloop sim --dissipation` adds to its table
TABLE_ROWS = (("energy in: muscle work per step", "muscle_work_per_step_j", 3),
              ("  lost at heel strikes", "heel_strike_loss_per_step_j", 3),
              ("  lost in the chains' damping", "chain_damping_loss_per_step_j", 3),
              ("  lost at the knee stops", "knee_stop_loss_per_step_j", 3),
              ("  lost in the knees' friction", "knee_friction_loss_per_step_j", 3),
              ("  lost rolling (contacts, integrator)", "rolling_loss_per_step_j", 3))


def dissipation_table_rows(summary: dict[str, Any]) -> list[tuple[str, Any, Any, str, int]]:
    """Rows (label, value, reference, unit, digits) for sim.loop.report.gait_table."""
    per_step = (summary.get("dissipation") or {}).get("per_step") or {}
    return [(label, per_step.get(key), None, "J", digits) for label, key, digits in TABLE_ROWS]
