"""The CO2 supply: canister, two regulator stages, relief, and the gas each valve action draws.

The chain, as on the robot (SPEC "Actuation"):

    canister (5.8 MPa while liquid remains) -> stage 1 (1.2 MPa) -> stage 2 (0.6 MPa, one per valve)
        -> FRONT / BACK valve -> two muscles + dead volume      (vented to the 0.24 MPa relief)
        -> LATCH_OUTER / LATCH_INNER valve -> two latch cylinders (vented to the atmosphere)

CO2 is an ideal gas at one fixed temperature T with specific gas constant R = 188.9 J/(kg K),
so a volume V at absolute pressure p holds m = p V / (R T). All pressures are absolute.

- Canister: while liquid is left it sits at the saturation pressure; once the gas left would
  fit the canister as vapour at that pressure (m <= p_sat V_can / (R T)) the liquid is gone
  and the pressure falls with the mass, p = m R T / V_can.
- Regulators: ideal, without droop; each delivers min(set point, its inlet pressure). When
  the canister falls below 0.6 MPa the delivered pressure falls with it, the muscles fill to
  less and get weaker.
- A muscle line (its muscles and the tubing/valve dead volume) draws, while its valve is open,
  exactly the gas needed to raise its content p V / (R T); its volume grows as the muscles
  contract (ideal McKibben braid). A closed valve vents the line to the relief: no draw.
- A latch-cylinder stroke draws bore x stroke at the delivered pressure per cylinder, once per
  switch-on of its valve; the cylinder vents to the atmosphere.

The engine meters every step (sim/native/gas.c; its oracle: tests/oracle/gas.py): `Supply`
and `GasSystem` here write the account's constants and its start into the engine's struct
and read the totals back. The pneumatics (sim/plant/pneumatics.py) owns the muscle pressures. The hook between them is
sim.plant.energy.PlantEnergyMeter: after each plant step it calls `GasSystem.update` with the valve
byte, the two muscle pressures and contractions, and hands `delivered_pressure_pa` to
`Pneumatics.set_supply_mpa` once the canister can no longer hold 0.6 MPa.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from maxloop.firmware import signals
from maxloop.firmware.signals import bit_number
from maxloop.core.config import DEFAULT_PARAMS_PATH, check_keys
from maxloop.core.errors import UserError
from maxloop.sim.plant.engine import ffi, library, ref

R_CO2_J_PER_KG_K = 188.9
"""Specific gas constant of CO2: R_universal 8.314 J/(mol K) / M 0.04401 kg/mol."""

MPA_TO_PA = 1.0e6
CM3_TO_M3 = 1.0e-6
L_TO_M3 = 1.0e-3

# McKibben braid: a muscle stops pulling when its fibres reach this angle (cos^2 = 1/3).
_NEUTRAL_BRAID_COS = 1.0 / math.sqrt(3.0)

DEFAULT_CONFIG = DEFAULT_PARAMS_PATH

# Valve bit numbers (index of the per-valve counters), from the masks of binding/signals.py.
VALVE_FRONT, VALVE_BACK, VALVE_LATCH_OUTER, VALVE_LATCH_INNER = (
    bit_number(m) for m in signals.VALVES)
LATCH_VALVES = (VALVE_LATCH_OUTER, VALVE_LATCH_INNER)
_FRONT_MASK, _BACK_MASK = signals.VALVE_FRONT, signals.VALVE_BACK


@dataclass(frozen=True)
class GasParams:
    """Supply and gas-path figures, from `[pneumatics]`, `[muscles]` and `[gas]` of max.toml."""

    temperature_k: float
    canister_co2_kg: float
    canister_volume_m3: float
    saturation_pa: float
    stage1_pa: float
    stage2_pa: float
    relief_pa: float
    atmosphere_pa: float
    muscles_per_valve: int
    muscle_extended_length_m: float
    muscle_extended_diameter_m: float
    extension_range: float
    cylinders_per_valve: int
    cylinder_bore_m: float
    cylinder_stroke_m: float
    dead_volume_m3: float

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not math.isfinite(value):
                raise UserError(f"gas parameter {name} = {value} is not a finite number",
                                "give a finite number in the parameter file")
        for key, count in (("gas.muscles_per_valve", self.muscles_per_valve),
                           ("gas.cylinders_per_valve", self.cylinders_per_valve)):
            if count < 1:
                raise UserError(f"parameter {key} = {count} must be 1 or more", "give a whole number of 1 or more")
        positive = {
            "gas.temperature_k": self.temperature_k,
            "pneumatics.canister_co2_g": self.canister_co2_kg,
            "gas.canister_volume_l": self.canister_volume_m3,
            "gas.atmosphere_mpa": self.atmosphere_pa,
            "muscle extended length": self.muscle_extended_length_m,
            "gas.muscle_extended_diameter_m": self.muscle_extended_diameter_m,
            "gas.cylinder_bore_m": self.cylinder_bore_m,
            "gas.cylinder_stroke_m": self.cylinder_stroke_m,
        }
        for key, value in positive.items():
            if not value > 0.0:
                raise UserError(f"parameter {key} = {value} must be positive",
                                "set it to a positive value in the parameter file")
        if self.dead_volume_m3 < 0.0:
            raise UserError(f"parameter gas.dead_volume_cm3 = {self.dead_volume_m3 / CM3_TO_M3} "
                            "is negative", "set it to zero or more")
        if not (self.saturation_pa >= self.stage1_pa >= self.stage2_pa > self.relief_pa
                > self.atmosphere_pa):
            raise UserError(
                "pressures must fall along the gas path: canister >= stage 1 >= stage 2 > relief "
                f"> atmosphere, got {self.saturation_pa / MPA_TO_PA}, {self.stage1_pa / MPA_TO_PA}, "
                f"{self.stage2_pa / MPA_TO_PA}, {self.relief_pa / MPA_TO_PA}, "
                f"{self.atmosphere_pa / MPA_TO_PA} MPa",
                "correct [pneumatics] and gas.atmosphere_mpa in the parameter file")
        if not 0.0 < self.extension_range < 1.0 - _NEUTRAL_BRAID_COS:
            raise UserError(f"parameter muscles.extension_range = {self.extension_range} is outside "
                            f"0..{1.0 - _NEUTRAL_BRAID_COS:.3f} (an ideal McKibben braid)",
                            "set it to the usable contraction fraction, e.g. 0.30")
        if self.muscles_per_valve < 1 or self.cylinders_per_valve < 0:
            raise UserError("gas.muscles_per_valve must be >= 1 and gas.cylinders_per_valve >= 0",
                            "correct the [gas] section of the parameter file")

    # ---- derived figures --------------------------------------------------------------
    @property
    def rt_j_per_kg(self) -> float:
        """R T: the p V a kilogram of CO2 occupies (J/kg)."""
        return R_CO2_J_PER_KG_K * self.temperature_k

    @property
    def liquid_gone_below_kg(self) -> float:
        """Canister content at which the last liquid has boiled: vapour at saturation fills it."""
        return self.saturation_pa * self.canister_volume_m3 / self.rt_j_per_kg

    @property
    def usable_co2_kg(self) -> float:
        """Gas that leaves the canister before it can no longer hold the stage-2 pressure."""
        return max(0.0, self.canister_co2_kg - self.stage2_pa * self.canister_volume_m3
                   / self.rt_j_per_kg)

    @property
    def extended_braid_cos(self) -> float:
        """cos of the fibre angle at full extension: the braid reaches the neutral angle
        (54.7 deg) at the full `extension_range` contraction."""
        return _NEUTRAL_BRAID_COS / (1.0 - self.extension_range)

    @property
    def muscle_extended_volume_m3(self) -> float:
        d = self.muscle_extended_diameter_m
        return 0.25 * math.pi * d * d * self.muscle_extended_length_m

    def muscle_volume_m3(self, contraction: float) -> float:
        """Inner volume of one muscle at `contraction` = 1 - length / extended length.

        Ideal braid of fixed fibre length b: L = b cos(a), V = L (b^2 - L^2) / (4 pi n^2), so
        V / V_ext = (1 - e) (1 - (1 - e)^2 c^2) / (1 - c^2) with c = cos(a) at full extension.
        """
        e = min(max(contraction, 0.0), self.extension_range)
        c2 = self.extended_braid_cos ** 2
        s = 1.0 - e
        return self.muscle_extended_volume_m3 * s * (1.0 - s * s * c2) / (1.0 - c2)

    def line_volume_m3(self, contraction: float) -> float:
        """Gas volume behind one muscle valve: its muscles plus the dead volume."""
        return self.muscles_per_valve * self.muscle_volume_m3(contraction) + self.dead_volume_m3

    @property
    def cylinder_volume_m3(self) -> float:
        """Swept volume of one latch cylinder: bore area x stroke."""
        r = 0.5 * self.cylinder_bore_m
        return math.pi * r * r * self.cylinder_stroke_m

    def co2_kg(self, pressure_pa: float, volume_m3: float) -> float:
        """Ideal gas: the CO2 mass in `volume_m3` at absolute `pressure_pa`."""
        return pressure_pa * volume_m3 / self.rt_j_per_kg

    def with_dead_volume_cm3(self, dead_volume_cm3: float) -> "GasParams":
        """A copy with another dead volume (the one calibrated figure)."""
        return replace(self, dead_volume_m3=dead_volume_cm3 * CM3_TO_M3)


# The keys of [gas] (docs/gas.md).
GAS_KEYS = ("temperature_k", "canister_volume_l", "atmosphere_mpa", "muscles_per_valve",
            "muscle_extended_diameter_m", "cylinders_per_valve", "cylinder_bore_m",
            "cylinder_stroke_m", "dead_volume_cm3")


def gas_params_from_config(cfg: dict[str, Any]) -> GasParams:
    """Build GasParams from the parsed max.toml (sections pneumatics, muscles, gas)."""
    try:
        pn, mu, gas = cfg["pneumatics"], cfg["muscles"], cfg["gas"]
        check_keys(gas, GAS_KEYS, "[gas]", "parameter file")
        return GasParams(
            temperature_k=float(gas["temperature_k"]),
            canister_co2_kg=float(pn["canister_co2_g"]) * 1e-3,
            canister_volume_m3=float(gas["canister_volume_l"]) * L_TO_M3,
            saturation_pa=float(pn["canister_pressure_mpa"]) * MPA_TO_PA,
            stage1_pa=float(pn["stage1_mpa"]) * MPA_TO_PA,
            stage2_pa=float(pn["stage2_mpa"]) * MPA_TO_PA,
            relief_pa=float(pn["relief_mpa"]) * MPA_TO_PA,
            atmosphere_pa=float(gas["atmosphere_mpa"]) * MPA_TO_PA,
            muscles_per_valve=int(gas["muscles_per_valve"]),
            # the travel between the two +-limit stops is the extension range of the length
            muscle_extended_length_m=2.0 * float(mu["moment_arm_m"])
            * float(mu["leg_to_body_limit_rad"]) / float(mu["extension_range"]),
            muscle_extended_diameter_m=float(gas["muscle_extended_diameter_m"]),
            extension_range=float(mu["extension_range"]),
            cylinders_per_valve=int(gas["cylinders_per_valve"]),
            cylinder_bore_m=float(gas["cylinder_bore_m"]),
            cylinder_stroke_m=float(gas["cylinder_stroke_m"]),
            dead_volume_m3=float(gas["dead_volume_cm3"]) * CM3_TO_M3,
        )
    except KeyError as err:
        raise UserError(f"parameter file lacks {err} needed by the gas model",
                        "copy the [pneumatics], [muscles] and [gas] sections from "
                        "sim/config/max.toml") from None
    except (TypeError, ValueError, OverflowError) as err:    # int(inf) overflows
        raise UserError(f"a gas parameter is not a number: {err}",
                        "correct the [gas] section of the parameter file") from None


def gas_params_of(max_params: Any) -> GasParams:
    """GasParams from an already loaded sim.plant.params.MaxParams (its raw TOML sections)."""
    return gas_params_from_config(max_params.raw)


def load_gas_params(path: Path | None = None) -> GasParams:
    """Read GasParams from a max.toml-style file (default: sim/config/max.toml)."""
    path = DEFAULT_CONFIG if path is None else Path(path)
    try:
        with open(path, "rb") as fh:
            cfg = tomllib.load(fh)
    except OSError as err:
        raise UserError(f"cannot read parameter file {path}: {err.strerror}",
                        "give the path of an existing max.toml-style file") from None
    except tomllib.TOMLDecodeError as err:
        raise UserError(f"parameter file {path} is not valid TOML: {err}",
                        "fix the syntax at the line named") from None
    return gas_params_from_config(cfg)


def isothermal_exergy_j(mass_kg: float, p_from_pa: float, p_to_pa: float,
                        temperature_k: float) -> float:
    """Work an ideal gas can do expanding isothermally from p_from to p_to:
    m R T ln(p_from / p_to); zero when there is no pressure to spend."""
    if mass_kg <= 0.0 or p_from_pa <= p_to_pa:
        return 0.0
    return mass_kg * R_CO2_J_PER_KG_K * temperature_k * math.log(p_from_pa / p_to_pa)


def _gas_struct():
    """An engine gas account of its own (an `ml_gas *`), for an account outside a walk."""
    library()
    return ffi.new("ml_gas *")


class Supply:
    """The engine's canister and regulators (`c_side`: an `ml_gas`, by default one of its
    own): mass left, pressures, gas handed out."""

    def __init__(self, params: GasParams, co2_kg: float | None = None, *, c_side=None) -> None:
        self.params = params
        self._own = _gas_struct() if c_side is None else None
        self._c = c = c_side if c_side is not None else self._own[0]
        self.initial_co2_kg = params.canister_co2_kg if co2_kg is None else float(co2_kg)
        if self.initial_co2_kg < 0.0:
            raise ValueError("canister content cannot be negative")
        c.r_j_per_kg_k, c.temperature_k, c.rt_j_per_kg = R_CO2_J_PER_KG_K, params.temperature_k, params.rt_j_per_kg
        c.canister_volume_m3, c.saturation_pa = params.canister_volume_m3, params.saturation_pa
        c.stage1_pa, c.stage2_pa, c.relief_pa = params.stage1_pa, params.stage2_pa, params.relief_pa
        c.liquid_gone_below_kg = params.liquid_gone_below_kg
        c.co2_left_kg, c.drawn_kg, c.exergy_j, c.saturated = self.initial_co2_kg, 0.0, 0.0, 0
        library().ml_gas_refresh(ref(c))

    co2_left_kg = property(lambda self: self._c.co2_left_kg)
    drawn_kg = property(lambda self: self._c.drawn_kg)
    exergy_j = property(lambda self: self._c.exergy_j)
    canister_pressure_pa = property(lambda self: self._c.canister_pa)
    delivered_pressure_pa = property(
        lambda self: self._c.delivered_pa,
        doc="What a second stage hands an open valve: 0.6 MPa, or less once the canister fails.")

    @property
    def liquid_left(self) -> bool:
        return self.co2_left_kg > self.params.liquid_gone_below_kg

    @property
    def holding_regulation(self) -> bool:
        return self.delivered_pressure_pa >= self.params.stage2_pa

    def draw(self, mass_kg: float) -> float:
        """Take `mass_kg` of CO2 (or what is left); returns the mass actually taken. The gas
        is booked with the exergy of its expansion from the delivered to the relief pressure."""
        return library().ml_gas_draw(ref(self._c), mass_kg)


class GasSystem:
    """The supply plus the four valve paths, in the engine's struct (`c_side`: a walk's `ml_gas`,
    by default one of its own; `update` steps it outside a walk, host/telemetry_gas.py):
    for each open muscle valve the engine draws the rise of the gas content of that line since
    the last step, and for each latch valve that has just switched on, one stroke of its
    cylinders."""

    def __init__(self, params: GasParams, co2_kg: float | None = None, *, c_side=None) -> None:
        self.params = params
        self.supply = Supply(params, co2_kg, c_side=c_side)
        self._c = c = self.supply._c
        self.started = False
        c.stroke_kg_per_pa = params.cylinders_per_valve * params.cylinder_volume_m3 / params.rt_j_per_kg
        # line gas = p (A s (1 - s^2 c^2) + D), s = 1 - contraction: line_volume_m3 / (R T)
        # folded into constants, for the per-step cost
        c2 = params.extended_braid_cos ** 2
        c.a = params.muscles_per_valve * params.muscle_extended_volume_m3 / (1.0 - c2) / params.rt_j_per_kg
        c.c2 = c2
        c.d = params.dead_volume_m3 / params.rt_j_per_kg
        c.s_min = 1.0 - params.extension_range

    @property
    def delivered_pressure_pa(self) -> float:
        return self.supply.delivered_pressure_pa

    def start(self, valves: int, front_pressure_pa: float, back_pressure_pa: float,
              front_contraction: float, back_contraction: float) -> None:
        """Record the launch state: what the lines hold then was paid for before the run."""
        p, c = self.params, self._c
        c.line_gas_kg[0] = p.co2_kg(front_pressure_pa, p.line_volume_m3(front_contraction))
        c.line_gas_kg[1] = p.co2_kg(back_pressure_pa, p.line_volume_m3(back_contraction))
        c.valves = valves
        self.started = True

    def update(self, valves: int, front_pressure_pa: float, back_pressure_pa: float,
               front_contraction: float, back_contraction: float) -> float:
        """Account one pneumatics step (the engine's); returns the CO2 drawn in it (kg).
        Without a `start` before, the first call only records the state (draws nothing)."""
        if not self.started:
            self.start(valves, front_pressure_pa, back_pressure_pa, front_contraction, back_contraction)
            return 0.0
        return library().ml_gas_update(ref(self._c), valves, front_pressure_pa, back_pressure_pa,
                                       front_contraction, back_contraction)

    switch_on_counts = property(lambda self: list(self._c.switch_on_counts))
    drawn_by_valve_kg = property(lambda self: list(self._c.drawn_by_valve_kg))
