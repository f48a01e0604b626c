"""Max's parameters: frozen dataclasses loaded from `sim/config/max.toml`, every value checked.

The TOML starts as a copy of the published `reference/max.toml` and adds the model's own
sections (`[muscle_fit]`, `[muscle_model]`, `[foot_arc]`, `[knee]`, `[latch]`, `[chain]`, `[contact]`, `[physics]`,
`[launch_push]`, `[launch_standing]`). Each section maps to one dataclass below; each field
states its unit in its name and its admissible range in its metadata. A missing key, a value of
the wrong type or out of range raises `UserError` naming the file, the section and the key.

Sections this module does not know (for example `[gas]`, `[gyro]`) are kept in
`MaxParams.raw`; other modules parse them with `parse_section(params.raw, name, cls, source)`
and get the same checks.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, get_type_hints

from maxloop.core.config import (DEFAULT_PARAMS_PATH, anyval, between, check_keys, check_sections, nonneg,
                         parse_section, positive, read_toml)
from maxloop.core.errors import UserError


# ---- the published sections -------------------------------------------------------------------
@dataclass(frozen=True)
class BodyParams:
    mass_kg: float = positive(100.0)      # a walking robot's link, not a typo
    inertia_kgm2: float = positive(10.0)   # about its own centre of mass (a link of a 1 m robot)
    length_m: float = positive(5.0)
    com_above_hip_m: float = between(-5.0, 5.0)
    com_forward_m: float = between(-1.0, 1.0)   # THE tuning knob of the study; 0 by default


@dataclass(frozen=True)
class ThighParams:
    mass_kg: float = positive(100.0)      # a walking robot's link, not a typo
    inertia_kgm2: float = positive(10.0)
    length_m: float = positive(5.0)
    com_below_hip_m: float = between(-5.0, 5.0)
    com_forward_m: float = between(-1.0, 1.0)


@dataclass(frozen=True)
class ShankParams:
    mass_kg: float = positive(100.0)      # a walking robot's link, not a typo
    inertia_kgm2: float = positive(10.0)
    length_m: float = positive(5.0)
    com_below_knee_m: float = between(-5.0, 5.0)
    com_forward_m: float = between(-1.0, 1.0)


@dataclass(frozen=True)
class FootParams:
    radius_m: float = positive(5.0)
    forward_offset_m: float = between(-1.0, 1.0)


@dataclass(frozen=True)
class MusclesParams:
    count: int = between(1, 16)
    moment_arm_m: float = positive(1.0)
    leg_to_body_limit_rad: float = positive()
    extension_range: float = between(0.0, 1.0)
    fill_time_constant_s: float = positive()   # published; the fitted one is in [muscle_fit]


@dataclass(frozen=True)
class PneumaticsParams:
    canister_co2_g: float = positive()
    canister_pressure_mpa: float = positive()
    canister_full_mass_kg: float = positive()
    stage1_mpa: float = positive()
    stage2_mpa: float = positive()
    relief_mpa: float = positive()
    valves: int = positive()
    latch_cylinders: int = positive()


@dataclass(frozen=True)
class GaitParams:
    step_length_m: float = positive()
    step_frequency_hz: float = positive()
    speed_m_s: float = positive()
    nominal_clearance_m: float = nonneg()
    body_pitch_max_rad: float = positive()
    interleg_peak_rad: float = positive()
    interleg_at_heelstrike_rad: float = positive()
    knee_extended_after_swing_start_s: float = positive()
    specific_resistance: float = nonneg()


@dataclass(frozen=True)
class EndStateParams:
    interleg_rad: float = anyval()
    interleg_rate_rad_s: float = anyval()
    body_rate_rad_s: float = anyval()


# ---- the model's own sections -----------------------------------------------------------------
@dataclass(frozen=True)
class MuscleFitParams:
    """The five uncertain muscle figures (SPEC "Actuation"), fitted by tools/fit_muscles.py."""
    stiffness_per_mpa_n_m: float = positive()    # N/m of stretch per MPa of gauge-free pressure
    end_stiffness_n_m: float = positive()        # extra N/m beyond maximal extension
    preload_m: float = nonneg()                  # stretch of each muscle with leg along body
    end_damping_n_s_m: float = nonneg()          # N s/m while beyond maximal extension
    fill_time_constant_s: float = positive()     # first-order fill and vent


@dataclass(frozen=True)
class MuscleModelParams:
    force_zero_mpa: float = between(0.0, 0.2)    # pressure at which the muscle force vanishes


@dataclass(frozen=True)
class FootArcParams:
    half_angle_rad: float = between(0.05, 1.5)   # the arc spans +-this about the shank axis
    vertices: int = between(3, 200)              # polygon points along the arc


@dataclass(frozen=True)
class KneeParams:
    max_flexion_rad: float = positive()          # the knee's mechanical flexion limit
    latch_catch_rad: float = positive()          # latch engages when flexion is below this
    latch_play_rad: float = between(0.0, 0.3)    # a latched knee flexes freely up to this
    coulomb_friction_nm: float = between(0.0, 5.0)       # joint friction torque (sim/plant/knee.py)
    viscous_damping_nms_rad: float = between(0.0, 5.0)   # joint damping per rad/s of knee rate


@dataclass(frozen=True)
class LatchParams:
    cylinder_delay_s: float = between(0.0, 0.2)  # valve edge -> latch released / re-armed


@dataclass(frozen=True)
class ChainParams:
    """One chain: stiffness and damping on the angle it transmits, total free play."""
    straight_stiffness_nm_rad: float = positive()
    straight_damping_nms_rad: float = nonneg()
    straight_slack_rad: float = nonneg()
    crossed_stiffness_nm_rad: float = positive()
    crossed_damping_nms_rad: float = nonneg()
    crossed_slack_rad: float = nonneg()


@dataclass(frozen=True)
class ContactParams:
    friction: float = nonneg()
    elasticity: float = between(0.0, 1.0)


@dataclass(frozen=True)
class PhysicsParams:
    step_s: float = between(1e-5, 1e-3)
    gravity_m_s2: float = between(0.1, 30.0)   # > 0: without it nothing falls onto the floor
    solver_iterations: int = between(1, 1000)  # the solver's work per step grows with it
    collision_slop_m: float = between(0.0, 0.01)


@dataclass(frozen=True)
class LaunchParams:
    """An initial state: stance leg, leg angles, rates, which muscle is high.

    Angles are forward positive (clockwise, the robot walking towards +x), so a stance leg
    just after heel strike, its foot ahead of the hip, has a negative angle (docs/plant.md).
    """
    stance: str = anyval()                       # "inner" or "outer"
    stance_leg_angle_rad: float = anyval()
    swing_leg_angle_rad: float = anyval()
    stance_leg_rate_rad_s: float = anyval()
    swing_leg_rate_rad_s: float = anyval()
    swing_knee_flexion_rad: float = nonneg()
    swing_knee_rate_rad_s: float = anyval()
    valves: int = between(0, 15)
    p_front_mpa: float = positive()              # muscle pressures at the launch (absolute)
    p_back_mpa: float = positive()


@dataclass(frozen=True)
class MaxParams:
    body: BodyParams
    thigh: ThighParams
    shank: ShankParams
    foot: FootParams
    muscles: MusclesParams
    pneumatics: PneumaticsParams
    gait: GaitParams
    end_state_sim: EndStateParams
    muscle_fit: MuscleFitParams
    muscle_model: MuscleModelParams
    foot_arc: FootArcParams
    knee: KneeParams
    latch: LatchParams
    chain: ChainParams
    contact: ContactParams
    physics: PhysicsParams
    launch_push: LaunchParams
    launch_standing: LaunchParams
    source: str
    raw: Mapping[str, Any] = field(repr=False, compare=False)

    def replace(self, **sections: Any) -> "MaxParams":
        """A copy with whole sections replaced, e.g. p.replace(body=replace(p.body, ...))."""
        return dataclasses.replace(self, **sections)


# Published sections kept for reference and the reports (docs/plant.md): their keys are
# checked, their values are read where they are used.
REFERENCE_SECTIONS: dict[str, tuple[str, ...]] = {
    "overall": ("mass_kg", "leg_length_m", "height_m"),
    "sensors": ("encoders", "gyro", "foot_switches", "telemetry_hz"),
    "mcu": ("part", "program_words", "ram_bytes", "eeprom_bytes", "hardware_stack_levels", "crystal_hz"),
    "end_state_prototype": ("interleg_rad", "interleg_rate_rad_s", "body_rate_rad_s"),
    "energy": ("co2_per_step_mg", "walking_time_per_canister_min", "exergy_per_step_j",
               "specific_cost_of_transport", "muscle_work_per_step_j", "mechanical_cost_of_transport"),
}


def params_from_mapping(raw: Mapping[str, Any], source: str = "params") -> MaxParams:
    check_sections(raw, source)
    for name, keys in REFERENCE_SECTIONS.items():
        if isinstance(raw.get(name), Mapping):
            check_keys(raw[name], keys, f"[{name}]", source)
    hints = get_type_hints(MaxParams)
    sections = {f.name: parse_section(raw, f.name, hints[f.name], source)
                for f in dataclasses.fields(MaxParams) if f.name not in ("source", "raw")}
    _check_calibrated(raw, source)
    p = MaxParams(**sections, source=source, raw=MappingProxyType(dict(raw)))
    for launch in ("launch_push", "launch_standing"):
        if getattr(p, launch).stance not in ("inner", "outer"):
            raise UserError(f"{source}: [{launch}] stance must be \"inner\" or \"outer\"",
                            "set stance = \"inner\" or stance = \"outer\"")
    if p.pneumatics.relief_mpa >= p.pneumatics.stage2_mpa:
        raise UserError(f"{source}: [pneumatics] relief_mpa must be below stage2_mpa",
                        "the relief pressure is the de-energised muscle pressure (0.24 MPa)")
    return p


def calibrated_figures(params: MaxParams) -> dict[str, tuple[float, str]]:
    """The file's `[calibrated]` section: dotted parameter name -> (its value, what it was fitted
    to). These are the numbers that are not the study's (docs/plant.md, "Calibrated figures");
    a file of published figures only has no such section and gives {}."""
    return {name: (_number_at(params.raw, name, params.source), why)
            for name, why in params.raw.get("calibrated", {}).items()}


def _number_at(raw: Mapping[str, Any], dotted: str, source: str) -> float:
    section, _, key = dotted.partition(".")
    value = raw.get(section, {}).get(key) if isinstance(raw.get(section), Mapping) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"{source}: [calibrated] names {dotted!r}, which is not a number of the file",
                        "name a figure as section.key, e.g. \"body.com_forward_m\"")
    return float(value)


def _check_calibrated(raw: Mapping[str, Any], source: str) -> None:
    section = raw.get("calibrated", {})
    if not isinstance(section, Mapping):
        raise UserError(f"{source}: [calibrated] must be a table of \"section.key\" = \"fitted to ...\"",
                        "see sim/config/max.toml")
    for name, why in section.items():
        _number_at(raw, name, source)
        if not isinstance(why, str) or not why.strip():
            raise UserError(f"{source}: [calibrated] {name!r} must say what it was fitted to (a string)",
                            "e.g. \"body.com_forward_m\" = \"the study's gait (tools/fit_muscles.py)\"")


def load_params(path: Path | str | None = None) -> MaxParams:
    """Load and check the parameter file (default: sim/config/max.toml)."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    return params_from_mapping(read_toml(path), str(path))
