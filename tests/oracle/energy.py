"""The oracle of the engine's gas and energy account (sim/native/gas.c): sim/plant/energy.py's
ledger, meter and observer as the Python loop ran them every step."""
from __future__ import annotations

from typing import Any

import numpy as np

from maxloop.sim.plant.blocks import Rows
from maxloop.sim.plant.energy import (MPA, REFERENCE_KEYS, SUMMARY_KEYS, EnergyMark, EnergyReport, energy_report,
                                      model_weight_n)
from maxloop.sim.plant.gas import GasParams, gas_params_of
from oracle.gas import GasSystem


class EnergyLedger:
    """Running totals for one run: the gas system's account plus the muscles' work."""

    def __init__(self, gas: GasSystem) -> None:
        self.gas = gas
        self.muscle_work_j = 0.0            # net: the integral of F v over both groups
        self.muscle_positive_work_j = 0.0   # gross: the integral of max(0, F v) per group
        self.marks: list[EnergyMark] = []

    def add_muscle_power(self, power_w: float, dt_s: float) -> None:
        """Book one muscle group's mechanical power over dt (tension x shortening speed)."""
        self.muscle_work_j += power_w * dt_s
        if power_w > 0.0:
            self.muscle_positive_work_j += power_w * dt_s

    def mark(self, time_s: float, hip_x_m: float) -> EnergyMark:
        """Record the totals now (call at each heel strike)."""
        m = EnergyMark(time_s=time_s, hip_x_m=hip_x_m, co2_kg=self.gas.supply.drawn_kg,
                       exergy_j=self.gas.supply.exergy_j, muscle_work_j=self.muscle_work_j,
                       muscle_positive_work_j=self.muscle_positive_work_j)
        self.marks.append(m)
        return m


class PlantEnergyMeter:
    """Wires the gas account and the muscle work to the plant; call `after_step` after each
    `Robot.step`. It reads the valve byte and muscle pressures of the pneumatics, the
    leg-to-body angle and rate, draws gas, books the muscles' power, and hands the
    second stage's delivered pressure back to the pneumatics (it falls when the canister
    fails)."""

    def __init__(self, robot: Any, gas_params: GasParams, co2_kg: float | None = None) -> None:
        self.gas = GasSystem(gas_params, co2_kg)
        self.ledger = EnergyLedger(self.gas)
        self._muscle = robot.muscle
        self._pn = robot.pneumatics
        self._outer, self._body = robot.outer_thigh, robot.body
        self._supply_mpa = self._pn.supply_mpa
        self._supply = self.gas.supply
        self._book = self.ledger.add_muscle_power
        self._fails_below_kg = (gas_params.stage2_pa * gas_params.canister_volume_m3
                                / gas_params.rt_j_per_kg)
        self._feed_supply()
        pn = self._pn
        self.gas.start(pn.valves, pn.p_front_mpa * MPA, pn.p_back_mpa * MPA,
                       *self._muscle.contractions(self._outer.angle - self._body.angle))

    def _feed_supply(self) -> None:
        delivered_mpa = self.gas.delivered_pressure_pa / MPA
        if delivered_mpa != self._supply_mpa:
            self._supply_mpa = delivered_mpa
            self._pn.set_supply_mpa(delivered_mpa)

    def after_step(self, dt_s: float) -> None:
        pn, mu = self._pn, self._muscle
        o, b = self._outer, self._body
        alpha = o.angle - b.angle
        rate = o.angular_velocity - b.angular_velocity
        pf, pb = pn.p_front_mpa, pn.p_back_mpa
        cf, cb = mu.contractions(alpha)
        self.gas.update(pn.valves, pf * MPA, pb * MPA, cf, cb)
        # FRONT shortens at arm x rate, BACK at minus that (sim/plant/muscle.py geometry)
        r = mu.arm_m
        v = r * rate
        ff = mu.force_n(mu.preload_m - r * alpha, -v, pf)
        fb = mu.force_n(mu.preload_m + r * alpha, v, pb)
        book = self._book
        book(ff * v, dt_s)
        book(-fb * v, dt_s)
        if self._supply.co2_left_kg < self._fails_below_kg:
            self._feed_supply()


class GasObserver:
    """The gas and energy account as an observer of sim.loop.cosim.Cosim (its Observer hooks):
    meters every physics step, marks every heel strike, and gives summary.json its energy
    keys (SUMMARY_KEYS at the top level, the details under "energy")."""

    def __init__(self, co2_kg: float | None = None, gas_params: GasParams | None = None) -> None:
        """`co2_kg`: canister content at the start (default full); `gas_params`: instead of
        the run's parameter file (tools/calibrate_gas.py meters one walk several ways)."""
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
        self.meter = PlantEnergyMeter(cosim.robot, self.gas_params, self.co2_kg)
        self._weight_n = model_weight_n(params)
        self._dt_s = cosim.dt_s
        self._after_step = self.meter.after_step
        self._reference = dict(params.raw.get("energy", {}))
        # per step: (drawn kg, exergy J, muscle work J, delivered Pa), cumulative; the native
        # loop (sim/native/gas.c) hands over whole blocks of them instead (`append_block`)
        self._rows = Rows(4)
        self.append_block = self._rows.append_block
        supply, ledger = self.meter.gas.supply, self.meter.ledger
        self._row = lambda: (supply.drawn_kg, supply.exergy_j, ledger.muscle_work_j,
                             supply.delivered_pressure_pa)

    def on_step(self, cosim: Any) -> None:
        self._after_step(self._dt_s)
        self._rows.append(self._row())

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


