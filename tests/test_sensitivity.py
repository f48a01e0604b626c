"""The sensitivity study (sim/studies/sensitivity.py, maxloop sensitivity).

Facts: per value the survivals are counts of `maxloop survival`'s walks over phases x seeds
(the undisturbed walker survives every one, a 5 cm step down met mid-step none); a value whose walker cannot
walk has no cycle, says why and survives nothing; the fore-aft CoM moves the speed the way the
study says (forward: faster); bad input is one message before any walk.
"""
from __future__ import annotations

import csv
import json

import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.host.cli import main
from maxloop.sim.studies.sensitivity import LevelSpec, check_axes, level_gait
from maxloop.sim.studies.sweep import apply_point, parse_axis

DOC = read_toml(DEFAULT_PARAMS_PATH)
SOURCE = str(DEFAULT_PARAMS_PATH)


def test_counts_are_survival_walks_over_phases_and_seeds_and_a_walker_that_falls_survives_nothing(tmp_path, capsys):
    out = tmp_path / "sens"
    # com_forward +12 mm: the walker falls forward from its push launch (no cycle)
    code = main(["sensitivity", "--set", "body.com_forward_m=0.00254,0.012", "--disturbance", "step_down",
                 "--sizes", "step_down=0,0.05", "--phases", "2", "--seeds", "2", "--steps-after", "4",
                 "--level-seconds", "12", "--jobs", "1", "--out", str(out), "--json", "-", "--quiet",
                 "--require", "step_down.largest_survived>=0"])
    doc = json.loads(capsys.readouterr().out)
    # the gate takes the worst value: the one that falls survives not even the level floor
    assert code == 1 and not doc["gate"]["passed"]
    assert doc["gate"]["figures"]["step_down"]["largest_survived"] is None
    walks, falls = doc["rows"]
    curve = {p["size"]: p for p in walks["curves"][0]["points"]}
    assert curve[0.0]["survived"] == curve[0.0]["walks"] == 4          # 2 phases x 2 seeds
    assert curve[0.0]["survived_per_phase"] == [2, 2]
    # met mid-step a 5 cm step down fells every walk (met at phase 0, its edge just behind the
    # landing foot, the walker lunges into 0.52 m steps and some walk on: docs/plant.md)
    assert curve[0.05]["survived_per_phase"][1] == 0 and walks["falls"]  # and it says how they fell
    assert walks["curves"][0]["largest_survived_at_every_phase"] == 0.0
    assert walks["cycle"]["step_length_m"] == pytest.approx(0.35, abs=0.035)
    assert falls["cycle"] is None and (falls["level"]["fell"] or falls["level"]["why_no_cycle"])
    assert all(p["survived"] == 0 for p in falls["curves"][0]["points"])
    with (out / "sensitivity.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["body.com_forward_m"] for r in rows] == ["0.00254", "0.012"]
    assert rows[0]["step_down@0_survived"] == "4" and rows[0]["step_down@0.05_walks"] == "4"


def test_the_fore_aft_com_sets_the_speed():
    """The study: the fore-aft CoM matters (docs/plant.md: 1 mm is 0.03..0.06 m/s)."""
    def speed(com_m: float) -> float:
        changed, _ = apply_point(DOC, {"body.com_forward_m": com_m})
        return level_gait(LevelSpec(changed, SOURCE, 12.0))["speed_m_s"]
    assert speed(0.00354) - speed(0.00154) > 0.03


@pytest.mark.parametrize("setting, words", [
    ("floor.step_m=0.002", "disturbances"),
    ("firmware.debounce_ms=5", "maxloop sweep"),
    ("body.mass_kg=-1", "body.mass_kg"),
    ("body.no_such_key=1", "no_such_key"),
])
def test_bad_axes_are_refused_before_any_walk(setting, words):
    with pytest.raises(UserError) as err:
        check_axes(DOC, SOURCE, [parse_axis(setting)])
    assert words in str(err.value)


@pytest.mark.parametrize("argv, words", [
    (["sensitivity"], "--set"),
    (["sensitivity", "--set", "foot.radius_m=0.25", "--disturbance", "wobble"], "wobble"),
    (["sensitivity", "--set", "foot.radius_m=0.25", "--sizes", "step_down=-1"], "outside"),
    (["sensitivity", "--set", "foot.radius_m=0.25", "--phases", "0"], "--phases 0"),
    (["sensitivity", "--set", "foot.radius_m=0.2:0.3:40", "--seeds", "100"], "more than 20000"),
])
def test_bad_arguments_are_one_clear_error(argv, words, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
