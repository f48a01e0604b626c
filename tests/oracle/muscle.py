"""The oracle of the engine's hip muscles (sim/native/force_elements.c): the product's parameters
(sim/plant/muscle.py, whose module text gives the model) with the per-step
force and torque as the Python loop computed them."""
from __future__ import annotations

from dataclasses import dataclass

from maxloop.sim.plant.muscle import MuscleModel as _Parameters


@dataclass(frozen=True)
class MuscleModel(_Parameters):
    def force_n(self, stretch_m: float, stretch_rate_m_s: float, pressure_mpa: float) -> float:
        """Pull of one muscle group (N, >= 0) at this stretch, stretch rate and pressure."""
        f = self.stiffness_per_mpa_n_m * (pressure_mpa - self.force_zero_mpa) * stretch_m
        over = stretch_m - (self.preload_m + self.arm_m * self.limit_rad)
        if over > 0.0:
            f += self.end_stiffness_n_m * over + self.end_damping_n_s_m * stretch_rate_m_s
        return f if f > 0.0 else 0.0

    def torque_nm(self, alpha_rad: float, alpha_rate_rad_s: float,
                  p_front_mpa: float, p_back_mpa: float) -> float:
        """Torque on the outer legs (counter-clockwise +); the body receives minus this."""
        r = self.arm_m
        ff = self.force_n(self.preload_m - r * alpha_rad, -r * alpha_rate_rad_s, p_front_mpa)
        fb = self.force_n(self.preload_m + r * alpha_rad, r * alpha_rate_rad_s, p_back_mpa)
        return r * (ff - fb)
