"""The bisecting hip's chains as force elements (SPEC "Bisecting hip").

The outer legs are fixed to the hip axle. A straight chain drives an auxiliary axle in the
body from the hip axle (aux turns with the outer legs, relative to the body), and a crossed
chain drives the inner legs from the auxiliary axle (inner turns opposite to aux, relative to
the body). With rigid chains (angles counter-clockwise, docs/plant.md)

    e = (theta_outer - psi) + (theta_inner - psi) = 0      i.e. psi = (theta_outer + theta_inner)/2

Each chain is a spring with free play: no torque within +-slack/2 of its deflection, then
stiffness k and damping c. The auxiliary axle's inertia is negligible, so the two chains carry
the same torque and act in series on e: stiffness 1/(1/k1 + 1/k2), free play s1 + s2, damping
1/(1/c1 + 1/c2). The chain torque T acts as -T on the outer legs, -T on the inner legs and +2T
on the body (an internal force: the torques sum to zero). The body's departure from the
bisector of the legs, pitch-forward positive, is e/2.

This module holds the parameters; the engine computes the torque and the elastic energy
(sim/native/force_elements.c; its oracle: tests/oracle/chain.py).
"""
from __future__ import annotations

from dataclasses import dataclass

from maxloop.sim.plant.params import MaxParams


@dataclass(frozen=True)
class ChainLinkage:
    stiffness_nm_rad: float
    damping_nms_rad: float
    half_slack_rad: float

    @classmethod
    def from_params(cls, p: MaxParams) -> "ChainLinkage":
        c = p.chain
        k = 1.0 / (1.0 / c.straight_stiffness_nm_rad + 1.0 / c.crossed_stiffness_nm_rad)
        if c.straight_damping_nms_rad > 0.0 and c.crossed_damping_nms_rad > 0.0:
            d = 1.0 / (1.0 / c.straight_damping_nms_rad + 1.0 / c.crossed_damping_nms_rad)
        else:
            d = 0.0
        return cls(k, d, 0.5 * (c.straight_slack_rad + c.crossed_slack_rad))
