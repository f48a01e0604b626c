"""The gate: a fall or a failed requirement exits 1, a bad expression 2, Ctrl-C 130."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from maxloop.core.errors import UserError
from maxloop.host.cli import main
from maxloop.host.gate import gate_summary, parse_requirement

DOCS = Path(__file__).resolve().parents[1] / "docs"
FALL_FLOOR = "step:0.6:0.02"      # a 2 cm step up 0.6 m ahead: the walker trips at about 2 s


@pytest.mark.parametrize("text, expected", [
    ("speed_m_s>=0.38", ("speed_m_s", ">=", 0.38)),
    (" co2_per_step_mg <= 220 ", ("co2_per_step_mg", "<=", 220.0)),
    ("end_state.body_rate_rad_s<1.3", ("end_state.body_rate_rad_s", "<", 1.3)),
    ("steps==3", ("steps", "==", 3.0)),
    ("scuffs!=1e1", ("scuffs", "!=", 10.0)),
    ("fall_time_s>-.5", ("fall_time_s", ">", -0.5)),
])
def test_requirements_parse_as_name_op_number(text, expected):
    r = parse_requirement(text)
    assert (r.name, r.op, r.number) == expected


@pytest.mark.parametrize("text", [
    "speed_m_s", "speed_m_s>=", ">=0.3", "speed_m_s=>0.3", "speed_m_s=0.3", "speed_m_s>=abc",
    "__import__('os').system('true')>=0", "speed_m_s>=0.3 and 1", "speed_m_s>=0.3;x", "1>=0",
    "speed_m_s>=nan", "speed_m_s>=inf",
])
def test_anything_else_is_a_user_error_never_evaluated(text):
    with pytest.raises(UserError, match="NAME OP NUMBER|not finite"):
        parse_requirement(text)


def test_the_gate_of_a_summary():
    summary = {"fell": False, "speed_m_s": 0.34, "end_state": {"body_rate_rad_s": 1.26},
               "min_clearance_m": None, "fall_kind": None}
    req = [parse_requirement("speed_m_s>=0.3"), parse_requirement("end_state.body_rate_rad_s<1.3")]
    assert gate_summary(summary, req).passed
    assert not gate_summary(summary, [parse_requirement("speed_m_s>=0.38")]).passed
    # a figure the run could not define fails a requirement on it
    assert not gate_summary(summary, [parse_requirement("min_clearance_m>=0")]).passed
    fell = {**summary, "fell": True, "fall_kind": "forward", "fall_time_s": 3.0}
    assert not gate_summary(fell, req).passed
    assert gate_summary(fell, req, allow_fall=True).passed
    with pytest.raises(UserError, match="not a key"):
        gate_summary(summary, [parse_requirement("speed>=0.3")])
    with pytest.raises(UserError, match="not a number"):
        gate_summary({**summary, "launch": "push"}, [parse_requirement("launch>=1")])


def _sim(tmp_path, name, *extra):
    out = tmp_path / name
    code = main(["sim", "--seconds", "6", "--no-plots", "--out", str(out), *extra])
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else None
    return code, summary


def test_a_fall_exits_1_and_allow_fall_accepts_it(tmp_path):
    code, summary = _sim(tmp_path, "fall", "--floor", FALL_FLOOR)
    assert summary["fell"] and code == 1
    assert summary["gate"]["passed"] is False
    code, summary = _sim(tmp_path, "allowed", "--floor", FALL_FLOOR, "--allow-fall")
    assert summary["fell"] and code == 0


def test_a_failed_requirement_exits_1_a_met_one_0(tmp_path):
    code, summary = _sim(tmp_path, "walk", "--require", "speed_m_s>=0.3",
                         "--require", "co2_per_step_mg<=220")
    assert not summary["fell"] and summary["speed_m_s"] >= 0.3 and code == 0
    code, summary = _sim(tmp_path, "slow", "--require", "speed_m_s>=0.5")
    assert summary["speed_m_s"] < 0.5 and code == 1
    failed = [c for c in summary["gate"]["checks"] if not c["passed"]]
    assert [c["check"] for c in failed] == ["speed_m_s>=0.5"]


def test_a_bad_expression_or_unknown_name_exits_2_with_one_message(tmp_path, capsys):
    assert main(["sim", "--seconds", "6", "--require", "speed>0.3; rm", "--out",
                 str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "NAME OP NUMBER" in err and "Traceback" not in err
    assert not (tmp_path / "x" / "summary.json").exists()       # refused before the walk
    code, _ = _sim(tmp_path, "unknown", "--require", "sped_m_s>=0.3")
    err = capsys.readouterr().err
    assert code == 2 and "sped_m_s" in err and "did you mean speed_m_s" in err   # the nearest key
    assert not (tmp_path / "unknown" / "summary.json").exists()        # checked before the walk


def test_ctrl_c_exits_130(monkeypatch, tmp_path):
    from maxloop.sim.loop.cosim import Cosim

    def interrupted(self, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(Cosim, "run", interrupted)
    assert main(["sim", "--seconds", "6", "--no-plots", "--out", str(tmp_path / "r")]) == 130


def test_sweep_gates_each_walk_and_overall(tmp_path):
    out = tmp_path / "sw"
    code = main(["sweep", "--set", "firmware.latch_pulse_ms=8,60", "--seconds", "6", "--jobs", "1",
                 "--no-plots", "--out", str(out), "--require", "steps>=3"])
    doc = json.loads((out / "sweep.json").read_text())
    walks = {g["point"]["firmware.latch_pulse_ms"]: g for g in doc["gate"]["walks"]}
    assert code == 1 and doc["gate"]["passed"] is False
    assert walks[8.0]["passed"] is False and "no fall" in walks[8.0]["failed"]    # 8 ms: it trips
    assert walks[60.0]["passed"] is True
    assert main(["sweep", "--set", "firmware.latch_pulse_ms=60", "--seconds", "6", "--jobs", "1",
                 "--no-plots", "--out", str(tmp_path / "ok"), "--require", "steps>=3"]) == 0
    # an unknown name is refused before any walk
    assert main(["sweep", "--set", "firmware.latch_pulse_ms=60", "--seconds", "6",
                 "--out", str(tmp_path / "bad"), "--require", "sped>=1"]) == 2
    assert not (tmp_path / "bad" / "sweep.json").exists()


def test_stability_without_an_estimate_exits_1(tmp_path):
    out = tmp_path / "st"
    # launches scattered eight times wider than the default: every walk falls
    code = main(["stability", "--launches", "2", "--seconds", "15", "--spread", "8", "--jobs", "1",
                 "--no-plots", "--out", str(out)])
    doc = json.loads((out / "stability.json").read_text())
    assert code == 1 and doc["gate"]["passed"] is False and doc["fell"] == 2
    assert {n["section"] for n in doc["no_estimate"]} == {"outer", "inner"}


def test_the_exit_codes_are_documented():
    text = (DOCS / "gate.md").read_text()
    for code, meaning in (("0", "passed"), ("1", "fell"), ("2", "user error"), ("130", "interrupted")):
        assert f"| {code} |" in text and meaning in text, code
    readme = (DOCS.parent / "README.md").read_text()
    assert "--require" in readme and "maxloop compare" in readme and "walk.gif" in readme


def test_stability_requirements_gate_the_estimate():
    from maxloop.host.commands.stability import stability_gate
    from maxloop.host.gate import parse_requirement

    class M:      # an estimate's figures (sim.studies.stability.Multipliers)
        def __init__(self, section, largest):
            self.section, self.largest, self.strides, self.stable = section, largest, 40, largest < 1
            self.largest_spread = (largest - 0.05, largest + 0.05)     # its bootstrap 5..95 %
    both = [M("outer", 0.4), M("inner", 0.55)]
    assert stability_gate(both, [])["passed"]
    assert stability_gate(both, [], [parse_requirement("largest_abs<=0.6")])["passed"]
    slow = stability_gate(both, [], [parse_requirement("largest_abs<=0.5")])
    assert not slow["passed"] and "largest_abs<=0.5" in slow["failed"][0]
    assert not stability_gate([M("outer", 1.02), M("inner", 0.5)], [])["passed"]
    # without an estimate a requirement on it fails too, never passes by default
    none = stability_gate([], [{"section": "outer", "why": "x"}, {"section": "inner", "why": "x"}],
                          [parse_requirement("largest_abs<=0.6")])
    assert not none["passed"] and len(none["failed"]) == 3


def test_stability_refuses_an_unknown_name_before_walking(tmp_path):
    assert main(["stability", "--launches", "2", "--seconds", "15", "--require", "largest<=1",
                 "--out", str(tmp_path / "st")]) == 2
    assert not (tmp_path / "st" / "stability.json").exists()
