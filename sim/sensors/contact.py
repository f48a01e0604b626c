"""What a foot switch presses on: each foot's contact normal force on the floor.

The force is read from pymunk's own contact solution, as the normal impulse of the foot-floor
contacts in the last physics step divided by the step: collected by a post-solve callback
while pymunk steps, which costs far less than walking the bodies' arbiters afterwards
(`Robot.foot_normal_force_n` gives the same figure; tests/test_loop_cosim.py checks that).
"""
from __future__ import annotations

import pymunk


class FootForces:
    """Normal force of the outer and the inner foot on the floor over the last step."""

    def __init__(self, space: pymunk.Space, outer_foot: pymunk.Shape, inner_foot: pymunk.Shape,
                 floor_collision_type: int) -> None:
        if outer_foot.collision_type == inner_foot.collision_type:
            raise ValueError("the two feet need distinct collision types")
        self._impulse = [0.0, 0.0]
        impulse = self._impulse

        def outer(arb: pymunk.Arbiter, space: pymunk.Space, data: dict) -> None:
            j, n = arb.total_impulse, arb.normal
            impulse[0] += abs(j.x * n.x + j.y * n.y)

        def inner(arb: pymunk.Arbiter, space: pymunk.Space, data: dict) -> None:
            j, n = arb.total_impulse, arb.normal
            impulse[1] += abs(j.x * n.x + j.y * n.y)

        space.on_collision(outer_foot.collision_type, floor_collision_type, post_solve=outer)
        space.on_collision(inner_foot.collision_type, floor_collision_type, post_solve=inner)

    def take(self, dt_s: float) -> tuple[float, float]:
        """(outer, inner) force in N over the step just taken; call once after each step."""
        imp = self._impulse
        forces = (imp[0] / dt_s, imp[1] / dt_s)
        imp[0] = imp[1] = 0.0
        return forces
