"""The run report: summary keys and truth columns documented, files written, CLI behaviour."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from maxloop.host.cli import main
from maxloop.sim.loop.report import merge_sections
from maxloop.sim.loop.trace import OBSERVER_COLUMNS, TRUTH_COLUMNS, load_truth

DOC = (Path(__file__).resolve().parents[1] / "docs" / "sim.md").read_text()
REQUIRED = ("steps", "fell", "step_length_m", "step_frequency_hz", "speed_m_s", "min_clearance_m",
            "body_pitch_max_rad", "interleg_at_heelstrike_rad", "end_state.interleg_rad",
            "end_state.interleg_rate_rad_s", "end_state.body_rate_rad_s",
            "bisection_error_max_rad")


def test_merging_sections_refuses_a_key_given_twice_with_different_values():
    assert merge_sections([{"a": 1}, {"b": 2}, {"a": 1}]) == {"a": 1, "b": 2}
    with pytest.raises(ValueError, match="'a'"):
        merge_sections([{"a": 1}, {"a": 2}])


def test_every_truth_column_is_documented():
    from maxloop.sim.loop.trace import OBSERVER_COLUMNS
    for name, (unit, _) in {**TRUTH_COLUMNS, **OBSERVER_COLUMNS}.items():
        assert f"| `{name}` | {unit} |" in DOC, name


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    extra = out / "elsewhere" / "s.json"
    code = main(["sim", "--steps", "3", "--seed", "2", "--out", str(out / "r"),
                 "--summary-json", str(extra)])
    return code, out / "r", extra


def test_maxloop_sim_writes_the_run_directory(sim_run):
    code, run_dir, extra = sim_run
    assert code == 0
    for name in ("summary.json", "run.json", "telemetry.bin", "truth", "steps.csv",
                 "traces.png", "stick.png"):
        assert (run_dir / name).stat().st_size > 0, name
    summary = json.loads((run_dir / "summary.json").read_text())
    assert json.loads(extra.read_text()) == summary
    assert summary["steps"] == 3 and summary["seed"] == 2
    for dotted in REQUIRED:
        value = summary
        for part in dotted.split("."):
            value = value[part]
        assert value is not None or dotted == "min_clearance_m", dotted
        assert f"`{dotted}`" in DOC or f"`{dotted.split('.')[0]}." in DOC, dotted
    truth = load_truth(run_dir / "truth")
    assert list(truth) == list(TRUTH_COLUMNS) + list(OBSERVER_COLUMNS)   # + the gas account
    assert np.all(np.diff(truth["t_s"]) > 0)
    # every frame of the firmware's UART is in telemetry.bin
    meta = json.loads((run_dir / "run.json").read_text())
    frames_expected = meta["firmware_end"]["tick_ms"] // 20
    assert len((run_dir / "telemetry.bin").read_bytes()) >= 37 * (frames_expected - 1)


def test_a_bad_parameter_file_is_one_clear_message(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = (Path(__file__).resolve().parents[1] / "sim" / "config" / "max.toml").read_text()
    bad.write_text(text.replace("counts_per_rev = 2000", "counts_per_rev = -5"))
    assert main(["sim", "--steps", "1", "--params", str(bad), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "counts_per_rev" in err and "Traceback" not in err
    assert main(["sim", "--params", str(tmp_path / "missing.toml")]) == 2


def test_floor_specs_make_the_floors_they_name():
    from maxloop.sim.plant.floor import Floor
    from maxloop.core.errors import UserError
    assert Floor.parse("level").height_at(5.0) == 0.0
    step = Floor.parse("step:2.0:-0.01")
    assert step.height_at(1.9) == 0.0 and step.height_at(2.1) == pytest.approx(-0.01)
    assert Floor.parse("slope:0.02:1.0").height_at(2.0) == pytest.approx(np.tan(0.02))
    assert Floor.parse("random:4:0.002").name == "random(seed=4)"
    for bad in ("bumpy", "step:2.0", "slope:x", "random:1.5"):
        with pytest.raises(UserError, match="--floor"):
            Floor.parse(bad)
