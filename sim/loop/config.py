"""Settings of the closed loop, read from the parameter file: sensors, co-simulation, metrics.

Sections (all in `sim/config/max.toml`, documented in docs/sim.md):
`[sensors_model.encoder]`, `[sensors_model.gyro]`, `[sensors_model.foot_switch]`, `[cosim]`,
`[gait_metrics]`, `[spread]` (sim/loop/spread.py). Every value is checked; a missing key, a
wrong type or a value out of range raises `UserError` naming the file, the section and the key.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.core.config import nonneg, parse_section, positive
from maxloop.sim.loop.spread import SpreadParams
from maxloop.sim.plant.sensors import EncoderParams, FootSwitchParams, GyroParams


@dataclass(frozen=True)
class SensorParams:
    encoder: EncoderParams
    gyro: GyroParams
    foot_switch: FootSwitchParams


@dataclass(frozen=True)
class CosimParams:
    uart_read_every_s: float = positive()   # how often the loop drains the firmware's UART queue
    start_press_s: float = nonneg()         # how long the START button is held at the launch
    settle_after_fall_s: float = nonneg()   # simulated time kept after a detected fall, then the run stops


@dataclass(frozen=True)
class GaitMetricParams:
    contact_force_n: float = positive()    # truth: a foot touches the floor above this normal force
    min_step_length_m: float = positive()  # a touch-down closer than this ahead of the stance foot is a scuff
    stance_switch_s: float = positive()    # the swing foot alone on the floor this long becomes the stance foot
    fall_hip_height_m: float = positive()  # hip lower than this above the floor: fallen
    knee_collapse_rad: float = positive()  # stance knee flexed beyond this before a fall: knee collapse
    knee_flexed_rad: float = positive()    # swing knee counts as flexed beyond this
    knee_extended_rad: float = positive()  # and as extended again below this
    clearance_window_fraction: float = positive()  # clearance measured while |interleg| < this x its heel-strike value
    scuff_window_s: float = positive()     # a fall looks back at least this far (and to the last heel strike) for its cause
    stall_timeout_s: float = positive()    # no heel strike for this long: the walker has stopped
    steady_skip_steps: int = nonneg()      # steps after the launch left out of the steady-gait figures


@dataclass(frozen=True)
class LoopConfig:
    sensors: SensorParams
    cosim: CosimParams
    gait: GaitMetricParams
    spread: SpreadParams
    source: str

    def without_spread(self, sources) -> "LoopConfig":
        """This loop with these sources of the robot's spread off (sim/loop/spread.py)."""
        return dataclasses.replace(self, spread=self.spread.without(sources))


def _build(cls: type, doc: dict[str, Any], dotted: str, source: str) -> Any:
    """Section `[dotted]` as `cls`, every value checked against the ranges in its fields
    (sim/plant/params.py `parse_section`); keys `cls` does not have are errors."""
    return parse_section(doc, dotted, cls, source, reject_unknown=True)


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
        spread=_build(SpreadParams, doc, "spread", source),
        source=source,
    )


def load_loop_config(path: Path | None = None) -> LoopConfig:
    """Read the loop's sections from a parameter file (default `sim/config/max.toml`)."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    return loop_config_from_dict(read_toml(path), str(path))
