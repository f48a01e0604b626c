"""The bisecting hip's chains while the robot walks (the real firmware in the loop).

With tight chains the body stays on the bisector of the legs to 0.01 rad (issue 4). With a
total free play s in the two chains the linkage error e = (outer - body) + (inner - body)
can wander over +-s/2, so the body can leave the bisector by s/4 with no torque at all; the
elastic part comes on top. "Of order s" is checked as: s/4 <= largest error <= s/4 + twice
the largest error with tight chains."""
from __future__ import annotations

import dataclasses

import pytest

from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.plant.params import load_params

WALK_S = 8.0


def _largest_bisection_error(slack_rad: float) -> float:
    p = load_params()
    chain = dataclasses.replace(p.chain, straight_slack_rad=slack_rad / 2,
                                crossed_slack_rad=slack_rad / 2)
    run = Cosim(p.replace(chain=chain), load_loop_config()).run(max_time_s=WALK_S)
    assert not run.gait.fell and len(run.gait.steps) >= 5, "the walker must keep walking"
    return max(s.bisection_error_max_rad for s in run.gait.steps)


@pytest.fixture(scope="module")
def tight_error() -> float:
    return _largest_bisection_error(0.0)


def test_tight_chains_hold_the_body_on_the_bisector(tight_error):
    assert tight_error < 0.01


@pytest.mark.parametrize("slack_rad", [0.01, 0.04])
def test_chain_slack_lets_the_body_stray_of_order_the_slack(slack_rad, tight_error):
    err = _largest_bisection_error(slack_rad)
    assert slack_rad / 4 <= err <= slack_rad / 4 + 2 * tight_error
