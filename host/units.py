"""Telemetry counts and codes in physical units: joint angles in rad, body rate in rad/s.

Encoder i (0 hip, 1 inner knee, 2 left outer knee, 3 right outer knee) of `counts_per_rev`
counts per revolution (after 4x counting), mounted with `sign` (+1: the count rises with the
joint angle of docs/plant.md) and showing `zero_count` when the joint is at angle zero. A
count stands for a whole step of angles; it is read at the middle of its step, so the angle is
never more than half a count from the truth:

    angle_rad = sign * (count - zero_count + 0.5) * 2 pi / counts_per_rev

The firmware zeroes its counts at reset, so `zero_count` is minus the count the joint had at
reset: 0 if the robot is reset in its zero pose; for a simulation run it follows from the
initial joint angles (`Units.zeroed_at`).

The gyro field is the mean 10-bit ADC code x 16. A code c covers the voltages
[c, c + 1) * vref / 2**bits, so the mean code m stands for (m + 0.5) * vref / 2**bits volts, and

    rate_rad_s = ((m + 0.5) * vref / 2**bits - null_v) / sensitivity_v_per_rad_s

Where the numbers come from (one parameter file, default sim/config/max.toml):
- `[sensors_model.encoder] counts_per_rev` and `[sensors_model.gyro]` `null_v`,
  `sensitivity_v_per_rad_s`, `adc_vref_v`, `adc_bits`: the same numbers the plant's sensor
  models use, so the simulation and its decoding cannot disagree;
- `[telemetry_units]` (host side only): `encoder_sign`, `encoder_zero_count`, and optionally
  `encoder_counts_per_rev` (per encoder) and `gyro_null_v` to override the plant's values
  with a real robot's calibration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.core.config import parse_section
from maxloop.sim.plant.sensors import EncoderParams, GyroParams
N_ENCODERS = 4
GYRO_SCALE = 16


@dataclass(frozen=True)
class EncoderUnits:
    counts_per_rev: int
    sign: int                 # +1 or -1
    zero_count: int           # count shown at joint angle zero

    @property
    def rad_per_count(self) -> float:
        return 2.0 * math.pi / self.counts_per_rev

    def angle_rad(self, count: Any) -> Any:
        """Joint angle for a count (a number or a numpy array), at the middle of its step."""
        c = np.asarray(count, dtype=float) - self.zero_count + 0.5
        return self.sign * c * self.rad_per_count


@dataclass(frozen=True)
class GyroUnits:
    null_v: float
    sensitivity_v_per_rad_s: float
    adc_vref_v: float
    adc_bits: int

    @property
    def volts_per_code(self) -> float:
        return self.adc_vref_v / (1 << self.adc_bits)

    @property
    def rad_s_per_code(self) -> float:
        """One ADC code in rad/s: the gyro channel's quantisation step."""
        return self.volts_per_code / self.sensitivity_v_per_rad_s

    def rate_rad_s(self, gyro_x16: Any) -> Any:
        """Body rate for the frame's gyro field (mean code x 16; number or numpy array)."""
        code = np.asarray(gyro_x16, dtype=float) / GYRO_SCALE
        return ((code + 0.5) * self.volts_per_code - self.null_v) / self.sensitivity_v_per_rad_s


@dataclass(frozen=True)
class Units:
    encoders: tuple[EncoderUnits, EncoderUnits, EncoderUnits, EncoderUnits]
    gyro: GyroUnits
    source: str = "<defaults>"

    def angles_rad(self, counts: Sequence[Any]) -> list[Any]:
        """Four joint angles for four counts (numbers or arrays), in encoder order."""
        return [e.angle_rad(c) for e, c in zip(self.encoders, counts)]

    def zeroed_at(self, angles_at_reset_rad: Sequence[float]) -> "Units":
        """These units with zero counts for a firmware reset at the given joint angles.

        The firmware counts from 0 at reset; an encoder showing floor(angle * counts/rad)
        (sim/plant/sensors/encoder.py) then reads count - floor(angle_at_reset * counts/rad)."""
        encs = tuple(
            replace(e, zero_count=-math.floor(e.sign * a / e.rad_per_count))
            for e, a in zip(self.encoders, angles_at_reset_rad)
        )
        return replace(self, encoders=encs)  # type: ignore[arg-type]


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"{where} = {value!r} is not a number", "give a number")
    if not math.isfinite(value):
        raise UserError(f"{where} = {value!r} is not a finite number", "give a finite number")
    return float(value)


def _four_ints(value: Any, where: str, allowed: set[int] | None = None) -> list[int]:
    if (not isinstance(value, list) or len(value) != N_ENCODERS
            or any(isinstance(v, bool) or not isinstance(v, int) for v in value)):
        raise UserError(f"{where} = {value!r} is not a list of {N_ENCODERS} integers",
                        "give one integer per encoder: hip, inner knee, left and right outer knee")
    if allowed is not None and any(v not in allowed for v in value):
        raise UserError(f"{where} = {value!r}: each entry must be one of {sorted(allowed)}",
                        "use +1 or -1")
    return value


def units_from_dict(doc: dict[str, Any], source: str = "<dict>") -> Units:
    """Build the units from a parsed parameter file (see the module docstring)."""
    # the plant's own sensor sections, checked as the simulation checks them
    enc = parse_section(doc, "sensors_model.encoder", EncoderParams, source, reject_unknown=True)
    gyr = parse_section(doc, "sensors_model.gyro", GyroParams, source, reject_unknown=True)
    tu = doc.get("telemetry_units", {})
    w = f"{source}: [telemetry_units]"
    cprs = _four_ints(tu.get("encoder_counts_per_rev", [enc.counts_per_rev] * N_ENCODERS),
                      f"{w} encoder_counts_per_rev")
    if any(c < 4 for c in cprs):
        raise UserError(f"{w} encoder_counts_per_rev = {cprs}: fewer than 4 counts per rev",
                        "give the counts per revolution after 4x counting")
    signs = _four_ints(tu.get("encoder_sign", [1] * N_ENCODERS), f"{w} encoder_sign", {1, -1})
    zeros = _four_ints(tu.get("encoder_zero_count", [0] * N_ENCODERS), f"{w} encoder_zero_count")
    null_v = _number(tu["gyro_null_v"], f"{w} gyro_null_v") \
        if "gyro_null_v" in tu else gyr.null_v
    gyro = GyroUnits(null_v=null_v, sensitivity_v_per_rad_s=gyr.sensitivity_v_per_rad_s,
                     adc_vref_v=gyr.adc_vref_v, adc_bits=gyr.adc_bits)
    unknown = set(tu) - {"encoder_counts_per_rev", "encoder_sign", "encoder_zero_count",
                         "gyro_null_v"}
    if unknown:
        raise UserError(f"{w} has unknown key(s) {sorted(unknown)}",
                        "see docs/telemetry.md, 'Units', for the keys")
    encoders = tuple(EncoderUnits(c, s, z) for c, s, z in zip(cprs, signs, zeros))
    return Units(encoders=encoders, gyro=gyro, source=source)  # type: ignore[arg-type]


def load_units(path: Path | str | None = None) -> Units:
    """Units from a parameter file (default sim/config/max.toml)."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    return units_from_dict(read_toml(path), str(path))
