"""The robot's spread (sim/loop/spread.py): each source moves the walk when on and not when off,
each from its own seeded stream, the same seed gives the same walk, the flags reach the walks,
bad levels are refused."""
from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.host.cli import main
from maxloop.sim.loop.config import load_loop_config, loop_config_from_dict
from maxloop.sim.loop.cosim import Cosim
from oracle.spread import ValveJitter      # the per-step oracle (the engine's: test_native_parts)
from maxloop.sim.loop.spread import (LEVEL_KEYS, SOURCES, doc_without, parse_sources,
                             streams, without_spread)
from maxloop.sim.plant.floor import Floor
from maxloop.sim.plant.params import load_params

PARAMS = load_params()
# the knee as built (the default file has its figures at 0, and the `knee` source scales them)
AS_BUILT = PARAMS.replace(knee=dataclasses.replace(PARAMS.knee, latch_play_rad=0.05,
                                                   coulomb_friction_nm=0.02, viscous_damping_nms_rad=0.005))
LOOP = load_loop_config()
NONE = LOOP.without_spread(SOURCES)
RUN_S = 3.0


def only(source: str):
    return LOOP.without_spread([s for s in SOURCES if s != source])


@pytest.fixture(scope="module")
def clean():
    return Cosim(PARAMS, NONE, seed=3).run(max_time_s=RUN_S)


def test_the_file_turns_every_source_on():
    assert LOOP.spread.on == SOURCES and NONE.spread.on == ()


@pytest.mark.parametrize("source", SOURCES)
def test_each_source_alone_moves_the_walk_and_its_seed_gives_the_same_walk_again(source, clean):
    params = AS_BUILT if source == "knee" else PARAMS
    if source == "knee":
        clean = Cosim(params, NONE, seed=3).run(max_time_s=RUN_S)
    a = Cosim(params, only(source), seed=3).run(max_time_s=RUN_S)
    assert not np.array_equal(a.truth["hip_x_m"], clean.truth["hip_x_m"])
    again = Cosim(params, only(source), seed=3).run(max_time_s=RUN_S)
    for name, column in a.truth.items():
        assert np.array_equal(column, again.truth[name]), name
    assert a.uart == again.uart
    other = Cosim(params, only(source), seed=4).run(max_time_s=RUN_S)
    assert not np.array_equal(a.truth["hip_x_m"], other.truth["hip_x_m"])      # a seed is a sample


def test_a_source_at_level_0_is_off_and_draws_nothing(clean):
    zero = dataclasses.replace(LOOP, spread=dataclasses.replace(
        LOOP.spread, **{LEVEL_KEYS[s]: 0.0 for s in SOURCES}))
    res = Cosim(PARAMS, zero, seed=3).run(max_time_s=RUN_S)
    for name, column in clean.truth.items():
        assert np.array_equal(column, res.truth[name]), name


def test_turning_one_source_off_leaves_the_others_draws_alone():
    all_on = Cosim(PARAMS, LOOP, seed=7)
    no_launch = Cosim(PARAMS, LOOP.without_spread(["launch"]), seed=7)
    no_floor = Cosim(PARAMS, LOOP.without_spread(["floor"]), seed=7)
    assert all_on.floor == no_launch.floor != no_floor.floor          # the same floor heights
    rates = lambda c: (c.initial.inner_thigh.rate_rad_s, c.initial.outer_thigh.rate_rad_s)  # noqa: E731
    assert rates(all_on) == rates(no_floor) != rates(no_launch)       # the same launch
    # and the gyro's noise stream is the one it had before the spread existed
    legacy = np.random.default_rng(np.random.SeedSequence(7).spawn(3)[0])
    assert streams(7)["gyro"].standard_normal(4).tolist() == legacy.standard_normal(4).tolist()


def test_the_launch_scatter_moves_each_leg_rate_within_its_level_and_only_a_launch():
    level = LOOP.spread.launch_rate_rad_s
    base = Cosim(PARAMS, NONE, seed=0).initial       # push: the inner leg stands
    moved = []
    for seed in range(8):
        s = Cosim(PARAMS, only("launch"), seed=seed).initial
        d = (s.inner_thigh.rate_rad_s - base.inner_thigh.rate_rad_s,
             s.outer_thigh.rate_rad_s - base.outer_thigh.rate_rad_s)
        assert all(abs(x) <= level + 1e-12 for x in d)
        moved.append(d)
    assert len(set(moved)) == 8
    given = base                                      # a walk from a given state is not moved
    assert Cosim(PARAMS, LOOP, seed=5, initial=given).initial == given


def test_the_floor_roughness_is_within_its_level_from_half_a_metre_and_keeps_a_step_edge():
    amp, spacing = LOOP.spread.floor_roughness_m, LOOP.spread.floor_spacing_m
    floor = Cosim(PARAMS, only("floor"), seed=2).floor
    xs, ys = np.array(floor.x_m), np.array(floor.y_m)
    assert np.all(ys[xs <= 0.5] == 0.0) and np.abs(ys).max() <= amp
    assert np.abs(ys[xs > 0.5]).max() > 0.5 * amp and np.allclose(np.diff(xs[(xs > 0.5) & (xs < 100)]), spacing)
    step = Floor.steps([3.0], [0.01]).roughened(np.random.default_rng(0), amp, spacing)
    assert step.height_at(2.9999) < 0.01 - amp and step.height_at(3.0002) > 0.01 - amp
    assert "roughness" in floor.name


def test_the_knee_as_built_varies_within_its_tolerance_once_a_walk():
    level, knee = LOOP.spread.knee_tolerance, AS_BUILT.knee
    drawn = set()
    for seed in range(8):
        c = Cosim(AS_BUILT, only("knee"), seed=seed)
        k = c.robot.params.knee
        figures = (k.coulomb_friction_nm / knee.coulomb_friction_nm,
                   k.viscous_damping_nms_rad / knee.viscous_damping_nms_rad,
                   k.latch_play_rad / knee.latch_play_rad)
        assert all(abs(f - 1.0) <= level + 1e-12 for f in figures)
        assert c.robot.knee_dissipation[0].max_force == k.coulomb_friction_nm   # the plant's own
        drawn.add(figures)
    assert len(drawn) == 8 and c.params.knee == knee      # the file's figures stay as they are
    assert Cosim(AS_BUILT, NONE, seed=3).robot.params.knee == knee


def test_valve_edges_reach_the_plant_within_the_jitter():
    jitter = ValveJitter(0.004, 0.001, np.random.default_rng(1), initial=0)
    commanded, waiting, delays = 0, {}, []
    for k in range(1, 4011):
        if k % 50 == 0 and k <= 4000:
            commanded ^= 0b0101                        # two valves change together
            waiting = {0b0001: k, 0b0100: k}
        delivered = jitter.delivered_at(commanded, k)
        for bit, since in list(waiting.items()):
            if delivered & bit == commanded & bit:
                delays.append(k - since)
                del waiting[bit]
    assert len(delays) == 2 * 80 and set(delays) == {0, 1, 2, 3, 4}


def test_a_short_pulse_is_delivered_whole_and_in_order():
    jitter = ValveJitter(0.02, 0.001, np.random.default_rng(5), initial=0)
    seen = [jitter.delivered_at(1 if 10 <= k < 12 else 0, k) for k in range(60)]
    rises, falls = seen.index(1), len(seen) - seen[::-1].index(1)
    assert 10 <= rises < falls and seen[falls:] == [0] * (60 - falls)


def test_with_valve_jitter_the_plant_follows_the_firmware_a_few_steps_late():
    res = Cosim(PARAMS, only("valve"), seed=1).run(max_time_s=RUN_S)
    fw, plant = res.truth["fw_valves"].astype(int), res.truth["valves"].astype(int)
    limit = int(round(LOOP.spread.valve_jitter_s / PARAMS.physics.step_s))
    walking = int(np.flatnonzero(res.truth["fw_state"] != 0)[0])
    lags = []
    for bit in (1, 2, 4, 8):
        f_edges = np.flatnonzero(np.diff(fw[walking:] & bit))
        p_edges = np.flatnonzero(np.diff(plant[walking:] & bit))
        assert len(f_edges) == len(p_edges)
        lags += (p_edges - f_edges).tolist()
    assert min(lags) >= 0 and max(lags) <= limit and len(set(lags)) > 2


@pytest.mark.parametrize("text, want", [("all", SOURCES), ("floor", ("floor",)),
                                        ("valve, launch,valve", ("valve", "launch"))])
def test_source_lists_parse(text, want):
    assert parse_sources(text) == want


@pytest.mark.parametrize("text", ["", ",", "floors", "launch,all"])
def test_a_bad_source_list_is_refused(text):
    with pytest.raises(UserError, match="--spread-off"):
        parse_sources(text)


@pytest.mark.parametrize("key, value, words", [
    ("valve_jitter_s", -0.001, "must be in [0, 0.02], got -0.001"), ("switch_bounce_s", 0.5, "must be in [0, 0.02], got 0.5"),
    ("floor_roughness_m", 0.01, "must be in [0, 0.002], got 0.01"), ("floor_spacing_m", 0.0, "must be in (0, 1], got 0.0"),
    ("launch_rate_rad_s", "fast", "must be a number"), ("valve_jiter_s", 0.001, "'valve_jiter_s' -> 'valve_jitter_s'"),
])
def test_a_bad_spread_level_is_refused_with_its_key(key, value, words):
    doc = read_toml(DEFAULT_PARAMS_PATH)
    doc["spread"][key] = value
    with pytest.raises(UserError, match="spread") as err:
        loop_config_from_dict(doc, "bad.toml")
    assert words in str(err.value)


def test_doc_without_changes_a_copy_only():
    doc = read_toml(DEFAULT_PARAMS_PATH)
    keep = copy.deepcopy(doc)
    off = doc_without(doc, ["floor", "bounce"])
    assert doc == keep
    spread = loop_config_from_dict(off, "x").spread
    assert spread.on == ("launch", "valve", "knee")
    assert loop_config_from_dict(without_spread(doc), "x").spread.on == ()


@pytest.mark.parametrize("flags, on", [([], list(SOURCES)), (["--no-spread"], []),
                                       (["--spread-off", "floor,valve"], ["launch", "bounce", "knee"]),
                                       (["--spread-off", "floor", "--spread-off", "launch"],
                                        ["bounce", "valve", "knee"])])
def test_the_sim_flags_reach_the_walk_and_run_json(flags, on, tmp_path):
    out = tmp_path / "run"
    assert main(["sim", "--seconds", "1", "--no-plots", "--out", str(out), *flags]) == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["spread"]["on"] == on
    assert ("roughness" in meta["floor"]) == ("floor" in on)


def test_a_bad_spread_flag_is_one_message(tmp_path, capsys):
    assert main(["sim", "--seconds", "1", "--out", str(tmp_path / "o"), "--spread-off", "floor,nope"]) == 2
    err = capsys.readouterr().err
    assert "'nope'" in err and "fix:" in err and "Traceback" not in err


def test_the_sweep_flags_reach_its_walks(tmp_path):
    out = tmp_path / "sw"
    assert main(["sweep", "--set", "body.mass_kg=8", "--seconds", "2", "--jobs", "1", "--no-plots",
                 "--out", str(out), "--spread-off", "floor"]) == 0
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["settings"]["spread_off"] == ["floor"]


def test_the_stride_map_studies_walk_the_deterministic_walker():
    from maxloop.sim.studies.basin import fixed_point
    doc = read_toml(DEFAULT_PARAMS_PATH)
    a = fixed_point(doc, "max.toml", seconds=8.0, seed=0)
    b = fixed_point(doc, "max.toml", seconds=8.0, seed=9)
    assert a == b                   # without the spread a seed does not move the walker


def test_the_spread_table_pools_the_steps_of_its_seeds_and_sets():
    from maxloop.sim.studies.spread import markdown, spread_table
    doc = read_toml(DEFAULT_PARAMS_PATH)
    rows = spread_table(doc, str(DEFAULT_PARAMS_PATH), [0, 1], 16.0, jobs=1,
                        sets=(("none", ()), ("floor", ("floor",))))
    none, floor = rows
    assert none["walks"] == floor["walks"] == 2 and none["falls"] == 0
    assert none["steps"] >= 8 and none["steps"] % 2 == 0            # the same walk twice
    assert floor["interleg_rad"][1] > none["interleg_rad"][1]
    table = markdown(rows, doc, 2, 16.0, 10)
    assert "| floor | 2 (0) |" in table and "prototype (Table V)" in table and "0.55 ± 0.06" in table


def test_the_survival_flags_refuse_a_bad_source_before_any_walk(tmp_path, capsys):
    assert main(["survival", "--spread-off", "floor,nope", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "'nope'" in err and "fix:" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
