"""Energy accounting of a walk: CO2, its exergy, the muscles' positive work, cost of transport.

Per run the ledger keeps running totals; at each heel strike the loop marks them, and the
per-step figures are the differences over the steady steps divided by their number:

- CO2 per step (mg): gas drawn from the canister (sim/gas.py).
- Exergy per step (J): each milligram drawn is booked at the pressure it left the regulator
  with, as the isothermal expansion work down to the relief pressure,
  E = m R T ln(p_supply / p_relief)  (208 mg, 293.15 K, 0.6 -> 0.24 MPa: 10.55 J).
- Muscle work per step (J): the positive mechanical work of each muscle group, the time
  integral of max(0, F v) with F the muscle tension and v its shortening speed. Negative
  work (a muscle stretched while pulling) is not subtracted: it is not given back as gas.
- Specific cost of transport: energy / (weight x distance), distance the hip's travel.
- Canister life: the usable gas (until the canister can no longer hold the second-stage
  pressure) divided by the gas per step; in minutes at the measured step period.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

from sim.gas import GasSystem


@dataclass(frozen=True)
class EnergyMark:
    """Running totals at one instant (a heel strike)."""

    time_s: float
    hip_x_m: float
    co2_kg: float
    exergy_j: float
    muscle_work_j: float


@dataclass(frozen=True)
class EnergyReport:
    """Per-step energy figures over `steps` steady steps; keys as in summary.json."""

    steps: int
    co2_per_step_mg: float
    exergy_per_step_j: float
    muscle_work_per_step_j: float
    cost_of_transport: float
    mechanical_cost_of_transport: float
    canister_life_steps: float
    canister_life_min: float
    distance_m: float
    weight_n: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


class EnergyLedger:
    """Running totals for one run: the gas system's account plus the muscles' positive work."""

    def __init__(self, gas: GasSystem) -> None:
        self.gas = gas
        self.muscle_work_j = 0.0
        self.marks: list[EnergyMark] = []

    def add_muscle_power(self, power_w: float, dt_s: float) -> None:
        """Book one muscle group's mechanical power over dt (tension x shortening speed)."""
        if power_w > 0.0:
            self.muscle_work_j += power_w * dt_s

    def mark(self, time_s: float, hip_x_m: float) -> EnergyMark:
        """Record the totals now (call at each heel strike)."""
        m = EnergyMark(time_s=time_s, hip_x_m=hip_x_m, co2_kg=self.gas.supply.drawn_kg,
                       exergy_j=self.gas.supply.exergy_j, muscle_work_j=self.muscle_work_j)
        self.marks.append(m)
        return m


def energy_report(marks: Sequence[EnergyMark], weight_n: float, usable_co2_kg: float,
                  skip_steps: int = 0) -> EnergyReport | None:
    """Per-step figures between mark `skip_steps` and the last mark; None if < 1 step."""
    if weight_n <= 0.0:
        raise ValueError("weight must be positive")
    if len(marks) - skip_steps < 2:
        return None
    first, last = marks[skip_steps], marks[-1]
    steps = len(marks) - 1 - skip_steps
    co2 = (last.co2_kg - first.co2_kg) / steps
    exergy = (last.exergy_j - first.exergy_j) / steps
    work = (last.muscle_work_j - first.muscle_work_j) / steps
    distance = abs(last.hip_x_m - first.hip_x_m)
    period = (last.time_s - first.time_s) / steps
    nan = float("nan")
    life_steps = usable_co2_kg / co2 if co2 > 0.0 else float("inf")
    return EnergyReport(
        steps=steps,
        co2_per_step_mg=co2 * 1e6,
        exergy_per_step_j=exergy,
        muscle_work_per_step_j=work,
        cost_of_transport=exergy * steps / (weight_n * distance) if distance > 0 else nan,
        mechanical_cost_of_transport=work * steps / (weight_n * distance) if distance > 0 else nan,
        canister_life_steps=life_steps,
        canister_life_min=life_steps * period / 60.0,
        distance_m=distance,
        weight_n=weight_n,
    )


SUMMARY_KEYS = ("co2_per_step_mg", "exergy_per_step_j", "muscle_work_per_step_j",
                "cost_of_transport", "mechanical_cost_of_transport", "canister_life_min")
"""The keys the energy figures add to summary.json."""

REFERENCE_KEYS = {
    "co2_per_step_mg": "co2_per_step_mg",
    "exergy_per_step_j": "exergy_per_step_j",
    "muscle_work_per_step_j": "muscle_work_per_step_j",
    "cost_of_transport": "specific_cost_of_transport",
    "mechanical_cost_of_transport": "mechanical_cost_of_transport",
    "canister_life_min": "walking_time_per_canister_min",
}
"""summary.json key -> key of the same figure in the `[energy]` reference section."""
