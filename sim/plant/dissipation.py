"""Where the walker's mechanical energy goes: a per-step dissipation account (an observer).

On level floor a steady gait gains no energy over a step, so the muscles' net work equals
what is lost. This observer of sim.loop.cosim.Cosim splits that loss every physics step:

    E = kinetic + gravitational energy of the five bodies + elastic energy of the chains
    dE = W_muscles - D_chain - D_knee - L

- W_muscles: the muscle torque of the step (constant over it: an explicit force element)
  times the change of the outer-leg-to-body angle;
- D_chain: the chains' damping loss: minus their work on the bodies, minus the gain of their
  elastic energy;
- D_knee: what both knees' Coulomb friction and viscous damping take (one book: both are
  the joint's own friction, a rate-independent and a rate-proportional part, and the study
  names them together as one cause; the `[knee]` figures say which is which). Each is a
  Chipmunk constraint (sim/plant/knee.py); its impulse of the step, times the knee's relative
  rate the positions moved with in the step (the angle it turned / dt: Chipmunk integrates
  the positions first, with the rates of the last solve, then solves the step's impulses),
  as the muscle's work is its torque times the angle of the step. Chipmunk gives a motor's
  impulse without its sign: the friction brake's opposes the knee's motion of the step. 0
  when the figures are 0 (the ideal knee: no constraint);
- L: the rest, which pymunk's contacts and joints take. It is booked to the event of its
  step: a **heel strike** (a foot's normal force rose through `[gait_metrics]
  contact_force_n` within the last HEEL_STRIKE_WINDOW_STEPS steps), a **knee stop** (a knee
  reached full extension, its flexion falling below `[knee] latch_catch_rad` after it had
  left the stop by more than LEFT_STOP_FACTOR times that, i.e. it hit its stop, within KNEE_WINDOW_STEPS
  steps: with the latch's play a latched knee hits it again each time it rattles back across
  the play, and a latch catching within its play is not yet the stop; the rigid latch's own
  give, up to 3 mrad under the stance load, is not a strike), or **rolling** (everything else: the rolling contacts and the integrator; small on
  a good run, and either sign).

`summary()` gives the per-step figures over the gait's steady steps (summary.json
"dissipation", docs/sim.md); it runs when asked for (`maxloop sim --dissipation`). The engine
books every step (sim/native/dissipation.c, one account a walk; its oracle:
tests/oracle/dissipation.py); this observer starts it and reads its totals.
"""
from __future__ import annotations

from typing import Any

from maxloop.core.errors import UserError

HEEL_STRIKE_WINDOW_STEPS = 6     # an impact's contact settles within a few 1 ms steps
KNEE_WINDOW_STEPS = 3
# a knee has left its stop once its flexion is beyond this many times [knee] latch_catch_rad
# (above the rigid latch's own give under the stance load, up to 3 mrad)
LEFT_STOP_FACTOR = 2.0
KEYS = ("muscle_work_j", "heel_strike_loss_j", "knee_stop_loss_j", "knee_friction_loss_j",
        "chain_damping_loss_j", "rolling_loss_j")


class DissipationObserver:
    """The energy account of one run (see the module text). After each step,
    `last_events` says which foot struck and which knee reached its stop in it, (outer, inner)."""

    def __init__(self) -> None:
        self._marks: dict[float, dict[str, float]] = {}
        self._d = None
        self._robot = None           # the owner of the engine's struct the account is in

    # ---- Observer hooks (sim/loop/cosim.py) ------------------------------------------------------
    def on_start(self, cosim: Any) -> None:
        robot = self._robot = cosim.robot
        d = self._d = robot.m.dissipation
        if d.on:
            raise UserError("this walk keeps a dissipation account already: the engine keeps one a walk",
                            "give the walk one DissipationObserver")
        d.contact_force_n = cosim.loop.gait.contact_force_n
        d.strike_window_steps, d.knee_window_steps = HEEL_STRIKE_WINDOW_STEPS, KNEE_WINDOW_STEPS
        d.stop_flexion_rad = robot.params.knee.latch_catch_rad
        d.left_stop_flexion_rad = LEFT_STOP_FACTOR * d.stop_flexion_rad
        robot.lib.ml_dissipation_start(robot.m)
        d.on = 1

    @property
    def totals(self) -> dict[str, float]:
        """The account's totals so far, J (KEYS)."""
        return dict(zip(KEYS, self._d.totals_j)) if self._d is not None else dict.fromkeys(KEYS, 0.0)

    @property
    def last_events(self) -> tuple[tuple[bool, bool], tuple[bool, bool]]:
        """Which foot struck and which knee reached its stop in the last step, (outer, inner)."""
        d = self._d
        if d is None:
            return (False, False), (False, False)
        return (bool(d.struck[0]), bool(d.struck[1])), (bool(d.caught[0]), bool(d.caught[1]))

    def on_heel_strike(self, cosim: Any, strike: Any) -> None:
        self._marks[strike.t_s] = dict(self.totals)

    def summary(self, result: Any) -> dict[str, Any]:
        gait = result.gait
        marks = [self._marks[h.t_s] for h in gait.heel_strikes if h.t_s in self._marks]
        skip = gait.steady_skip_steps if len(marks) - 1 > gait.steady_skip_steps else 0
        marks = marks[skip:]
        steps = len(marks) - 1
        per_step = ({k.replace("_j", "_per_step_j"): (marks[-1][k] - marks[0][k]) / steps
                     for k in KEYS} if steps > 0 else None)
        return {"dissipation": {"steps": max(steps, 0), "per_step": per_step,
                                "total": dict(self.totals)}}
