"""pymunk's heel and knee strikes against the ideal plastic impact of the five-link model
(sim/studies/impact.py): the model's impact losses are the published robot's, not the solver's."""
from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.studies.dissipation import DissipationObserver
from maxloop.sim.studies.impact import BODY, INNER_SHANK, INNER_THIGH, OUTER_SHANK, OUTER_THIGH, plastic_impact, rigid_state
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.spread import SOURCES
from maxloop.sim.plant.params import load_params



def _ideal_knee_walker():
    """The ideal-knee calibration (the default before the knee as built: its [knee] figures 0,
    the muscle figures and CoM of tools/fit_muscles.py CLEARANCE_VARIANT). The plastic impact
    is the rigid five-link model's; with the knee as built the latch's play lets the knee move
    in the impact, and every rattle across the play is another knee stop."""
    spec = importlib.util.spec_from_file_location("fit_muscles", ROOT / "tools" / "fit_muscles.py")
    tool = sys.modules.setdefault("fit_muscles", importlib.util.module_from_spec(spec))
    spec.loader.exec_module(tool)
    p = load_params()
    knee = dataclasses.replace(p.knee, latch_play_rad=0.0, coulomb_friction_nm=0.0, viscous_damping_nms_rad=0.0)
    return tool.with_figures(p.replace(knee=knee), tool.CLEARANCE_VARIANT)


ROOT = Path(__file__).resolve().parents[1]
P = _ideal_knee_walker()
LOOP = load_loop_config().without_spread(SOURCES)     # the ideal impact is on a level floor
WINDOW_STEPS = 50          # an impact and the chain ringing it excites settle within 50 ms


class ImpactWatch(DissipationObserver):
    """The dissipation account, plus the rigid state just before each heel strike and knee
    strike and the energy lost in the WINDOW_STEPS physics steps from it."""

    def on_start(self, cosim):
        super().on_start(cosim)
        self.robot = cosim.robot
        self.before = rigid_state(self.robot)
        self._lost_before = self._lost()
        self.events: list[dict] = []
        self._open: list[dict] = []

    def on_step(self, cosim):
        """After each step, the engine's account booked (the engine's callback slot)."""
        r = self.robot
        lost_before, self._lost_before = self._lost_before, self._lost()
        for e in self._open:
            e["steps_left"] -= 1
        for kind, legs in zip(("heel", "knee"), self.last_events):     # (struck, caught)
            for k in (0, 1):
                if legs[k]:
                    self._open.append({"kind": kind, "leg": k, "state": self.before,
                                       "lost_from": lost_before, "steps_left": WINDOW_STEPS, "t": r.t_s})
        for e in [e for e in self._open if e["steps_left"] == 0]:
            e["pymunk_loss_j"] = self._lost() - e["lost_from"]
            self.events.append(e)
            self._open.remove(e)
        self.before = rigid_state(r)

    def _lost(self) -> float:
        t = self.totals
        return (t["heel_strike_loss_j"] + t["knee_stop_loss_j"] + t["knee_friction_loss_j"]
                + t["chain_damping_loss_j"] + t["rolling_loss_j"])


@pytest.fixture(scope="module")
def watched():
    watch = ImpactWatch()
    result = Cosim(P, LOOP, observers=[watch]).run(max_time_s=20.0)
    assert not result.gait.fell
    steady_from = result.gait.steady[0].start_s
    return [e for e in watch.events if e["t"] > steady_from]


def test_an_ideal_impact_keeps_its_constraints_never_gains_energy_and_is_a_projection():
    watch = ImpactWatch()
    Cosim(P, LOOP, observers=[watch]).run(max_time_s=3.0)
    s = watch.before                      # mid-step: the inner leg stands, the outer swings
    for feet in ((True, False), (False, True), (True, True)):
        for bisecting in (True, False):
            hit = plastic_impact(s, feet_on_floor=feet, bisecting=bisecting)
            w = hit.velocity_after.reshape(5, 3)[:, 2]
            assert hit.loss_j >= -1e-12
            assert w[OUTER_THIGH] == pytest.approx(w[OUTER_SHANK], abs=1e-9)      # knees locked
            assert w[INNER_THIGH] == pytest.approx(w[INNER_SHANK], abs=1e-9)
            if bisecting:
                assert w[OUTER_THIGH] + w[INNER_THIGH] == pytest.approx(2 * w[BODY], abs=1e-9)
            for k in (0, 1):
                if feet[k]:
                    assert np.allclose(hit.foot_velocity_after_m_s[k], 0.0, atol=1e-9)
            # a second impact with the same constraints finds nothing left to take
            again = plastic_impact(s.with_velocities(hit.velocity_after), feet_on_floor=feet,
                                   bisecting=bisecting)
            assert again.loss_j == pytest.approx(0.0, abs=1e-9)
    # both feet held with both knees locked leaves the linkage no motion at all
    assert plastic_impact(s, feet_on_floor=(True, True)).energy_after_j == pytest.approx(0.0, abs=1e-9)


@pytest.mark.slow
def test_pymunk_heel_strikes_lose_what_the_ideal_impact_loses(watched):
    """Ideal: the new stance foot fixed, both knees locked, the bisecting constraint, the old
    stance foot free (it lifts off: its point moves up after the impact, as in the study).
    pymunk: all the robot loses in the 50 ms from the step before contact, the heel strike
    itself and the ringing of the compliant chains it excites. Measured on the calibrated
    default: 0.209..0.227 J ideal, 7.2..9.7 % more in pymunk (never less: the solver only adds
    loss; the published-CoM walker: 0.29..0.32 J, 2.5..4.3 % more)."""
    heels = [e for e in watched if e["kind"] == "heel"]
    assert len(heels) >= 8
    for e in heels:
        feet = (e["leg"] == 0, e["leg"] == 1)
        ideal = plastic_impact(e["state"], feet_on_floor=feet)
        assert ideal.foot_velocity_after_m_s[1 - e["leg"]][1] > 0.05      # old foot lifts off
        assert 0.15 < ideal.loss_j < 0.25
        # the solver's iterated impulses and the chains' ringing: measured 7.2..9.7 % over
        assert ideal.loss_j <= e["pymunk_loss_j"] <= 1.12 * ideal.loss_j, e["t"]


@pytest.mark.slow
def test_pymunk_knee_strikes_lose_what_the_ideal_impact_loses(watched):
    """Ideal: the swing knee locks, the stance foot stays on the floor, bisecting constraint.
    Measured on the calibrated default: 0.280..0.296 J ideal (the published-CoM walker
    0.20..0.22 J), pymunk within 1.2 %."""
    knees = [e for e in watched if e["kind"] == "knee"]
    assert len(knees) >= 8
    for e in knees:
        stance = 1 - e["leg"]
        feet = (stance == 0, stance == 1)
        ideal = plastic_impact(e["state"], feet_on_floor=feet)
        assert 0.25 < ideal.loss_j < 0.33
        assert e["pymunk_loss_j"] == pytest.approx(ideal.loss_j, rel=0.02), e["t"]
