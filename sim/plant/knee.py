"""The knee as built: Coulomb friction and viscous damping in the joint, and the latch's play.

The study (Sect. VII-C) finds the prototype's outer knees bending less than its simulation
predicts, "probably caused by friction and damping in the knee joint or by a slight delay in
the knee latches", and gives the latch about 0.05 rad of play. Each figure is `[knee]` in the
parameter file (coulomb_friction_nm, viscous_damping_nms_rad, latch_play_rad).

Both dissipative torques are Chipmunk constraints between thigh and shank, solved with the
knee's own limit joint in the step (so the C loop, which steps the same space, needs no twin
of them):
- friction: a `SimpleMotor` at rate 0 whose torque is capped at the Coulomb torque: it holds
  the knee still below that torque and brakes it with exactly that torque above it (an
  implicit Coulomb model, without the chatter an explicit sign(rate) torque has at 1 ms);
- damping: a `DampedRotarySpring` of stiffness 0: Chipmunk integrates its relative-rate decay
  exactly (1 - exp(-c dt / I)), stable at any damping.
A figure of 0 adds no constraint, so a model without them steps the space it stepped before.

The latch's play: a latched knee's limit joint holds flexion in [0, latch_play_rad] instead of
[0, 0] (the hook catches the shank with that much slack); `latched_min_rad` is the joint's
lower limit then (shank angle minus thigh angle is minus the flexion). A hook let go by its
cylinder drops back into its slot wherever the shank's pin is within the slot, so a released
latch catches again below `catches_below_rad`: the play plus `latch_catch_rad` (the ideal
latch's "at full extension"). A release pulse shorter than the knee takes to bend through the
play is then no release at all, as on the robot.
"""
from __future__ import annotations

import pymunk

from maxloop.sim.plant.params import KneeParams


def latched_min_rad(knee: KneeParams) -> float:
    """The knee limit joint's `min` while latched: flexion up to the play, no more."""
    return -knee.latch_play_rad


def catches_below_rad(knee: KneeParams) -> float:
    """The flexion below which a released latch catches again: anywhere within its play."""
    return knee.latch_play_rad + knee.latch_catch_rad


def add_knee_dissipation(space: pymunk.Space, knee: KneeParams,
                         pairs: tuple[tuple[pymunk.Body, pymunk.Body], ...]) -> list[pymunk.Constraint]:
    """Friction and damping constraints for each (thigh, shank) knee, added to `space`."""
    added: list[pymunk.Constraint] = []
    for thigh, shank in pairs:
        if knee.coulomb_friction_nm > 0.0:
            friction = pymunk.SimpleMotor(thigh, shank, 0.0)
            friction.max_force = knee.coulomb_friction_nm     # a motor's "force" is its torque
            added.append(friction)
        if knee.viscous_damping_nms_rad > 0.0:
            added.append(pymunk.DampedRotarySpring(thigh, shank, 0.0, 0.0, knee.viscous_damping_nms_rad))
    space.add(*added)
    return added


def knee_dissipators(added: list[pymunk.Constraint], thigh: pymunk.Body
                     ) -> tuple[pymunk.SimpleMotor | None, pymunk.DampedRotarySpring | None]:
    """The (friction, damping) constraints of the knee below `thigh` out of
    add_knee_dissipation's, None where its figure is 0 (the dissipation account reads their
    impulses: sim/plant/dissipation.py)."""
    def of(kind: type) -> pymunk.Constraint | None:
        return next((c for c in added if c.a is thigh and isinstance(c, kind)), None)
    return of(pymunk.SimpleMotor), of(pymunk.DampedRotarySpring)
