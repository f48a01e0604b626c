"""The oracle of the engine's rate gyro and ADC (sim/native/sensors.c), as the Python loop
sampled them (the model: sim/plant/sensors/gyro.py's module text)."""
from __future__ import annotations

import numpy as np

from maxloop.sim.plant.sensors.gyro import GyroParams
from oracle.blocks import Draws

_NOISE_BLOCK = 4096  # normal deviates drawn at a time: one numpy call per 4 s of walking


class Gyro:
    """One rate gyro feeding one ADC channel; `update(rate)` once per physics step."""

    def __init__(self, params: GyroParams, rng: np.random.Generator) -> None:
        self.params = params
        # its white noise, volts, _NOISE_BLOCK draws at a time (the native loop reads the blocks)
        self.noise = Draws(lambda n: rng.standard_normal(n) * params.noise_v_rms, _NOISE_BLOCK)
        self._lo = params.null_v - params.sensitivity_v_per_rad_s * params.range_rad_s
        self._hi = params.null_v + params.sensitivity_v_per_rad_s * params.range_rad_s
        self._scale = (1 << params.adc_bits) / params.adc_vref_v
        self._top = params.adc_max_code
        self.volts = params.null_v
        self.code = self._convert(params.null_v)

    def _convert(self, volts: float) -> int:
        code = int(volts * self._scale // 1)
        top = self.params.adc_max_code
        return 0 if code < 0 else (top if code > top else code)

    def update(self, rate_rad_s: float) -> int:
        """Sample the sensor at this body rate; returns the ADC code (also kept in `code`)."""
        p = self.params
        volts = p.null_v + p.sensitivity_v_per_rad_s * rate_rad_s
        volts = self._lo if volts < self._lo else (self._hi if volts > self._hi else volts)
        volts += self.noise.take()
        self.volts = volts
        # int() truncates towards zero where floor would not, but both clip to code 0 there
        code = int(volts * self._scale)
        self.code = code = 0 if code < 0 else (self._top if code > self._top else code)
        return code
