"""Settings of the closed loop, read from the parameter file: sensors, co-simulation, metrics.

Sections (all in `sim/config/max.toml`, documented in docs/sim.md):
`[sensors_model.encoder]`, `[sensors_model.gyro]`, `[sensors_model.foot_switch]`, `[cosim]`,
`[gait_metrics]`. Every value is checked; a missing key, a wrong type or a value out of range
raises `UserError` naming the file, the section and the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from host.config_file import DEFAULT_PARAMS_PATH, read_toml
from host.errors import UserError
from sim.sensors import EncoderParams, FootSwitchParams, GyroParams


@dataclass(frozen=True)
class SensorParams:
    encoder: EncoderParams
    gyro: GyroParams
    foot_switch: FootSwitchParams


@dataclass(frozen=True)
class CosimParams:
    uart_read_every_s: float   # how often the loop drains the firmware's UART queue
    start_press_s: float       # how long the START button is held at the launch
    settle_after_fall_s: float # simulated time kept after a detected fall, then the run stops


@dataclass(frozen=True)
class GaitMetricParams:
    contact_force_n: float          # truth: a foot touches the floor above this normal force
    min_step_length_m: float        # a touch-down closer than this ahead of the stance foot is a scuff
    stance_switch_s: float          # the swing foot alone on the floor this long becomes the stance foot
    fall_hip_height_m: float        # hip lower than this above the floor: fallen
    knee_collapse_rad: float        # stance knee flexed beyond this before a fall: knee collapse
    knee_flexed_rad: float          # swing knee counts as flexed beyond this
    knee_extended_rad: float        # and as extended again below this
    clearance_window_fraction: float  # clearance measured while |interleg| < this x its heel-strike value
    scuff_window_s: float           # a fall looks back at least this far (and to the last heel strike) for its cause
    stall_timeout_s: float          # no heel strike for this long: the walker has stopped
    steady_skip_steps: int          # steps after the launch left out of the steady-gait figures


@dataclass(frozen=True)
class LoopConfig:
    sensors: SensorParams
    cosim: CosimParams
    gait: GaitMetricParams
    source: str


# Per field: (type, lowest allowed, whether the lowest is allowed).
_RULES: dict[str, tuple[type, float, bool]] = {
    "counts_per_rev": (int, 4, True),
    "null_v": (float, 0.0, True),
    "sensitivity_v_per_rad_s": (float, 0.0, False),
    "range_rad_s": (float, 0.0, False),
    "noise_v_rms": (float, 0.0, True),
    "adc_vref_v": (float, 0.0, False),
    "adc_bits": (int, 1, True),
    "close_force_n": (float, 0.0, False),
    "open_force_n": (float, 0.0, True),
    "bounce_s": (float, 0.0, True),
    "uart_read_every_s": (float, 0.0, False),
    "start_press_s": (float, 0.0, True),
    "settle_after_fall_s": (float, 0.0, True),
    "steady_skip_steps": (int, 0, True),
}


def _section(doc: dict[str, Any], dotted: str, source: str) -> dict[str, Any]:
    table: Any = doc
    for part in dotted.split("."):
        if not isinstance(table, dict) or part not in table:
            raise UserError(f"{source}: section [{dotted}] is missing",
                            f"add [{dotted}] as in sim/config/max.toml (see docs/sim.md)")
        table = table[part]
    return table


def _build(cls: type, doc: dict[str, Any], dotted: str, source: str) -> Any:
    table = _section(doc, dotted, source)
    values: dict[str, Any] = {}
    for f in fields(cls):
        where = f"{source}: [{dotted}] {f.name}"
        if f.name not in table:
            raise UserError(f"{where} is missing", "add the key (see docs/sim.md for its meaning)")
        value = table[f.name]
        kind, lowest, inclusive = _RULES.get(f.name, (float, 0.0, False))
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"{where} = {value!r} is not a number", f"give a {kind.__name__}")
        if kind is int and not isinstance(value, int):
            raise UserError(f"{where} = {value!r} is not a whole number", "give an integer")
        if not math.isfinite(value):    # TOML allows nan and inf; no comparison below catches nan
            raise UserError(f"{where} = {value!r} is not a finite number", f"give a finite {kind.__name__}")
        if value < lowest or (value == lowest and not inclusive):
            bound = ">=" if inclusive else ">"
            raise UserError(f"{where} = {value!r} is out of range", f"it must be {bound} {lowest}")
        values[f.name] = kind(value)
    unknown = set(table) - {f.name for f in fields(cls)}
    if unknown:
        raise UserError(f"{source}: [{dotted}] has unknown key(s) {sorted(unknown)}",
                        "remove or correct them (see docs/sim.md)")
    return cls(**values)


def loop_config_from_dict(doc: dict[str, Any], source: str = "<dict>") -> LoopConfig:
    gyro = _build(GyroParams, doc, "sensors_model.gyro", source)
    switch = _build(FootSwitchParams, doc, "sensors_model.foot_switch", source)
    if switch.open_force_n > switch.close_force_n:
        raise UserError(f"{source}: [sensors_model.foot_switch] open_force_n > close_force_n",
                        "the switch must open at a force no higher than the one that closes it")
    cosim = _build(CosimParams, doc, "cosim", source)
    return LoopConfig(
        sensors=SensorParams(
            encoder=_build(EncoderParams, doc, "sensors_model.encoder", source),
            gyro=gyro, foot_switch=switch),
        cosim=cosim,
        gait=_build(GaitMetricParams, doc, "gait_metrics", source),
        source=source,
    )


def load_loop_config(path: Path | None = None) -> LoopConfig:
    """Read the loop's sections from a parameter file (default `sim/config/max.toml`)."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    return loop_config_from_dict(read_toml(path), str(path))
