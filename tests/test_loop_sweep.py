"""Parameter sweeps (`maxloop sweep`, sim/studies/sweep.py): settings, refusals, walks, files."""
from __future__ import annotations

import csv
import json
import re
import signal

import pytest

from maxloop.host.cli import main
from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.sim.plant.floor import Floor
from maxloop.sim.studies.sweep import FIGURES, Axis, apply_point, check_points, grid, parse_axis, run_sweep

DOC = read_toml(DEFAULT_PARAMS_PATH)
SOURCE = str(DEFAULT_PARAMS_PATH)


def test_a_setting_is_a_list_or_a_range_with_both_ends():
    assert parse_axis("body.mass_kg=7,8.5,9") == Axis("body.mass_kg", (7.0, 8.5, 9.0))
    assert parse_axis("foot.radius_m=0.2:0.3:3").values == pytest.approx((0.2, 0.25, 0.3))
    assert parse_axis("foot.radius_m=0.2:0.3:1").values == (0.2,)
    assert parse_axis(" firmware.debounce_ms = 1,5 ") == Axis("firmware.debounce_ms", (1.0, 5.0))


@pytest.mark.parametrize("setting", ["body.mass_kg", "mass_kg=1", "body.mass_kg=", "=1",
                                     "body.mass_kg=1:2", "body.mass_kg=1:2:0", "body.mass_kg=a,b",
                                     "body.mass_kg=1:2:x", "body.mass_kg=nan", "body.mass_kg=1,inf"])
def test_a_malformed_setting_is_refused_with_the_syntax(setting):
    with pytest.raises(UserError) as err:
        parse_axis(setting)
    assert "START:STOP:COUNT" in err.value.fix


def test_several_axes_make_every_combination_and_a_name_twice_is_refused():
    points = grid([parse_axis("body.mass_kg=7,8"), parse_axis("firmware.debounce_ms=1,5,9")])
    assert len(points) == 6
    assert points[0] == {"body.mass_kg": 7.0, "firmware.debounce_ms": 1.0}
    assert points[-1] == {"body.mass_kg": 8.0, "firmware.debounce_ms": 9.0}
    with pytest.raises(UserError, match="twice"):
        grid([parse_axis("body.mass_kg=7"), parse_axis("body.mass_kg=8")])


def test_a_point_changes_only_its_values_in_a_copy_of_the_document():
    changed, firmware = apply_point(DOC, {"body.com_forward_m": 0.002,
                                          "sensors_model.foot_switch.close_force_n": 7.0,
                                          "sensors_model.encoder.counts_per_rev": 4000.0,
                                          "firmware.latch_pulse_ms": 90.0})
    assert changed["body"]["com_forward_m"] == 0.002
    assert changed["sensors_model"]["foot_switch"]["close_force_n"] == 7.0
    assert changed["sensors_model"]["encoder"]["counts_per_rev"] == 4000
    assert isinstance(changed["sensors_model"]["encoder"]["counts_per_rev"], int)
    assert firmware == {"latch_pulse_ms": 90}
    assert DOC["body"]["com_forward_m"] == read_toml(DEFAULT_PARAMS_PATH)["body"]["com_forward_m"]   # untouched
    assert changed["body"]["mass_kg"] == DOC["body"]["mass_kg"]


@pytest.mark.parametrize("point, words", [
    ({"nosuch.key": 1.0}, "no section [nosuch]"),
    ({"body.nosuch_m": 1.0}, "no number 'nosuch_m'"),
    ({"launch_push.stance": 1.0}, "no number 'stance'"),           # a string is not swept
    ({"sensors_model.encoder.counts_per_rev": 2000.5}, "is an integer"),
    ({"firmware.nosuch_ms": 1.0}, "no parameter 'nosuch_ms'"),
    ({"firmware.debounce_ms": 2.5}, "whole"),
])
def test_a_name_that_is_not_a_number_of_the_file_is_refused_by_name(point, words):
    with pytest.raises(UserError) as err:
        apply_point(DOC, point)
    assert words in err.value.cause and err.value.fix


def test_a_value_out_of_range_is_refused_before_any_walk_naming_the_key():
    with pytest.raises(UserError) as err:
        check_points(DOC, [{"body.com_forward_m": 0.0}, {"body.mass_kg": -1.0}], SOURCE)
    assert "[body] mass_kg must be in (0, 100]" in err.value.cause
    assert "body.mass_kg=-1" in err.value.cause
    with pytest.raises(UserError) as err:
        check_points(DOC, [{"firmware.debounce_ms": 100000.0}], SOURCE)
    assert "debounce_ms" in err.value.cause and "refuses" in err.value.cause
    with pytest.raises(UserError, match="open_force_n"):      # a loop-config rule, too
        check_points(DOC, [{"sensors_model.foot_switch.open_force_n": 9.0}], SOURCE)


@pytest.mark.slow
def test_moving_the_body_com_forward_makes_the_default_walker_faster():
    """The study's speed knob (SPEC "Sensitivity"), in two walks run by two workers: measured
    0.283 m/s at -1 mm and 0.373 m/s at +1 mm (docs/sweep.md; the published-CoM walker 0.294 and 0.372)."""
    result = run_sweep(DOC, SOURCE, [parse_axis("body.com_forward_m=-0.001,0.001")],
                       seconds=20.0, jobs=2)
    back, front = result.rows
    assert result.complete and result.points == 2
    assert not back["fell"] and not front["fell"]
    assert front["speed_m_s"] > back["speed_m_s"] + 0.05
    assert front["step_length_m"] > back["step_length_m"]
    assert set(FIGURES) <= set(back)


@pytest.mark.slow
def test_each_walk_books_its_gas_and_a_higher_supply_pressure_costs_more():
    """CO2 per muscle fill goes with the pressure swing (0.5 - 0.24 against 0.7 - 0.24 MPa);
    measured 157 and 259 mg per step (208 at the default 0.6 MPa, the calibrated figure)."""
    result = run_sweep(DOC, SOURCE, [parse_axis("pneumatics.stage2_mpa=0.5,0.7")], seconds=20.0, jobs=2)
    low, high = result.rows
    assert 120.0 < low["co2_per_step_mg"] < 200.0
    assert high["co2_per_step_mg"] > 1.4 * low["co2_per_step_mg"]
    assert high["canister_life_min"] < low["canister_life_min"]


@pytest.mark.slow
def test_a_point_that_cannot_walk_is_a_result_not_an_error():
    # a 5 cm step up in its way: the sweep records the fall like any other figure
    result = run_sweep(DOC, SOURCE, [parse_axis("firmware.latch_pulse_ms=60")], seconds=6.0,
                       jobs=1, floor=Floor.steps([0.15], [0.05]))
    (row,) = result.rows
    assert row["fell"] and row["fall_kind"]


@pytest.mark.slow
def test_the_command_writes_csv_json_and_plot(tmp_path, capsys):
    out = tmp_path / "sw"
    code = main(["sweep", "--set", "body.com_forward_m=0,0.001", "--seconds", "12", "--jobs", "1",
                 "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "reference" in text and "body.com_forward_m" in text
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["body.com_forward_m"] for r in rows] == ["0.0", "0.001"]
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["complete"] and doc["points"] == 2
    assert doc["axes"] == [{"name": "body.com_forward_m", "values": [0.0, 0.001]}]
    assert doc["settings"]["seconds"] == 12.0 and doc["settings"]["floor"] == "level"
    assert float(rows[1]["speed_m_s"]) == doc["rows"][1]["speed_m_s"]
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("argv, words", [
    (["--set", "body.mass_kg=1:2:300"], "--max-walks"),
    (["--set", "body.mass_kg=8", "--seconds", "0"], "--seconds"),
    (["--set", "body.mass_kg=8", "--jobs", "0"], "--jobs"),
    (["--set", "body.mass_kg=8", "--floor", "hills"], "not a floor"),
    (["--set", "body.mass_kg=8", "--params", "/nonexistent.toml"], "file not found"),
    (["--set", "body.mass_kg=-8"], "mass_kg must be in (0, 100], got -8"),
    (["--set", "body.mass_kg=8", "--out", "/proc/nowhere"], "cannot write"),   # before any walk
])
def test_bad_command_lines_get_one_clear_message(argv, words, tmp_path, capsys):
    code = main(["sweep", "--out", str(tmp_path / "x"), *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert words in err and "fix:" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_ctrl_c_keeps_the_walks_already_done(monkeypatch):
    import maxloop.sim.studies.sweep as sweep

    calls = {"n": 0}
    real = sweep.walk_point

    def walk_then_interrupt(spec):
        calls["n"] += 1
        if calls["n"] == 2:
            signal.raise_signal(signal.SIGINT)
        return real(spec)

    monkeypatch.setattr(sweep, "walk_point", walk_then_interrupt)
    result = run_sweep(DOC, SOURCE, [parse_axis("body.com_forward_m=0,0.001,0.002")],
                       seconds=3.0, jobs=1)
    assert not result.complete and result.points == 3
    assert [r["body.com_forward_m"] for r in result.rows] == [0.0]


def test_floor_axes_build_their_floor_3_m_ahead_and_refuse_nonsense():
    from maxloop.sim.studies.sweep import FLOOR_START_X_M, floor_of

    level = Floor.level()
    step = floor_of({"floor.step_m": -0.01}, level, seed=0)
    assert step.height_at(FLOOR_START_X_M - 0.01) == 0.0
    assert step.height_at(FLOOR_START_X_M + 0.01) == pytest.approx(-0.01)
    slope = floor_of({"floor.slope_rad": -0.01}, level, seed=0)
    assert slope.height_at(FLOOR_START_X_M + 1.0) == pytest.approx(-0.01, rel=1e-3)
    rough = floor_of({"floor.random_m": 0.002}, level, seed=4)
    assert rough == floor_of({"floor.random_m": 0.002}, level, seed=4)     # seeded
    assert max(abs(y) for y in rough.y_m) <= 0.002
    assert floor_of({"floor.random_m": 0.0}, level, seed=4) == level
    assert floor_of({"body.mass_kg": 8.0}, level, seed=0) is level
    for point, words in (({"floor.bumps": 1.0}, "no such floor"),
                         ({"floor.random_m": -0.001}, "within 0..0.05"),
                         ({"floor.slope_rad": 0.7}, "within -0.5..0.5")):
        with pytest.raises(UserError, match=re.escape(words)):
            apply_point(DOC, point)
    with pytest.raises(UserError, match="one floor at a time"):
        check_points(DOC, grid([parse_axis("floor.step_m=0.01"), parse_axis("floor.slope_rad=0")]), SOURCE)
    with pytest.raises(UserError, match="both given"):
        run_sweep(DOC, SOURCE, [parse_axis("floor.step_m=0.01")], seconds=1.0,
                  floor=Floor.slope(0.01))


def test_floor_seed_and_start_modify_the_swept_floor_and_nothing_else():
    from maxloop.sim.studies.sweep import FLOOR_START_X_M, floor_of

    level = Floor.level()
    by_noise_seed = floor_of({"floor.random_m": 0.002}, level, seed=4)
    by_floor_seed = floor_of({"floor.random_m": 0.002, "floor.seed": 4.0}, level, seed=0)
    assert by_floor_seed == by_noise_seed                   # floor.seed replaces --seed for the floor
    assert floor_of({"floor.random_m": 0.002, "floor.seed": 5.0}, level, seed=0) != by_floor_seed
    moved = floor_of({"floor.step_m": 0.002, "floor.start_m": 3.2}, level, seed=0)
    assert moved.height_at(3.19) == 0.0 and moved.height_at(3.21) == pytest.approx(0.002)
    assert floor_of({"floor.step_m": 0.002}, level, seed=0).height_at(FLOOR_START_X_M + 0.01) > 0
    for point, words in (({"floor.random_m": 0.001, "floor.seed": 1.5}, "whole number"),
                         ({"floor.step_m": 0.001, "floor.start_m": 0.2}, "within 1..50")):
        with pytest.raises(UserError, match=re.escape(words)):
            apply_point(DOC, point)
    with pytest.raises(UserError, match="none is swept"):
        check_points(DOC, grid([parse_axis("floor.seed=0:2:3")]), SOURCE)
    check_points(DOC, grid([parse_axis("floor.random_m=0.001"), parse_axis("floor.seed=0:2:3"),
                            parse_axis("floor.start_m=3,3.1")]), SOURCE)


@pytest.mark.slow
def test_a_floor_sweep_finds_the_step_the_default_walker_cannot_take():
    """Measured (docs/plant.md, "What does not reach its target"): a 2 mm step up is walked,
    a 5 mm step up trips the swing foot."""
    result = run_sweep(DOC, SOURCE, [parse_axis("floor.step_m=0.002,0.005")], seconds=16.0, jobs=2)
    small, large = result.rows
    assert not small["fell"] and small["steps"] >= 14
    assert large["fell"] and large["fall_kind"] == "foot_scuff"
    assert result.settings["floor"].startswith("swept: floor.step_m")
