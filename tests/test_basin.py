"""The basin section (sim/studies/basin.py, maxloop basin) and the one executor behind it.

Facts: a start at the closed loop's fixed point returns to it; far corners of the section
fall, each the way the study describes (small interleg angle with a fast body: the foot
scuffs and the walker falls forward; large interleg angle with a slow body: it falls back);
refinement walks fewer starts than the dense grid and labels the grid as the dense grid
would; an interrupted run resumed gives the same files as an uninterrupted one; a worker
with another firmware library is refused.
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import MachineError, UserError
from maxloop.sim.studies.basin import (OUTCOMES, Section, StartSpec, boundaries, fixed_point, map_section,
                               refine, sign_combinations, uniform_error, walk_from)
from maxloop.sim.studies.endstate import SECTION_HEIGHT_M, EndState, leg_angles, start_state
from maxloop.sim.studies.executor import Executor, Identity, ResultStore

DOC = read_toml(DEFAULT_PARAMS_PATH)
SOURCE = str(DEFAULT_PARAMS_PATH)


@pytest.fixture(scope="module")
def fixed() -> EndState:
    return fixed_point(DOC, SOURCE, seconds=20.0)


def test_the_start_state_puts_the_swing_foot_at_the_section_height():
    from maxloop.sim.plant.params import params_from_mapping
    p = params_from_mapping(DOC, SOURCE)
    st, sw = leg_angles(p, 0.55)
    assert st - sw == pytest.approx(0.55)
    s = start_state(p, EndState(0.55, 1.2, 0.54))
    # the swing (outer) foot's arc centre is one radius plus the section height above the floor
    import math
    r, f = p.foot.radius_m, p.foot.forward_offset_m
    shank = s.outer_shank
    cy = shank.y_m + math.sin(shank.angle_rad) * f - math.cos(shank.angle_rad) * (p.shank.length_m - r)
    assert cy - r == pytest.approx(SECTION_HEIGHT_M, abs=1e-9)
    # body on the bisector, body rate the mean of the leg rates
    assert s.body.rate_rad_s == pytest.approx(-1.2)
    with pytest.raises(UserError):
        leg_angles(p, 0.01)


def test_the_fixed_point_walks_and_far_corners_fall_each_way(fixed):
    # the closed loop's end state lies near the study's (0.55 rad, 1.04 rad/s; ours 3 mm earlier)
    assert fixed.interleg_rad == pytest.approx(0.55, abs=0.05)
    assert fixed.body_rate_rad_s == pytest.approx(1.1, abs=0.25)

    def outcome(phi, psid):
        return walk_from(StartSpec(DOC, SOURCE, EndState(phi, psid, fixed.stance_rate_rad_s,
                                                         fixed.p_front_mpa, fixed.p_back_mpa),
                                   fixed, max_strides=4))

    home = outcome(fixed.interleg_rad, fixed.body_rate_rad_s)
    assert home["outcome"] == "walks" and home["strides"] == 2      # back within two strides
    assert max(home["distances"]) < 0.5
    assert outcome(0.30, 2.6)["outcome"] == "falls_forward_scuff"   # above the upper boundary
    back = outcome(0.80, 0.0)
    assert back["outcome"] == "falls_backward"                      # below the lower boundary
    assert back["simulated_s"] < 3.0                                # stopped once decided


def _fake_batch(truth):
    def run(points):
        return {f"{k}:{i}:{j}": {"outcome": truth(i, j)} for k, i, j in points}
    return run


def test_refinement_resolves_a_band_with_fewer_walks_than_the_grid():
    sec = Section((0.3, 0.8), (0.0, 2.6), 33, 33, (0.5,), coarse=5)

    def truth(i, j):        # a diagonal band, backward below, scuff above (the shape measured)
        return "walks" if abs(i - j) <= 4 else ("falls_backward" if i > j else "falls_forward_scuff")

    label, walked, results, rounds = refine(sec, _fake_batch(truth), 0)
    dense = np.array([[OUTCOMES.index(truth(i, j)) for j in range(33)] for i in range(33)])
    assert (label == dense).all()
    assert walked.sum() < 0.6 * dense.size
    assert rounds == 4                     # spacing 8 -> 4 -> 2 -> 1
    assert all(results[k]["outcome"] == OUTCOMES[label[int(k.split(":")[1]), int(k.split(":")[2])]]
               for k in results)


def test_uniform_error_bisects_to_the_first_failing_level():
    fixed = EndState(0.5, 1.0, 0.5)
    limit = 0.12

    def stream(keyed):
        out = {}
        for key, spec in keyed:
            d = np.abs(spec.start.vector() / fixed.vector() - 1.0).max()
            out[key] = {"outcome": "walks" if d <= limit + 1e-9 else "falls_backward"}
        return out

    assert len(sign_combinations()) == 26
    u = uniform_error(DOC, SOURCE, fixed, stream=stream, bisections=6)
    assert u["first_failure"] - u["uniform_error"] < 0.05 / 2 ** 6 + 1e-9
    assert u["uniform_error"] <= limit < u["first_failure"]


def test_result_store_resumes_and_drops_a_line_cut_short(tmp_path):
    path = tmp_path / "walks.jsonl"
    with ResultStore(path, {"a": 1}) as store:
        store.append("0:0:0", {"outcome": "walks"})
        store.append("0:0:1", {"outcome": "falls_backward"})
    with path.open("a") as fh:
        fh.write('{"key": "0:0:2", "resu')                 # a crash mid-line
    again = ResultStore(path, {"a": 1})
    assert set(again.results) == {"0:0:0", "0:0:1"}
    again.append("0:0:2", {"outcome": "walks"})
    again.close()
    assert set(ResultStore(path, {"a": 1}).results) == {"0:0:0", "0:0:1", "0:0:2"}
    with pytest.raises(UserError, match="other settings"):
        ResultStore(path, {"a": 2})


def test_a_worker_with_another_library_is_refused(tmp_path):
    from maxloop.firmware.firmware import LIBRARY_PATH
    lib = tmp_path / "libmaxloop.so"
    shutil.copyfile(LIBRARY_PATH, lib)
    ident = Identity.of(DEFAULT_PARAMS_PATH, library=lib)
    with lib.open("ab") as fh:                                  # the worker's copy differs
        fh.write(b"\0")
    with Executor(2, identity=ident) as ex:
        with pytest.raises(MachineError, match="refused.*firmware library"):
            list(ex.map(abs, [-1, -2]))
    good = Identity.of(DEFAULT_PARAMS_PATH)
    with Executor(2, identity=good) as ex:
        assert list(ex.map(abs, [-1, -2, -3])) == [1, 2, 3]


def test_a_walk_the_pool_cannot_be_sent_is_one_clear_error_not_a_hang():
    """A function of a module the workers cannot import (a script's, loaded by path) cannot
    be pickled: the pool's queue fails in its feeder thread and CPython 3.11's shutdown then
    waits for it for ever. The executor says so before it sends anything, for map and stream;
    in this process (jobs 1) it walks."""
    import importlib.util
    import textwrap

    spec = importlib.util.spec_from_loader("not_importable_here", loader=None)
    mod = importlib.util.module_from_spec(spec)
    exec(compile(textwrap.dedent("""
        def double(x):
            return 2 * x
    """), "a_script.py", "exec"), mod.__dict__)
    with Executor(2) as ex:
        with pytest.raises(UserError, match="cannot be sent to the worker processes"):
            list(ex.map(mod.double, [1, 2, 3]))
        with pytest.raises(UserError, match="cannot be sent to the worker processes"):
            ex.stream(mod.double, [("a", 1), ("b", 2)])
    with Executor(1) as ex:
        assert list(ex.map(mod.double, [1, 2])) == [2, 4]


def _run_cli(argv):
    from maxloop.host.cli import main
    return main(argv)


SMALL = ["basin", "--grid", "5", "--coarse", "3", "--strides", "3", "--interleg", "0.35", "0.75",
         "--body-rate", "0.0", "2.6", "--jobs", "1", "--no-plots"]


def test_an_interrupted_basin_resumed_writes_the_same_files(tmp_path, monkeypatch):
    import maxloop.sim.studies.basin as basin

    assert _run_cli(SMALL + ["--out", str(tmp_path / "whole")]) == 0
    real, calls = basin.walk_from, {"n": 0}

    def walk_then_interrupt(spec):
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt
        return real(spec)

    monkeypatch.setattr(basin, "walk_from", walk_then_interrupt)
    assert _run_cli(SMALL + ["--out", str(tmp_path / "cut")]) == 130
    kept = (tmp_path / "cut" / "walks.jsonl").read_text().splitlines()
    assert len(kept) == 1 + 5                              # header and the five walks finished
    monkeypatch.setattr(basin, "walk_from", real)
    assert _run_cli(SMALL + ["--out", str(tmp_path / "cut")]) == 0
    for name in ("basin.csv", "basin.json"):
        assert (tmp_path / "cut" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes()
    doc = json.loads((tmp_path / "whole" / "basin.json").read_text())
    assert doc["walked"] < doc["dense_grid"] or doc["walked"] == 25
    assert {s["outcome"] for s in doc["starts"]} >= {"walks"}


@pytest.mark.parametrize("argv, words", [
    (["basin", "--grid", "1"], "2..400"),
    (["basin", "--interleg", "0.8", "0.3"], "range is empty"),
    (["basin", "--stance-rate", "fast"], "not a list of numbers"),
    (["basin", "--scheduler", "udp://x:1"], "not a scheduler"),
])
def test_bad_basin_arguments_are_one_clear_error(argv, words, capsys):
    assert _run_cli(argv + ["--out", "/tmp/maxloop-basin-refused"]) == 2
    err = capsys.readouterr().err
    assert words in err and "fix:" in err and "Traceback" not in err


def test_end_states_read_from_a_telemetry_log_lie_on_the_walker_s_cycle(tmp_path):
    from maxloop.host.cli import main
    from maxloop.host.commands.basin import log_end_states

    run = tmp_path / "run"
    assert main(["sim", "--steps", "12", "--out", str(run), "--no-plots"]) == 0
    points = log_end_states(run, DEFAULT_PARAMS_PATH)
    assert len(points) >= 4                      # one per outer heel strike
    steady = np.array(points[2:])
    # the telemetry frame before the switch closes is up to 20 ms before the strike, at most
    # 2 mm of foot height more than our 3 mm section: near the section's fixed point
    # (0.570 rad, 1.04 rad/s), within an encoder count and the gyro's filtering
    assert np.abs(steady[:, 0] - 0.57).max() < 0.04
    assert np.abs(steady[:, 1] - 1.04).max() < 0.2
    with pytest.raises(UserError):
        log_end_states(tmp_path / "missing", DEFAULT_PARAMS_PATH)
