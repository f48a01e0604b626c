"""The oracle of the engine's pneumatics (sim/native/pneumatics.c): valves to muscle pressures
and latch cylinders, as the Python loop stepped them (the model: sim/plant/pneumatics.py's
module text)."""
from __future__ import annotations

import math

from maxloop.firmware.signals import ALL_VALVES  # noqa: F401  (re-exported)
from maxloop.firmware.signals import VALVE_BACK as BACK
from maxloop.firmware.signals import VALVE_FRONT as FRONT
from maxloop.firmware.signals import VALVE_LATCH_INNER as LATCH_INNER
from maxloop.firmware.signals import VALVE_LATCH_OUTER as LATCH_OUTER
from maxloop.sim.plant.params import MaxParams
from oracle.latch_cylinder import CylinderDelay


class Pneumatics:
    def __init__(self, p: MaxParams, valves: int = 0, p_front_mpa: float | None = None,
                 p_back_mpa: float | None = None) -> None:
        self.supply_mpa = p.pneumatics.stage2_mpa
        self.relief_mpa = p.pneumatics.relief_mpa
        self.tau_s = p.muscle_fit.fill_time_constant_s
        self.delay_s = p.latch.cylinder_delay_s
        self._dt_s = -1.0
        self._gain = 0.0
        self.valves = valves & ALL_VALVES
        # pressures as given (a launch state), else settled on the valves; cylinders settled
        self._target_front = self.supply_mpa if valves & FRONT else self.relief_mpa
        self._target_back = self.supply_mpa if valves & BACK else self.relief_mpa
        self.p_front_mpa = self._target_front if p_front_mpa is None else p_front_mpa
        self.p_back_mpa = self._target_back if p_back_mpa is None else p_back_mpa
        self.outer_cylinder = CylinderDelay(self.delay_s, bool(valves & LATCH_OUTER))
        self.inner_cylinder = CylinderDelay(self.delay_s, bool(valves & LATCH_INNER))
        self.events: list[tuple[float, str, str]] = []
        self.fills_front = self.fills_back = 0
        self.latch_strokes_outer = self.latch_strokes_inner = 0

    @property
    def outer_cylinder_on(self) -> bool:
        return self.outer_cylinder.on

    @property
    def inner_cylinder_on(self) -> bool:
        return self.inner_cylinder.on

    def set_supply_mpa(self, supply_mpa: float) -> None:
        """The pressure the second stage can deliver now (sim/plant/gas.py: it falls below 0.6 MPa
        when the canister fails); open muscle valves fill towards it from here on."""
        self.supply_mpa = supply_mpa
        if self.valves & FRONT:
            self._target_front = supply_mpa
        if self.valves & BACK:
            self._target_back = supply_mpa

    def set_valves(self, valves: int, t_s: float) -> None:
        valves &= ALL_VALVES
        changed = valves ^ self.valves
        if not changed:
            return
        self.valves = valves
        if changed & FRONT:
            on = bool(valves & FRONT)
            self._target_front = self.supply_mpa if on else self.relief_mpa
            self.events.append((t_s, "fill" if on else "vent", "front"))
            self.fills_front += on
        if changed & BACK:
            on = bool(valves & BACK)
            self._target_back = self.supply_mpa if on else self.relief_mpa
            self.events.append((t_s, "fill" if on else "vent", "back"))
            self.fills_back += on
        if changed & LATCH_OUTER:
            self.outer_cylinder.valve_edge(bool(valves & LATCH_OUTER), t_s)
        if changed & LATCH_INNER:
            self.inner_cylinder.valve_edge(bool(valves & LATCH_INNER), t_s)

    def gain(self, dt_s: float) -> float:
        """The fraction of the way to its target a pressure goes in dt_s."""
        return 1.0 - math.exp(-dt_s / self.tau_s)

    def step(self, dt_s: float, t_s: float) -> None:
        """Advance from t_s to t_s + dt_s (exact first-order update)."""
        if dt_s != self._dt_s:
            self._dt_s = dt_s
            self._gain = self.gain(dt_s)
        g = self._gain
        self.p_front_mpa += (self._target_front - self.p_front_mpa) * g
        self.p_back_mpa += (self._target_back - self.p_back_mpa) * g
        t_end = t_s + dt_s
        if self.outer_cylinder.step(t_end):
            self.latch_strokes_outer += self.outer_cylinder_on
            self.events.append((t_end, "latch_release" if self.outer_cylinder_on
                                else "latch_return", "outer"))
        if self.inner_cylinder.step(t_end):
            self.latch_strokes_inner += self.inner_cylinder_on
            self.events.append((t_end, "latch_release" if self.inner_cylinder_on
                                else "latch_return", "inner"))
