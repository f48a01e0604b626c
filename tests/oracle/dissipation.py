"""The oracle of the engine's dissipation account (sim/native/dissipation.c), as the Python loop
booked it every step (the account: sim/plant/dissipation.py's module text)."""
from __future__ import annotations

from typing import Any, NamedTuple

from maxloop.sim.plant.dissipation import HEEL_STRIKE_WINDOW_STEPS, KEYS, KNEE_WINDOW_STEPS, LEFT_STOP_FACTOR
from maxloop.sim.plant.dissipation import DissipationObserver as _Account


class AccountState(NamedTuple):
    """What the account differences from one physics step to the next (pymunk angles)."""

    body_rad: float
    outer_rad: float
    inner_rad: float
    energy_j: float               # kinetic + gravitational + chain elastic (Robot.energy_j)
    chain_energy_j: float
    foot_forces_n: tuple[float, float]
    knee_rad: tuple[float, float]  # (outer, inner) shank angle minus thigh angle


class DissipationObserver(_Account):
    """The product's account (its marks and summary) with its per-step booking in Python. After
    each step, `last_events` says which foot struck and which knee reached its stop in it,
    (outer, inner)."""

    totals = last_events = None     # plain attributes here, not the product's views of the engine

    def __init__(self) -> None:
        self.totals = dict.fromkeys(KEYS, 0.0)
        self._marks: dict[float, dict[str, float]] = {}
        self.last_events: tuple[tuple[bool, bool], tuple[bool, bool]] = ((False, False), (False, False))

    # ---- Observer hooks (sim/loop/cosim.py) ------------------------------------------------------
    def on_start(self, cosim: Any) -> None:
        self.robot = cosim.robot
        self._contact_n = cosim.loop.gait.contact_force_n
        self._dt_s = self.robot.params.physics.step_s
        self._stop_flexion_rad = self.robot.params.knee.latch_catch_rad
        self._left_stop_flexion_rad = LEFT_STOP_FACTOR * self._stop_flexion_rad
        self._prev = self._state()
        self._strike_left = self._knee_left = 0
        self._away = [-k > self._left_stop_flexion_rad for k in self._prev.knee_rad]

    def on_step(self, cosim: Any) -> None:
        r, prev = self.robot, self._prev
        now = self._state()
        # the torques Robot.step held over this step, times the angles they turned through
        d_p, d_o, d_i = now.body_rad - prev.body_rad, now.outer_rad - prev.outer_rad, now.inner_rad - prev.inner_rad
        w_muscle = r.muscle_torque_nm * (d_o - d_p)
        w_chain = -r.chain_torque_nm * (d_o + d_i - 2.0 * d_p)
        # the chains' work on the bodies is minus their elastic gain minus their damping loss
        chain_loss = -(w_chain + (now.chain_energy_j - prev.chain_energy_j))
        knee_loss = (self._knee_loss(0, now.knee_rad[0] - prev.knee_rad[0])
                     + self._knee_loss(1, now.knee_rad[1] - prev.knee_rad[1]))
        # dE = W_muscles - D_chain - D_knee - L, with E including the chains' elastic energy
        loss = w_muscle - chain_loss - knee_loss - (now.energy_j - prev.energy_j)
        struck = tuple(f0 < self._contact_n <= f1 for f0, f1 in zip(prev.foot_forces_n, now.foot_forces_n))
        caught = []
        for f in (0, 1):
            flexion_rad = -now.knee_rad[f]
            self._away[f] = self._away[f] or flexion_rad > self._left_stop_flexion_rad
            caught.append(self._away[f] and flexion_rad < self._stop_flexion_rad)
            self._away[f] = self._away[f] and not caught[f]
        caught = tuple(caught)
        self.last_events = (struck, caught)
        if any(struck):
            self._strike_left = HEEL_STRIKE_WINDOW_STEPS
        if any(caught):
            self._knee_left = KNEE_WINDOW_STEPS
        t = self.totals
        if self._strike_left > 0:
            self._strike_left -= 1
            t["heel_strike_loss_j"] += loss
        elif self._knee_left > 0:
            self._knee_left -= 1
            t["knee_stop_loss_j"] += loss
        else:
            t["rolling_loss_j"] += loss
        t["muscle_work_j"] += w_muscle
        t["chain_damping_loss_j"] += chain_loss
        t["knee_friction_loss_j"] += knee_loss
        self._prev = now

    def _knee_loss(self, j: int, d_knee_rad: float) -> float:
        """What knee j's friction and damping took in the step: each constraint's impulse of the
        step on the shank times the relative rate the positions moved with, d_knee_rad / dt
        (pymunk integrates positions first, then solves the step's impulses)."""
        friction, damping = self.robot.knee_dissipators[j]
        loss = 0.0
        if friction is not None:     # Chipmunk's |impulse| of a motor: the brake opposes the motion
            loss += friction.impulse * abs(d_knee_rad) / self._dt_s
        if damping is not None:
            loss -= damping.impulse * d_knee_rad / self._dt_s
        return loss

    def _state(self) -> AccountState:
        r = self.robot
        pa, oa, ia = r.body.angle, r.outer_thigh.angle, r.inner_thigh.angle
        chain_energy = r.chain.energy_j(oa + ia - 2.0 * pa) if r.chain_on else 0.0
        knee = (r.outer_shank.angle - oa, r.inner_shank.angle - ia)
        return AccountState(pa, oa, ia, r.energy_j(), chain_energy, r.foot_normal_force_n(), knee)
