"""Floquet multipliers of the closed loop from perturbed launches (sim/studies/stability.py)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from maxloop.host.cli import main
from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.sim.studies.stability import (END_STATE_SCALE, Walk, estimate, fit_map, launch_points, stride_states,
                           walk_launches)

DOC = read_toml(DEFAULT_PARAMS_PATH)


def _synthetic_walks(a: np.ndarray, walks: int = 12, strides: int = 14, noise: float = 0.002,
                     seed: int = 3) -> list[Walk]:
    """Walks whose outer-foot strides follow e_{k+1} = A e_k (scaled units) plus noise; the
    inner-foot steps in between carry the same states (they are not used for 'outer')."""
    rng = np.random.default_rng(seed)
    fixed = np.array([0.52, -1.4, 1.25])
    out = []
    for _ in range(walks):
        e = rng.uniform(-2.0, 2.0, 3)
        states, feet = [], []
        for _ in range(strides):
            x = fixed + END_STATE_SCALE * (e + rng.normal(0.0, noise, 3))
            states += [x, x]
            feet += ["inner", "outer"]
            e = a @ e
        out.append(Walk({}, np.array(states), tuple(feet), False))
    return out


def test_the_estimate_recovers_a_known_stride_map():
    rot = np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    a = rot @ np.diag([0.6, 0.35, 0.1]) @ rot.T
    m = estimate(_synthetic_walks(a), "outer")
    assert sorted(abs(m.eigenvalues)) == pytest.approx([0.1, 0.35, 0.6], abs=0.03)
    assert m.stable and m.largest_spread[0] <= m.largest <= m.largest_spread[1] + 0.02
    assert m.fixed_point == pytest.approx([0.52, -1.4, 1.25], abs=0.01)


def test_the_map_fit_finds_a_growing_mode_too():
    """An unstable cycle has no settled strides to take a fixed point from (and the walker
    falls: estimate() uses walks that stayed up); given the fixed point, the fit still sees
    the growing mode."""
    walks = _synthetic_walks(np.diag([1.15, 0.3, 0.1]), strides=10)
    series = [stride_states(w, "outer") for w in walks]
    a, pairs = fit_map(series, np.array([0.52, -1.4, 1.25]))
    assert pairs == 12 * 9                                  # every stride pair of 12 walks
    eig = np.linalg.eigvals(a)
    assert max(abs(eig)) == pytest.approx(1.15, abs=0.03)


def test_too_few_walks_or_strides_is_a_clear_error():
    walks = _synthetic_walks(np.diag([0.5, 0.3, 0.1]), walks=1)
    with pytest.raises(UserError, match="strides after the launch"):
        estimate(walks, "outer")


def test_launch_points_are_seeded_and_scale_with_the_spread():
    a, b = launch_points(DOC, 5, 1.0, seed=7), launch_points(DOC, 5, 1.0, seed=7)
    assert a == b
    base = DOC["launch_push"]["stance_leg_rate_rad_s"]
    wide = launch_points(DOC, 200, 2.0, seed=1)
    rates = [p["launch_push.stance_leg_rate_rad_s"] / base - 1.0 for p in wide]
    assert 0.25 < max(np.abs(rates)) <= 0.30              # +-15 % at spread 1, doubled


@pytest.mark.slow
def test_the_default_walker_is_stable_and_recovers_from_scattered_launches():
    """Measured on the calibrated default (8 launches scattered +-15 %, 30 s): none fall; the
    largest multiplier of the stride map 0.42 (outer) and 0.48 (inner). (The gait-only
    calibration, 2.8 mm of clearance: 1 of 8 fell.)"""
    walks = walk_launches(DOC, str(DEFAULT_PARAMS_PATH), launch_points(DOC, 8, 1.0, seed=0), 30.0)
    assert not any(w.fell for w in walks)
    for section in ("outer", "inner"):
        m = estimate(walks, section)
        assert m.stable and m.largest < 0.8, (section, m.eigenvalues)
        assert m.strides >= 12


def test_bad_command_lines_get_one_clear_message(tmp_path, capsys):
    for argv, words in ((["--launches", "1"], "--launches"), (["--spread", "0"], "--spread"),
                        (["--seconds", "5"], "--seconds"), (["--jobs", "0"], "--jobs"),
                        (["--out", "/proc/nowhere"], "cannot write"),
                        (["--params", "/nonexistent.toml"], "file not found")):
        assert main(["stability", "--out", str(tmp_path / "x"), *argv]) == 2
        err = capsys.readouterr().err
        assert words in err and "fix:" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_the_command_writes_its_json_and_plot(tmp_path, capsys):
    out = tmp_path / "st"
    assert main(["stability", "--launches", "4", "--seconds", "20", "--out", str(out)]) == 0
    assert "stride map" in capsys.readouterr().out
    doc = json.loads((out / "stability.json").read_text())
    assert doc["settings"]["launches"] == 4 and len(doc["launches"]) == 4
    assert [s["section"] for s in doc["sections"]] == ["outer", "inner"]
    assert all(len(s["multipliers"]) == 3 for s in doc["sections"])
    assert (out / "stability.png").read_bytes()[:4] == b"\x89PNG"
