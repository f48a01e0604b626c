"""The oracle of the engine's bisecting chains (sim/native/force_elements.c): the product's parameters
(sim/plant/chain.py, whose module text gives the model) with the per-step
torque and elastic energy as the Python loop computed them."""
from __future__ import annotations

from dataclasses import dataclass

from maxloop.sim.plant.chain import ChainLinkage as _Parameters


@dataclass(frozen=True)
class ChainLinkage(_Parameters):
    def torque_nm(self, e_rad: float, e_rate_rad_s: float) -> float:
        """Chain torque T for linkage error e (see module text); 0 inside the free play."""
        h = self.half_slack_rad
        if e_rad > h:
            return self.stiffness_nm_rad * (e_rad - h) + self.damping_nms_rad * e_rate_rad_s
        if e_rad < -h:
            return self.stiffness_nm_rad * (e_rad + h) + self.damping_nms_rad * e_rate_rad_s
        return 0.0

    def energy_j(self, e_rad: float) -> float:
        """Elastic energy stored in the chains."""
        over = abs(e_rad) - self.half_slack_rad
        return 0.5 * self.stiffness_nm_rad * over * over if over > 0.0 else 0.0
