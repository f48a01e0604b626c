"""The specific resistance of Table IV: energy per step / (weight x step length), with which energy.

Table IV gives Max's specific resistance as 0.2 ([gait] specific_resistance) without saying
which energy it divides. A walk's summary offers five energies per steady step, each divided
by the same weight x distance (the 2-D model's weight, the hip's travel: sim/plant/energy.py):

- `gas_isentropic`: the CO2 drawn per step as a closed volume expanding adiabatically and
  reversibly (no heat exchanged, as in a fill or vent of some tens of milliseconds) from the
  second stage to the relief pressure: its work p dV is its internal energy's drop,
  W = m R T / (k - 1) (1 - (p_relief / p_stage2)^((k - 1) / k)), k CO2's ratio of specific
  heats. 208 mg, 293.15 K, 0.6 -> 0.24 MPa: 7.4 J, **0.20** on the default walker: the one
  that reproduces Table IV;
- `gas_exergy`: the same gas expanding isothermally (its exergy, 10.6 J): the cost of
  transport of Sect. VII-D, 0.29 here (0.32 in the study);
- `muscle_net_work`: the muscles' net work (0.5 J): the mechanical cost of transport, 0.014;
- `muscle_positive_work`: the muscles' gross positive work, the integral of max(0, F v) per
  group (1.4 J): 0.037;
- `dissipated` (with `--dissipation` only): what the heel strikes, knee stops, knees'
  friction and damping, chains' damping and rolling take per step, the point-mass model's
  "impact loss / (weight x distance)" = sin(gamma) of the equivalent slope
  (docs/pointmass.md): 0.014.

The isentropic figure assumes the regulator holds the second stage (as the exergy's booking
does while `energy.regulation_held`); it scales with the CO2 per step, which the dead volume
was calibrated to (docs/gas.md).
"""
from __future__ import annotations

from typing import Any, Mapping

from maxloop.sim.plant.gas import R_CO2_J_PER_KG_K

# CO2's ratio of specific heats cp / cv near room temperature (cp 0.846, cv 0.657 kJ/(kg K)
# at 300 K, ideal gas at low pressure): the exponent of its adiabatic expansion.
CO2_HEAT_CAPACITY_RATIO = 1.289

DEFINITION = "gas_isentropic"       # the candidate that reproduces Table IV's 0.2
CANDIDATES = ("gas_isentropic", "gas_exergy", "muscle_net_work", "muscle_positive_work", "dissipated")


def isentropic_work_j(mass_kg: float, p_from_pa: float, p_to_pa: float, temperature_k: float,
                      ratio: float = CO2_HEAT_CAPACITY_RATIO) -> float:
    """Work p dV of `mass_kg` of CO2 (ideal gas at `temperature_k` before) expanding adiabatically
    and reversibly as a closed volume from `p_from_pa` to `p_to_pa`."""
    if not (p_from_pa > p_to_pa > 0.0 and ratio > 1.0):
        raise ValueError("an expansion needs p_from > p_to > 0 and a heat capacity ratio above 1")
    rt = R_CO2_J_PER_KG_K * temperature_k
    return mass_kg * rt / (ratio - 1.0) * (1.0 - (p_to_pa / p_from_pa) ** ((ratio - 1.0) / ratio))


def resistance_section(summary: Mapping[str, Any], gas_params: Any, reference: float | None) -> dict[str, Any]:
    """summary.json's `specific_resistance` (the chosen definition's value) and
    `specific_resistance_candidates` (every candidate's energy per step and ratio), from the
    summary's energy section (and its dissipation section, if the walk had one); None values
    where the walk had no steady step."""
    per_step = (summary.get("energy") or {}).get("per_step")
    if not per_step or not per_step.get("distance_m") or not per_step.get("steps"):
        return {"specific_resistance": None, "specific_resistance_candidates": None}
    weight_distance_j = per_step["weight_n"] * per_step["distance_m"] / per_step["steps"]
    energies: dict[str, float | None] = {
        "gas_isentropic": isentropic_work_j(per_step["co2_per_step_mg"] * 1e-6, gas_params.stage2_pa,
                                            gas_params.relief_pa, gas_params.temperature_k),
        "gas_exergy": per_step["exergy_per_step_j"],
        "muscle_net_work": per_step["muscle_work_per_step_j"],
        "muscle_positive_work": per_step["muscle_positive_work_per_step_j"],
        "dissipated": None,
    }
    lost = ((summary.get("dissipation") or {}).get("per_step")) or None
    if lost:
        energies["dissipated"] = sum(v for k, v in lost.items() if k.endswith("_loss_per_step_j"))
    candidates = {name: {"energy_per_step_j": e,
                         "specific_resistance": None if e is None else e / weight_distance_j}
                  for name, e in energies.items()}
    return {"specific_resistance": candidates[DEFINITION]["specific_resistance"],
            "specific_resistance_candidates": {"definition": DEFINITION, "reference": reference,
                                               "weight_n": per_step["weight_n"],
                                               "step_length_m": per_step["distance_m"] / per_step["steps"],
                                               **candidates}}


def candidate_rows(summary: Mapping[str, Any]) -> list[tuple[str, Any, Any, str, int]]:
    """Rows (label, value, reference, unit, digits) for sim.loop.report.gait_table: the chosen
    specific resistance beside Table IV's, then the other candidates."""
    found = summary.get("specific_resistance_candidates") or {}
    rows: list[tuple[str, Any, Any, str, int]] = [
        ("specific resistance (isentropic gas work)", summary.get("specific_resistance"),
         found.get("reference"), "", 3)]
    for name, label in (("gas_exergy", "  ... with the gas's exergy"),
                        ("muscle_positive_work", "  ... with the muscles' gross work"),
                        ("dissipated", "  ... with the energy dissipated")):
        value = (found.get(name) or {}).get("specific_resistance")
        if value is not None:
            rows.append((label, value, None, "", 3))
    return rows
