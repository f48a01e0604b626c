"""The body's rate gyro and the PIC's 10-bit ADC that reads it.

The sensor gives an analog voltage `null_v + sensitivity_v_per_rad_s * rate`, saturating at
`range_rad_s` either way, plus white noise of `noise_v_rms` drawn from a seeded generator.
The ADC converts 0..`adc_vref_v` into `floor(v / vref * 2**bits)`, clipped to 0..2**bits - 1,
as the PIC16F877's successive-approximation converter does with Vref+ = `adc_vref_v`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maxloop.core.config import at_least, nonneg, positive
from maxloop.sim.plant.blocks import Draws
from maxloop.sim.plant.engine import point

_NOISE_BLOCK = 4096  # normal deviates drawn at a time: one numpy call per 4 s of walking


@dataclass(frozen=True)
class GyroParams:
    null_v: float = nonneg()                    # output at zero rate
    sensitivity_v_per_rad_s: float = positive() # positive: forward pitch (see docs/sim.md) raises the voltage
    range_rad_s: float = positive()             # the sensor saturates beyond +-range
    noise_v_rms: float = nonneg()               # white output noise, per sample
    adc_vref_v: float = positive()              # ADC full scale
    adc_bits: int = at_least(1)                 # 10 on the PIC16F877

    @property
    def adc_max_code(self) -> int:
        return (1 << self.adc_bits) - 1

    def code_to_rate_rad_s(self, code: float) -> float:
        """The rate a (mean) ADC code stands for, at the middle of its quantisation step."""
        volts = (code + 0.5) * self.adc_vref_v / (1 << self.adc_bits)
        return (volts - self.null_v) / self.sensitivity_v_per_rad_s


class Gyro:
    """One rate gyro feeding one ADC channel: its parameters and noise written into the
    engine's `ml_gyro` (`c_side`), its last sample read back (`volts`, `code`). The engine
    samples it every physics step (sim/native/sensors.c; its oracle: tests/oracle/gyro.py)."""

    def __init__(self, params: GyroParams, rng: np.random.Generator, c_side) -> None:
        self.params = params
        # its white noise, volts, _NOISE_BLOCK draws at a time (the engine reads the blocks)
        self.noise = Draws(lambda n: rng.standard_normal(n) * params.noise_v_rms, _NOISE_BLOCK)
        self._c = c = c_side
        c.null_v, c.sensitivity_v_per_rad_s = params.null_v, params.sensitivity_v_per_rad_s
        c.lo_v = params.null_v - params.sensitivity_v_per_rad_s * params.range_rad_s
        c.hi_v = params.null_v + params.sensitivity_v_per_rad_s * params.range_rad_s
        c.scale = (1 << params.adc_bits) / params.adc_vref_v
        c.top = params.adc_max_code
        c.volts = params.null_v
        code = int(params.null_v * c.scale // 1)
        c.code = 0 if code < 0 else (c.top if code > c.top else code)
        point(c.noise, self.noise, 1)

    volts = property(lambda self: self._c.volts, doc="the sensor's output at the last sample")
    code = property(lambda self: int(self._c.code), doc="the ADC code of the last sample")
