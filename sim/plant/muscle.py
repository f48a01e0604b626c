"""The hip muscles: two antagonistic McKibben groups between the upper body and the outer legs.

Geometry (docs/plant.md): alpha = outer-leg angle minus body angle (counter-clockwise, so
alpha > 0 has the outer legs forward of the body). Each muscle acts on a 60 mm arm:

    FRONT stretch  d_f = preload - arm * alpha     pulls the outer legs forward
    BACK  stretch  d_b = preload + arm * alpha     pulls them back

A muscle is a spring whose stiffness is proportional to its pressure, F = k_p * (p - p0) * d,
that can only pull (F >= 0); p0 = `[muscle_model] force_zero_mpa` says which pressure scale
the published figures are on (0: they are gauge pressures; 0.1013: absolute). Beyond maximal extension (the leg more than `limit` from the body on the
side that stretches it, d > preload + arm * limit) it adds a much stiffer spring and a strong
damper: the two groups together are the +-0.35 rad leg-to-body extension stops.
The torque on the outer legs is arm * (F_f - F_b); the body gets the opposite.

This module holds the parameters; the engine computes the force and the torque every step
(sim/native/force_elements.c; its oracle: tests/oracle/muscle.py).
"""
from __future__ import annotations

from dataclasses import dataclass

from maxloop.sim.plant.params import MaxParams


@dataclass(frozen=True)
class MuscleModel:
    arm_m: float
    limit_rad: float
    stiffness_per_mpa_n_m: float
    end_stiffness_n_m: float
    preload_m: float
    end_damping_n_s_m: float
    extended_length_m: float      # muscle length at maximal extension
    force_zero_mpa: float = 0.0   # pressure at which a muscle stops pulling (gauge zero)

    @classmethod
    def from_params(cls, p: MaxParams) -> "MuscleModel":
        m, f = p.muscles, p.muscle_fit
        return cls(arm_m=m.moment_arm_m, limit_rad=m.leg_to_body_limit_rad,
                   stiffness_per_mpa_n_m=f.stiffness_per_mpa_n_m,
                   end_stiffness_n_m=f.end_stiffness_n_m, preload_m=f.preload_m,
                   end_damping_n_s_m=f.end_damping_n_s_m,
                   extended_length_m=2.0 * m.moment_arm_m * m.leg_to_body_limit_rad
                   / m.extension_range,
                   force_zero_mpa=p.muscle_model.force_zero_mpa)

    def contractions(self, alpha_rad: float) -> tuple[float, float]:
        """(FRONT, BACK) contraction: 0 at maximal extension, extension_range at the other stop.

        The gas model turns this into a muscle volume. Values outside [0, range] mean the leg
        is beyond a stop."""
        r, lim, length = self.arm_m, self.limit_rad, self.extended_length_m
        return r * (alpha_rad + lim) / length, r * (lim - alpha_rad) / length
