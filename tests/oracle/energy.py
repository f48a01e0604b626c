"""The oracle of the engine's gas and energy account (sim/native/gas.c): sim/plant/energy.py's
ledger, meter and observer as the Python loop ran them every step."""
from __future__ import annotations

from typing import Any

from maxloop.sim.plant.energy import MPA, EnergyMark
from maxloop.sim.plant.energy import GasObserver as _GasObserver
from maxloop.sim.plant.gas import GasParams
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


class GasObserver(_GasObserver):
    """The product's gas observer over the oracle's meter, metering every step in Python."""

    METER = PlantEnergyMeter

    def on_start(self, cosim: Any) -> None:
        super().on_start(cosim)
        supply, ledger = self.meter.gas.supply, self.meter.ledger
        self._row = lambda: (supply.drawn_kg, supply.exergy_j, ledger.muscle_work_j,
                             supply.delivered_pressure_pa)

    def on_step(self, cosim: Any) -> None:
        self.meter.after_step(cosim.dt_s)
        self._rows.append(self._row())
