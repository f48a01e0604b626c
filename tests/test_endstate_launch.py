"""`maxloop sim --launch end-state:PHI,PHIDOT,PSIDOT`: a walk started just before a heel strike
in the study's end state (sim/studies/endstate.py, the basin's start). The start is that
state, to the bit; from the deterministic walker's own end state it walks on."""
from __future__ import annotations

import json

import pytest

from maxloop.host.cli import main
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.plant.params import load_params
from maxloop.sim.studies.endstate import end_state_cosim_kw, parse_end_state_launch

P = load_params()


def test_the_end_state_gives_the_stance_rate_and_round_trips():
    end = parse_end_state_launch("end-state:0.55,-1.15,1.03")
    assert (end.interleg_rad, end.body_rate_rad_s) == (0.55, 1.03)
    assert end.stance_rate_rad_s == pytest.approx(1.03 - 1.15 / 2, abs=1e-12)
    assert end.interleg_rate_rad_s == pytest.approx(-1.15, abs=1e-12)
    assert parse_end_state_launch("push") is None


def test_the_walk_starts_in_the_given_end_state():
    end = parse_end_state_launch("end-state:0.56,-0.9,1.05")
    s = Cosim(P, load_loop_config(), **end_state_cosim_kw(P, end)).robot.snapshot()
    assert s.inner_leg_angle_rad - s.outer_leg_angle_rad == pytest.approx(0.56, abs=1e-9)
    assert s.body_rate_rad_s == pytest.approx(1.05, abs=1e-9)
    assert s.inner_leg_rate_rad_s - s.outer_leg_rate_rad_s == pytest.approx(-0.9, abs=1e-9)
    assert s.outer_foot_height_m == pytest.approx(0.003, abs=1e-6)     # on the section


def test_maxloop_sim_walks_on_from_the_deterministic_end_state(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["sim", "--launch", "end-state:0.566,-0.68,1.033", "--no-spread", "--seconds", "15",
                 "--no-plots", "--quiet", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["fell"] and summary["steps"] >= 15
    assert json.loads((out / "run.json").read_text())["launch"] == "end-state:0.566,-0.68,1.033"
