"""Gait metrics on synthetic traces whose figures are known by construction."""
from __future__ import annotations

import math

import numpy as np
import pytest

from maxloop.sim.loop.gait import analyse
from maxloop.sim.loop.config import load_loop_config

GAIT = load_loop_config().gait
DT = 1e-3
T_STEP = 1 / 1.2      # s
L_STEP = 0.35         # m
ALPHA = 0.275         # rad: each thigh +-ALPHA, interleg 2 ALPHA = 0.55 at heel strike
KNEE_SWING = 0.6      # fraction of the step the swing knee is bent


def walker_trace(n_steps: int, tail_s: float = 0.0) -> dict[str, np.ndarray]:
    """A kinematic walker: thighs linear in time, stance foot k at k L, swing foot from
    (k-1) L to (k+1) L, a parabolic swing-foot height with 4 mm at mid-swing, a sinusoidal
    body pitch of 0.1 rad, a swing knee that bends and is straight again at 0.6 of the step.
    `tail_s` of standing still on the last stance foot follows."""
    n = int(round((n_steps * T_STEP + tail_s) / DT))
    t = np.arange(n) * DT
    k = np.minimum((t // T_STEP).astype(int), n_steps - 1)
    s = np.clip((t - k * T_STEP) / T_STEP, 0.0, 1.0)
    stance_outer = k % 2 == 0
    th_st, th_sw = ALPHA * (2 * s - 1), -ALPHA * (2 * s - 1)
    rate = np.where(t < n_steps * T_STEP, 2 * ALPHA / T_STEP, 0.0)
    x_st, x_sw = k * L_STEP, (k - 1) * L_STEP + 2 * L_STEP * s
    h_sw = 0.05 * (s - 0.5) ** 2 + 0.004
    knee_sw = np.where(s < KNEE_SWING, 0.6 * np.sin(np.pi * s / KNEE_SWING), 0.0)
    pitch = 0.1 * np.sin(2 * np.pi * s)

    def pick(a_outer, a_inner):
        return np.where(stance_outer, a_outer, a_inner), np.where(stance_outer, a_inner, a_outer)

    out = {"t_s": t, "hip_x_m": L_STEP * t / T_STEP, "hip_height_m": np.full(n, 0.6),
           "body_angle_rad": pitch,
           "body_rate_rad_s": 0.1 * 2 * np.pi / T_STEP * np.cos(2 * np.pi * s),
           "bisection_error_rad": 0.003 * np.sin(7 * t)}
    out["outer_leg_angle_rad"], out["inner_leg_angle_rad"] = pick(th_st, th_sw)
    out["outer_leg_rate_rad_s"], out["inner_leg_rate_rad_s"] = pick(rate, -rate)
    out["outer_foot_x_m"], out["inner_foot_x_m"] = pick(x_st, x_sw)
    out["outer_foot_height_m"], out["inner_foot_height_m"] = pick(np.zeros(n), h_sw)
    out["outer_force_n"], out["inner_force_n"] = pick(np.full(n, 100.0), np.zeros(n))
    out["outer_knee_rad"], out["inner_knee_rad"] = pick(np.zeros(n), knee_sw)
    return out


def test_steps_and_their_figures_are_recovered():
    res = analyse(walker_trace(30), GAIT)
    assert len(res.heel_strikes) == 29 and len(res.steps) == 28
    assert not res.fell and not res.scuffs and res.stopped_s is None
    for st in res.steps:
        assert st.length_m == pytest.approx(L_STEP, abs=1e-9)
        assert st.duration_s == pytest.approx(T_STEP, abs=DT)
        assert st.speed_m_s == pytest.approx(L_STEP / T_STEP, rel=2e-3)
        assert st.min_clearance_m == pytest.approx(0.004, abs=1e-6)
        assert st.interleg_at_heelstrike_rad == pytest.approx(2 * ALPHA, abs=4 * ALPHA * DT / T_STEP)
        assert st.end_interleg_rate_rad_s == pytest.approx(4 * ALPHA / T_STEP)
        assert st.end_body_rate_rad_s == pytest.approx(0.2 * np.pi / T_STEP, rel=1e-3)
        assert max(-st.body_pitch_min_rad, st.body_pitch_max_rad) == pytest.approx(0.1, abs=1e-4)
        ext = KNEE_SWING * T_STEP * (1 - math.asin(GAIT.knee_extended_rad / 0.6) / math.pi)
        assert st.knee_extension_s == pytest.approx(ext, abs=1.5 * DT)
        assert st.bisection_error_max_rad <= 0.003
    summary = res.summary()
    assert summary["steps"] == 28 and summary["steady_steps"] == 28 - GAIT.steady_skip_steps
    assert summary["step_frequency_hz"] == pytest.approx(1.2, rel=2e-3)
    assert summary["end_state"]["interleg_rad"] == pytest.approx(0.55, abs=2e-3)
    assert summary["bisection_error_max_rad"] == pytest.approx(0.003, rel=1e-3)
    assert [h.foot for h in res.heel_strikes[:3]] == ["inner", "outer", "inner"]


def _fall(trace, from_s: float, hip_dx_m: float) -> dict:
    i = int(from_s / DT)
    drop = np.clip((trace["t_s"][i:] - from_s) * 0.5, 0, 0.5)
    trace["hip_height_m"][i:] = 0.6 - drop
    stance = "outer" if trace["outer_force_n"][i] > trace["inner_force_n"][i] else "inner"
    trace["hip_x_m"][i:] = trace[f"{stance}_foot_x_m"][i] + hip_dx_m
    return trace


@pytest.mark.parametrize("dx,kind", [(+0.2, "forward"), (-0.2, "backward")])
def test_a_fall_is_detected_and_its_direction_classified(dx, kind):
    trace = _fall(walker_trace(12, tail_s=2.0), 12 * T_STEP + 0.1, dx)
    res = analyse(trace, GAIT)
    assert res.fell and res.fall.kind == kind
    t_expected = 12 * T_STEP + 0.1 + (0.6 - GAIT.fall_hip_height_m) / 0.5
    assert res.fall.t_s == pytest.approx(t_expected, abs=2 * DT)
    assert res.summary()["fell"] is True and res.summary()["fall_kind"] == kind
    assert len(res.steps) == 10


def test_a_stance_knee_that_gives_way_before_a_fall_is_a_knee_collapse():
    trace = _fall(walker_trace(12, tail_s=2.0), 12 * T_STEP + 0.1, +0.2)
    stance = analyse(walker_trace(12, tail_s=2.0), GAIT).heel_strikes[-1].foot
    i = int((12 * T_STEP) / DT)
    trace[f"{stance}_knee_rad"][i:] = np.clip((trace["t_s"][i:] - trace["t_s"][i]) * 2, 0, 1)
    assert analyse(trace, GAIT).fall.kind == "knee_collapse"


def test_a_swing_foot_touching_in_mid_swing_is_a_scuff_and_names_the_fall():
    trace = walker_trace(12, tail_s=2.0)
    # step 10 (stance outer, k even): the inner swing foot touches the floor in mid-swing
    mid = int((10.5 * T_STEP) / DT)
    trace["inner_force_n"][mid:mid + 30] = 40.0
    trace["inner_foot_height_m"][mid:mid + 30] = 0.0
    res = analyse(trace, GAIT)
    assert [s.kind for s in res.scuffs] == ["short_touchdown"]
    assert res.scuffs[0].t_s == pytest.approx(10.5 * T_STEP, abs=DT)
    assert res.steps[9].min_clearance_m == 0.0
    fallen = _fall(trace, 10.5 * T_STEP + 0.1, +0.2)
    assert analyse(fallen, GAIT).fall.kind == "foot_scuff"


def test_a_walker_that_stands_still_is_found_stopped_not_fallen():
    res = analyse(walker_trace(8, tail_s=GAIT.stall_timeout_s + 1.0), GAIT)
    assert not res.fell
    assert res.stopped_s == pytest.approx(7 * T_STEP + GAIT.stall_timeout_s, abs=2 * DT)


def test_a_swing_foot_dragged_through_mid_swing_is_a_scuff():
    trace = walker_trace(12)
    # step 10: the inner foot never leaves the floor until after mid-swing
    i0, i1 = int(10 * T_STEP / DT) + 1, int(10.7 * T_STEP / DT)
    trace["inner_force_n"][i0 - 2:i1] = 30.0
    trace["inner_foot_height_m"][i0 - 2:i1] = 0.0
    res = analyse(trace, GAIT)
    assert [(s.kind, s.foot) for s in res.scuffs] == [("mid_swing_contact", "inner")]
    assert res.scuffs[0].t_s == pytest.approx(10.25 * T_STEP, abs=2 * DT)
