"""Survival under disturbances (sim/studies/survival.py, maxloop survival).

Facts: the undisturbed walker walks on; a 3 cm step down or a 10 N s shove is not survived;
the sensor-noise seed alone does not change the motion, the survival seed does (it scatters
the start); the curves' interval and "largest survived at every phase" follow from the walks.
"""
from __future__ import annotations

import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.sim.studies.basin import fixed_point
from maxloop.sim.studies.survival import (SurvivalSpec, curves, cycle_of, key_of, parse_sizes,
                                  scattered_start, walk_disturbed, wilson)

DOC = read_toml(DEFAULT_PARAMS_PATH)
SOURCE = str(DEFAULT_PARAMS_PATH)


@pytest.fixture(scope="module")
def cycle():
    return cycle_of(DOC, SOURCE, fixed_point(DOC, SOURCE, seconds=16.0))


def test_the_cycle_is_the_walker_s_step(cycle):
    assert cycle.step_length_m == pytest.approx(0.35, abs=0.03)        # README: 0.350 m
    assert 1 / cycle.step_s == pytest.approx(1.21, abs=0.1)            # README: 1.21 Hz
    assert 0.1 < cycle.first_strike_x_m < 0.3


def test_undisturbed_walks_on_and_large_disturbances_are_not_survived(cycle):
    def walk(kind, size, phase=0.5, seed=0):
        return walk_disturbed(SurvivalSpec(DOC, SOURCE, cycle, kind, size, phase, seed, steps_after=4))

    level = walk("step_down", 0.0)
    assert level["reached"] and level["survived"] and level["steps_after"] == 4
    down = walk("step_down", 0.03)
    assert down["reached"] and not down["survived"] and down["fall_kind"] is not None
    assert down["simulated_s"] < level["simulated_s"] + 1.0            # stopped once it fell
    shove = walk("push", 10.0)
    assert not shove["survived"]
    assert walk("push", 0.0)["survived"]


def test_seeds_scatter_the_start_because_sensor_noise_does_not_move_the_walker():
    from maxloop.sim.loop.spread import without_spread
    from maxloop.sim.studies.sweep import cosim_at
    # without the robot's spread (which --no-spread leaves out), a seed changes only the noise
    a = cosim_at(without_spread(DOC), SOURCE, {}, seed=0).run(max_time_s=4.0).gait.steps
    b = cosim_at(without_spread(DOC), SOURCE, {}, seed=5).run(max_time_s=4.0).gait.steps
    assert a == b and len(a) >= 2                                      # steps.csv identical
    fixed = fixed_point(DOC, SOURCE, seconds=12.0)
    assert scattered_start(fixed, 0) == fixed
    moved = scattered_start(fixed, 1)
    assert moved != fixed and moved != scattered_start(fixed, 2)
    assert abs(moved.interleg_rad - fixed.interleg_rad) <= 0.3 * 0.05 + 1e-12


def test_curves_count_phases_and_seeds():
    sizes = {"step_up": (0.0, 0.002, 0.004)}
    survived = {0.0: True, 0.002: True, 0.004: False}
    results = {key_of("step_up", s, n, seed): {"survived": survived[s] or (n == 0 and seed == 0)}
               for s in sizes["step_up"] for n in range(3) for seed in (0, 1)}
    (c,) = curves(results, sizes, 3, [0, 1], 20)
    assert [p["survived"] for p in c["points"]] == [6, 6, 1]
    assert c["points"][2]["survived_per_phase"] == [1, 0, 0]
    assert c["largest_survived_at_every_phase"] == 0.002
    lo, hi = c["points"][2]["interval_90"]
    assert lo < 1 / 6 < hi


def test_wilson_interval_holds_the_estimate():
    lo, hi = wilson(10, 10)
    assert hi == 1.0 and 0.7 < lo < 0.9
    assert wilson(0, 0) == (0.0, 1.0)


@pytest.mark.parametrize("setting", ["stair=0.01", "step_down=a,b", "step_down=0.5", "push"])
def test_bad_sizes_are_refused(setting):
    with pytest.raises(UserError):
        parse_sizes(setting)
