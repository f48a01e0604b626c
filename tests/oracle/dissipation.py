"""Where the walker's mechanical energy goes: a per-step dissipation account (an observer).

On level floor a steady gait gains no energy over a step, so the muscles' net work equals
what is lost. This observer of sim.loop.cosim.Cosim splits that loss every physics step:

    E = kinetic + gravitational energy of the five bodies + elastic energy of the chains
    dE = W_muscles - D_chain - L

- W_muscles: the muscle torque of the step (constant over it: an explicit force element)
  times the change of the outer-leg-to-body angle;
- D_chain: the chains' damping loss: minus their work on the bodies, minus the gain of their
  elastic energy;
- L: the rest, which pymunk's contacts and joints take. It is booked to the event of its
  step: a **heel strike** (a foot's normal force rose through `[gait_metrics]
  contact_force_n` within the last HEEL_STRIKE_WINDOW_STEPS steps), a **knee stop** (a knee
  latch caught at full extension, i.e. the knee hit its stop, within KNEE_WINDOW_STEPS
  steps), or **rolling** (everything else: the rolling contacts and the integrator; small on
  a good run, and either sign).

`summary()` gives the per-step figures over the gait's steady steps (summary.json
"dissipation", docs/sim.md); it runs when asked for (`maxloop sim --dissipation`). The
native loop walks its step in C (sim/native/dissipation.c, the same bits): this class's
`on_step` is then the Python loop's, and its state is carried across by sim/loop/native.py.
"""
from __future__ import annotations

from typing import Any, NamedTuple

HEEL_STRIKE_WINDOW_STEPS = 6     # an impact's contact settles within a few 1 ms steps
KNEE_WINDOW_STEPS = 3
KEYS = ("muscle_work_j", "heel_strike_loss_j", "knee_stop_loss_j", "chain_damping_loss_j",
        "rolling_loss_j")


class AccountState(NamedTuple):
    """What the account differences from one physics step to the next (pymunk angles)."""

    body_rad: float
    outer_rad: float
    inner_rad: float
    energy_j: float               # kinetic + gravitational + chain elastic (Robot.energy_j)
    chain_energy_j: float
    foot_forces_n: tuple[float, float]
    latched: tuple[bool, bool]    # (outer, inner) knee latches


class DissipationObserver:
    """The energy account of one run (see the module text). After each step,
    `last_events` says which foot struck and which knee latch caught in it, (outer, inner)."""

    def __init__(self) -> None:
        self.totals = dict.fromkeys(KEYS, 0.0)
        self._marks: dict[float, dict[str, float]] = {}
        self.last_events: tuple[tuple[bool, bool], tuple[bool, bool]] = ((False, False), (False, False))

    # ---- Observer hooks (sim/loop/cosim.py) ------------------------------------------------------
    def on_start(self, cosim: Any) -> None:
        self.robot = cosim.robot
        self._contact_n = cosim.loop.gait.contact_force_n
        self._prev = self._state()
        self._strike_left = self._knee_left = 0

    def on_step(self, cosim: Any) -> None:
        r, prev = self.robot, self._prev
        now = self._state()
        # the torques Robot.step held over this step, times the angles they turned through
        d_p, d_o, d_i = now.body_rad - prev.body_rad, now.outer_rad - prev.outer_rad, now.inner_rad - prev.inner_rad
        w_muscle = r.muscle_torque_nm * (d_o - d_p)
        w_chain = -r.chain_torque_nm * (d_o + d_i - 2.0 * d_p)
        # the chains' work on the bodies is minus their elastic gain minus their damping loss
        chain_loss = -(w_chain + (now.chain_energy_j - prev.chain_energy_j))
        # dE = W_muscles - D_chain - L, with E including the chains' elastic energy
        loss = w_muscle - chain_loss - (now.energy_j - prev.energy_j)
        struck = tuple(f0 < self._contact_n <= f1 for f0, f1 in zip(prev.foot_forces_n, now.foot_forces_n))
        caught = tuple(not was and is_ for was, is_ in zip(prev.latched, now.latched))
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
        self._prev = now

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

    def _state(self) -> AccountState:
        r = self.robot
        pa, oa, ia = r.body.angle, r.outer_thigh.angle, r.inner_thigh.angle
        chain_energy = r.chain.energy_j(oa + ia - 2.0 * pa) if r.chain_on else 0.0
        return AccountState(pa, oa, ia, r.energy_j(), chain_energy, r.foot_normal_force_n(),
                            (r.outer_latched, r.inner_latched))
