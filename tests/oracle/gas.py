"""The oracle of the engine's gas account (sim/native/gas.c): sim/plant/gas.py's Supply and
GasSystem as the Python loop metered each step (the model: sim/plant/gas.py's module text)."""
from __future__ import annotations

from maxloop.firmware import signals
from maxloop.sim.plant.gas import (LATCH_VALVES, VALVE_BACK, VALVE_FRONT, GasParams, _BACK_MASK, _FRONT_MASK,
                                   isothermal_exergy_j)


class Supply:
    """The canister and its two regulator stages: mass left, pressures, gas handed out."""

    def __init__(self, params: GasParams, co2_kg: float | None = None) -> None:
        self.params = params
        self.co2_left_kg = params.canister_co2_kg if co2_kg is None else float(co2_kg)
        if self.co2_left_kg < 0.0:
            raise ValueError("canister content cannot be negative")
        self.initial_co2_kg = self.co2_left_kg
        self.drawn_kg = 0.0
        self.exergy_j = 0.0
        self._saturated = False
        self._refresh()

    def _refresh(self) -> None:
        p = self.params
        if self._saturated and self.co2_left_kg > p.liquid_gone_below_kg:
            return                      # liquid left: every pressure as it was
        vapour_pa = self.co2_left_kg * p.rt_j_per_kg / p.canister_volume_m3
        self._canister_pa = min(p.saturation_pa, vapour_pa)
        self._delivered_pa = min(p.stage2_pa, min(p.stage1_pa, self._canister_pa))
        self._saturated = self._canister_pa >= p.saturation_pa

    @property
    def canister_pressure_pa(self) -> float:
        return self._canister_pa

    @property
    def delivered_pressure_pa(self) -> float:
        """What a second stage hands an open valve: 0.6 MPa, or less once the canister fails."""
        return self._delivered_pa

    @property
    def liquid_left(self) -> bool:
        return self.co2_left_kg > self.params.liquid_gone_below_kg

    @property
    def holding_regulation(self) -> bool:
        return self._delivered_pa >= self.params.stage2_pa

    def draw(self, mass_kg: float) -> float:
        """Take `mass_kg` of CO2 (or what is left); returns the mass actually taken. The gas
        is booked with the exergy of its expansion from the delivered to the relief pressure."""
        if mass_kg <= 0.0:
            return 0.0
        taken = min(mass_kg, self.co2_left_kg)
        p = self.params
        self.exergy_j += isothermal_exergy_j(taken, self._delivered_pa, p.relief_pa,
                                             p.temperature_k)
        self.co2_left_kg -= taken
        self.drawn_kg += taken
        self._refresh()
        return taken


class GasSystem:
    """Supply plus the four valve paths; fed the valve byte, muscle pressures and contractions.

    `update` is called after each pneumatics step (sim.plant.energy.PlantEnergyMeter does it for
    the plant). It draws, for each open muscle valve, the rise of the gas content of that line
    since the last call, and for each latch valve that has just switched on, one stroke of
    its cylinders.
    """

    def __init__(self, params: GasParams, co2_kg: float | None = None) -> None:
        self.params = params
        self.supply = Supply(params, co2_kg)
        self._line_gas_kg: list[float] | None = None   # set by the first update
        self._valves = 0
        self.switch_on_counts = [0, 0, 0, 0]
        self.drawn_by_valve_kg = [0.0, 0.0, 0.0, 0.0]
        self._stroke_kg_per_pa = (params.cylinders_per_valve * params.cylinder_volume_m3
                                  / params.rt_j_per_kg)
        # line gas = p (A s (1 - s^2 c^2) + D), s = 1 - contraction: line_volume_m3 / (R T)
        # folded into constants, for the per-step cost
        c2 = params.extended_braid_cos ** 2
        self._a = (params.muscles_per_valve * params.muscle_extended_volume_m3
                   / (1.0 - c2) / params.rt_j_per_kg)
        self._c2 = c2
        self._d = params.dead_volume_m3 / params.rt_j_per_kg
        self._s_min = 1.0 - params.extension_range

    @property
    def delivered_pressure_pa(self) -> float:
        return self.supply.delivered_pressure_pa

    @property
    def started(self) -> bool:
        return self._line_gas_kg is not None

    def start(self, valves: int, front_pressure_pa: float, back_pressure_pa: float,
              front_contraction: float, back_contraction: float) -> None:
        """Record the launch state: what the lines hold then was paid for before the run."""
        p = self.params
        self._line_gas_kg = [p.co2_kg(front_pressure_pa, p.line_volume_m3(front_contraction)),
                             p.co2_kg(back_pressure_pa, p.line_volume_m3(back_contraction))]
        self._valves = valves

    def update(self, valves: int, front_pressure_pa: float, back_pressure_pa: float,
               front_contraction: float, back_contraction: float) -> float:
        """Account one pneumatics step; returns the CO2 drawn in it (kg).

        Without a `start` before, the first call only records the state (draws nothing)."""
        if self._line_gas_kg is None:
            self.start(valves, front_pressure_pa, back_pressure_pa, front_contraction,
                       back_contraction)
            return 0.0
        rising = valves & ~self._valves
        self._valves = valves
        drawn = 0.0
        if rising:
            for bit in range(len(signals.VALVES)):
                if rising >> bit & 1:
                    self.switch_on_counts[bit] += 1
            for bit in LATCH_VALVES:
                if rising >> bit & 1:
                    got = self.supply.draw(self._stroke_kg_per_pa
                                           * self.supply.delivered_pressure_pa)
                    self.drawn_by_valve_kg[bit] += got
                    drawn += got
        a, c2, d, s_min = self._a, self._c2, self._d, self._s_min
        line = self._line_gas_kg
        s = 1.0 - front_contraction
        s = s_min if s < s_min else (1.0 if s > 1.0 else s)
        gas = front_pressure_pa * (a * s * (1.0 - s * s * c2) + d)
        if valves & _FRONT_MASK and gas > line[0]:
            got = self.supply.draw(gas - line[0])
            self.drawn_by_valve_kg[VALVE_FRONT] += got
            drawn += got
        line[0] = gas
        s = 1.0 - back_contraction
        s = s_min if s < s_min else (1.0 if s > 1.0 else s)
        gas = back_pressure_pa * (a * s * (1.0 - s * s * c2) + d)
        if valves & _BACK_MASK and gas > line[1]:
            got = self.supply.draw(gas - line[1])
            self.drawn_by_valve_kg[VALVE_BACK] += got
            drawn += got
        line[1] = gas
        return drawn
