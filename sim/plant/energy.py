"""Energy accounting of a walk: CO2, its exergy, the muscles' work, cost of transport.

Per run the ledger keeps running totals; at each heel strike the loop marks them, and the
per-step figures are the differences over the steady steps divided by their number:

- CO2 per step (mg): gas drawn from the canister (sim/plant/gas.py).
- Exergy per step (J): each milligram drawn is booked at the pressure it left the regulator
  with, as the isothermal expansion work down to the relief pressure,
  E = m R T ln(p_supply / p_relief)  (208 mg, 293.15 K, 0.6 -> 0.24 MPa: 10.55 J).
- Muscle work per step (J): the net positive mechanical work the muscles deliver to the
  legs, the time integral of F v summed over both muscle groups (F tension, v shortening
  speed). A muscle is a spring: while it is stretched it stores work it gives back when it
  shortens, and that cycling is no net delivery; what remains over a step is the work the
  pressure changes put in (it makes up the impact and damping losses). The gross positive
  work, the integral of max(0, F v) per group, is booked too (`muscle_positive_work_j`).
- Specific cost of transport: energy / (weight x distance), distance the hip's travel.
- Canister life: the usable gas (until the canister can no longer hold the second-stage
  pressure) divided by the gas per step; in minutes at the measured step period.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from maxloop.core.errors import UserError
from maxloop.sim.plant.blocks import Rows
from maxloop.sim.plant.gas import GasParams, GasSystem, gas_params_of

MPA = 1.0e6


@dataclass(frozen=True)
class EnergyMark:
    """Running totals at one instant (a heel strike)."""

    time_s: float
    hip_x_m: float
    co2_kg: float
    exergy_j: float
    muscle_work_j: float
    muscle_positive_work_j: float = 0.0


@dataclass(frozen=True)
class EnergyReport:
    """Per-step energy figures over `steps` steady steps; keys as in summary.json."""

    steps: int
    co2_per_step_mg: float
    exergy_per_step_j: float
    muscle_work_per_step_j: float
    muscle_positive_work_per_step_j: float
    cost_of_transport: float
    mechanical_cost_of_transport: float
    canister_life_steps: float
    canister_life_min: float
    distance_m: float
    weight_n: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


class EnergyLedger:
    """Running totals for one run: the gas system's account plus the muscles' work (read from
    the engine's account, which books the muscles' power every step)."""

    def __init__(self, gas: GasSystem) -> None:
        self.gas = gas
        self.marks: list[EnergyMark] = []

    muscle_work_j = property(lambda self: self.gas._c.muscle_work_j,
                             doc="net: the integral of F v over both groups")
    muscle_positive_work_j = property(lambda self: self.gas._c.muscle_positive_work_j,
                                      doc="gross: the integral of max(0, F v) per group")

    def mark(self, time_s: float, hip_x_m: float) -> EnergyMark:
        """Record the totals now (call at each heel strike)."""
        m = EnergyMark(time_s=time_s, hip_x_m=hip_x_m, co2_kg=self.gas.supply.drawn_kg,
                       exergy_j=self.gas.supply.exergy_j, muscle_work_j=self.muscle_work_j,
                       muscle_positive_work_j=self.muscle_positive_work_j)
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
    gross = (last.muscle_positive_work_j - first.muscle_positive_work_j) / steps
    distance = abs(last.hip_x_m - first.hip_x_m)
    period = (last.time_s - first.time_s) / steps
    nan = float("nan")
    life_steps = usable_co2_kg / co2 if co2 > 0.0 else float("inf")
    return EnergyReport(
        steps=steps,
        co2_per_step_mg=co2 * 1e6,
        exergy_per_step_j=exergy,
        muscle_work_per_step_j=work,
        muscle_positive_work_per_step_j=gross,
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


def model_weight_n(max_params: Any) -> float:
    """Weight of the 2-D model: body plus both thighs and shanks, times gravity."""
    p = max_params
    mass_kg = p.body.mass_kg + 2.0 * (p.thigh.mass_kg + p.shank.mass_kg)
    return mass_kg * p.physics.gravity_m_s2


class PlantEnergyMeter:
    """Wires the gas account and the muscle work to the plant, in the plant's engine struct:
    the engine meters every step (sim/native/gas.c: the valve byte and muscle pressures of the
    pneumatics, the leg-to-body angle and rate; it draws gas, books the muscles' power and
    hands the second stage's delivered pressure back to the pneumatics when the canister
    fails). `after_step` meters one step of a plant stepped alone (`Robot.step`)."""

    def __init__(self, robot: Any, gas_params: GasParams, co2_kg: float | None = None) -> None:
        m = self._m = robot.m
        if m.gas.on:
            raise UserError("this walk keeps a gas account already: the engine keeps one a walk",
                            "meter each gas parameter set in a walk of its own")
        self._robot = robot
        self.gas = GasSystem(gas_params, co2_kg, c_side=m.gas)
        self.ledger = EnergyLedger(self.gas)
        self._muscle = robot.muscle
        pn = robot.pneumatics
        g = m.gas
        g.pa_per_mpa = MPA
        g.supply_mpa = pn.supply_mpa
        g.fails_below_kg = gas_params.stage2_pa * gas_params.canister_volume_m3 / gas_params.rt_j_per_kg
        g.muscle_extended_length_m = self._muscle.extended_length_m
        g.muscle_work_j = g.muscle_positive_work_j = 0.0
        delivered_mpa = self.gas.delivered_pressure_pa / MPA
        if delivered_mpa != g.supply_mpa:
            g.supply_mpa = delivered_mpa
            pn.set_supply_mpa(delivered_mpa)
        self.gas.start(pn.valves, pn.p_front_mpa * MPA, pn.p_back_mpa * MPA,
                       *self._muscle.contractions(robot.outer_thigh.angle - robot.body.angle))
        g.on = 1

    def after_step(self, dt_s: float) -> None:
        """Meter the plant's last step (of dt_s), in the engine."""
        self._m.dt_s = dt_s
        self._robot.lib.ml_plant_gas_step(self._m)


class GasObserver:
    """The gas and energy account as an observer of sim.loop.cosim.Cosim (its Observer hooks):
    the engine meters every physics step (one account a walk); this marks every heel strike
    and gives summary.json its energy keys (SUMMARY_KEYS at the top level, the details under
    "energy")."""

    METER = PlantEnergyMeter         # what meters the plant (tests/oracle/energy.py: its oracle)

    def __init__(self, co2_kg: float | None = None, gas_params: GasParams | None = None) -> None:
        """`co2_kg`: canister content at the start (default full); `gas_params`: instead of
        the run's parameter file (tools/calibrate_gas.py meters one walk several ways, a
        walk each)."""
        self.co2_kg = co2_kg
        self._gas_params_override = gas_params
        self.meter: PlantEnergyMeter | None = None
        self._strike_marks: dict[float, EnergyMark] = {}
        self._weight_n = 0.0
        self._supply_min_mpa = float("inf")

    def on_start(self, cosim: Any) -> None:
        if self.meter is not None:          # a further run() of the same cosim: carry on
            return
        params = cosim.params
        self.gas_params = self._gas_params_override or gas_params_of(params)
        self.meter = self.METER(cosim.robot, self.gas_params, self.co2_kg)
        self._weight_n = model_weight_n(params)
        self._reference = dict(params.raw.get("energy", {}))
        # per step: (drawn kg, exergy J, muscle work J, delivered Pa), cumulative, in blocks
        # from the engine (sim/native/gas.c, sim/loop/native.py)
        self._rows = Rows(4)
        self.append_block = self._rows.append_block

    @property
    def pending_rows(self) -> int:
        """Rows held since the trace's last chunk."""
        return len(self._rows)

    def drain_truth_columns(self) -> dict[str, np.ndarray]:
        """Per physics step since the last call, cumulative: the OBSERVER_COLUMNS of the gas
        account (sim/loop/trace.py); the trace takes them at every chunk."""
        rows = self._rows.take()
        return {"co2_drawn_mg": rows[:, 0] * 1e6, "exergy_j": rows[:, 1],
                "muscle_work_j": rows[:, 2], "supply_mpa": rows[:, 3] * 1e-6}

    def on_heel_strike(self, cosim: Any, strike: Any) -> None:
        body = cosim.robot.body
        self._strike_marks[strike.t_s] = self.meter.ledger.mark(strike.t_s, body.position.x)

    def report(self, gait: Any) -> EnergyReport | None:
        """Per-step figures over the gait's steady steps (the heel strikes it kept)."""
        marks = [self._strike_marks[h.t_s] for h in gait.heel_strikes
                 if h.t_s in self._strike_marks]
        skip = gait.steady_skip_steps if len(marks) - 1 > gait.steady_skip_steps else 0
        return energy_report(marks, self._weight_n, self.gas_params.usable_co2_kg, skip)

    def summary(self, result: Any) -> dict[str, Any]:
        rep = self.report(result.gait)
        s = self.meter.gas.supply
        out: dict[str, Any] = {k: (getattr(rep, k) if rep is not None else None)
                               for k in SUMMARY_KEYS}
        out["energy"] = {
            "per_step": rep.as_dict() if rep is not None else None,
            "co2_total_mg": s.drawn_kg * 1e6,
            "exergy_total_j": s.exergy_j,
            "muscle_work_total_j": self.meter.ledger.muscle_work_j,
            "canister_start_g": s.initial_co2_kg * 1e3,
            "canister_left_g": s.co2_left_kg * 1e3,
            "supply_end_mpa": s.delivered_pressure_pa / MPA,
            "regulation_held": s.holding_regulation,
            "valve_switch_ons": list(self.meter.gas.switch_on_counts),
            "co2_by_valve_mg": [m * 1e6 for m in self.meter.gas.drawn_by_valve_kg],
            "dead_volume_cm3": self.gas_params.dead_volume_m3 * 1e6,
            "temperature_k": self.gas_params.temperature_k,
            "reference": {k: self._reference.get(v) for k, v in REFERENCE_KEYS.items()},
        }
        return out


# (label, summary key, unit, digits) of the energy lines in `maxloop sim`'s table
TABLE_ROWS: tuple[tuple[str, str, str, int], ...] = (
    ("CO2 per step", "co2_per_step_mg", "mg", 1),
    ("exergy per step (0.6 -> 0.24 MPa)", "exergy_per_step_j", "J", 2),
    ("muscle work per step (net)", "muscle_work_per_step_j", "J", 2),
    ("cost of transport (exergy)", "cost_of_transport", "", 3),
    ("cost of transport (mechanical)", "mechanical_cost_of_transport", "", 4),
    ("walking time per canister", "canister_life_min", "min", 1),
)


def energy_table_rows(summary: Mapping[str, Any]) -> list[tuple[str, Any, Any, str, int]]:
    """Rows (label, value, reference, unit, digits) for sim.loop.report.gait_table."""
    ref = (summary.get("energy") or {}).get("reference") or {}
    return [(label, summary.get(key), ref.get(key), unit, digits)
            for label, key, unit, digits in TABLE_ROWS]
