"""The calibrated default (sim/config/max.toml) against the published figures (max_published.toml).

The default file is the calibrated Max with the knee as built: the muscle figures fitted together
with a +2.96 mm fore-aft body CoM (tools/fit_muscles.py --fit --with-com --clearance 0.005) and the
gas dead volume, the knee's friction and damping estimated; its gait is checked against the
issue's tolerances by tests/test_walk_level.py. Here: the calibrated figures are exactly those its
[calibrated] section names and the tool's KNEE_AS_BUILT_VARIANT; COM_VARIANT (the gait-only
calibration) written into the published file walks the reference gait over 40 s too, and
TABLE_V_VARIANT written into the default Table V's simulated end state."""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.spread import SOURCES
from maxloop.core.config import CONFIG_DIR
from maxloop.sim.plant.params import calibrated_figures, load_params

PUBLISHED_PATH = CONFIG_DIR / "max_published.toml"

ROOT = Path(__file__).resolve().parent.parent


def _fit_tool():
    spec = importlib.util.spec_from_file_location("fit_muscles", ROOT / "tools" / "fit_muscles.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fit_muscles", mod)
    spec.loader.exec_module(sys.modules["fit_muscles"])
    mod = sys.modules["fit_muscles"]
    return mod


@pytest.fixture(scope="module")
def variant_gait(tmp_path_factory):
    tool = _fit_tool()
    path = tmp_path_factory.mktemp("variant") / "max_com.toml"
    tool.write_variant(PUBLISHED_PATH, path, tool.COM_VARIANT)
    p = load_params(path)
    assert p.body.com_forward_m == tool.COM_VARIANT["com_forward_m"]
    # the limit cycle, as the fit walked it: without the robot's spread (sim/loop/spread.py)
    run = Cosim(p, load_loop_config(path).without_spread(SOURCES)).run(max_time_s=40.0)
    return p, run.gait


def test_variant_keeps_walking(variant_gait):
    _, gait = variant_gait
    assert not gait.fell and len(gait.steps) >= 45 and not gait.scuffs


def _assert_reference_gait(s: dict, p) -> None:
    """Every gait figure of the summary `s` within the issue's tolerance of the reference."""
    ref, end = p.gait, p.end_state_sim
    assert s["step_length_m"] == pytest.approx(ref.step_length_m, abs=0.035)
    assert s["step_frequency_hz"] == pytest.approx(ref.step_frequency_hz, abs=0.12)
    assert s["speed_m_s"] == pytest.approx(ref.speed_m_s, abs=0.05)
    assert s["interleg_at_heelstrike_rad"] == pytest.approx(ref.interleg_at_heelstrike_rad, abs=0.05)
    assert s["end_state"]["body_rate_rad_s"] == pytest.approx(end.body_rate_rad_s, abs=0.25)
    assert s["knee_extension_s"] == pytest.approx(ref.knee_extended_after_swing_start_s, abs=0.15)
    assert s["body_pitch_max_rad"] <= 0.2


def test_variant_matches_the_reference_gait(variant_gait):
    p, gait = variant_gait
    s = gait.summary()
    _assert_reference_gait(s, p)
    assert s["min_clearance_m"] >= 0.002
    assert s["bisection_error_max_rad"] < 0.01


def test_written_variant_differs_only_in_the_six_figures(tmp_path):
    tool = _fit_tool()
    path = tmp_path / "v.toml"
    tool.write_variant(PUBLISHED_PATH, path, tool.COM_VARIANT)
    a, b = load_params(PUBLISHED_PATH), load_params(path)
    assert a.replace(body=b.body, muscle_fit=b.muscle_fit, source=b.source) == b


def test_the_default_clears_the_studys_5_mm_within_the_gait_tolerances():
    """docs/plant.md "The foot": the refit aimed at 5 mm (CLEARANCE_VARIANT, the default's
    figures: the last test) keeps every gait figure in tolerance. 30 s from the push launch
    without the robot's spread, the limit cycle as the fit walked it: least clearance 4.7..4.8
    mm over its steady steps (the gait-only calibration: 2.8 mm; with the spread's +-0.5 mm
    floor 3.0..3.5 mm)."""
    p = load_params()
    gait = Cosim(p, load_loop_config().without_spread(SOURCES)).run(max_time_s=30.0).gait
    s = gait.summary()
    assert not gait.fell and not gait.scuffs
    _assert_reference_gait(s, p)
    assert s["min_clearance_m"] >= 0.0047


def test_written_variant_of_the_default_changes_the_tables_not_their_mentions(tmp_path):
    """The calibrated default names [muscle_fit] in comments before the table, and [muscles]
    has a fill_time_constant_s of its own: only [muscle_fit] and [body] may change."""
    tool = _fit_tool()
    path = tmp_path / "sub" / "v.toml"
    figures = {k: v * 1.01 for k, v in tool.COM_VARIANT.items()}
    tool.write_variant(CONFIG_DIR / "max.toml", path, figures)
    a, b = load_params(CONFIG_DIR / "max.toml"), load_params(path)
    assert a.replace(body=b.body, muscle_fit=b.muscle_fit, source=b.source) == b
    assert b.muscle_fit.fill_time_constant_s == figures["fill_time_constant_s"]
    assert b.body.com_forward_m == figures["com_forward_m"]


def test_the_default_is_the_published_file_with_its_calibrated_figures():
    """Every number in which the default differs from the published file is named in its
    [calibrated] section, and every named one differs; the knee-as-built variant's six among them."""
    default, published = load_params(), load_params(PUBLISHED_PATH)
    named = calibrated_figures(default)
    assert calibrated_figures(published) == {}
    differ = {f"{section}.{key}" for section, table in default.raw.items() if isinstance(table, dict)
              for key, value in table.items()
              if isinstance(value, (int, float)) and published.raw[section][key] != value}
    assert differ == set(named)
    tool = _fit_tool()
    for name, value in tool.KNEE_AS_BUILT_VARIANT.items():
        section = "body" if name == "com_forward_m" else "muscle_fit"
        assert named[f"{section}.{name}"][0] == value


# tools/fit_muscles.py --search (docs/plant.md, "Item 2's search"): the Latin hypercube puts one
# point in each of its strata of every figure, inside the box; the end-state tolerances are
# Table V's simulation column's (issue 23 item 2: -0.58 rad/s +- 15 %, 1.04 rad/s +- 10 %).
def test_latin_hypercube_has_one_point_per_stratum_of_each_figure():
    tool = _fit_tool()
    n = 50
    points = tool.latin_hypercube(tool.SEARCH_BOX, n, seed=3)
    assert len(points) == n
    for name, (lo, hi) in tool.SEARCH_BOX.items():
        values = [pt[name] for pt in points]
        assert all(lo <= v <= hi for v in values)
        if name == "com_forward_m":
            u = [(v - lo) / (hi - lo) for v in values]
        else:
            u = [(math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)) for v in values]
        assert sorted(min(int(x * n), n - 1) for x in u) == list(range(n))


def test_end_state_tolerances_are_table_v_simulation_columns():
    tool = _fit_tool()
    p = load_params()
    assert tool.end_state_tolerance(p, "interleg_rate_rad_s") == pytest.approx(0.087)
    assert tool.end_state_tolerance(p, "body_rate_rad_s") == pytest.approx(0.104)


def test_misses_names_every_target_a_walk_misses():
    tool = _fit_tool()
    p = load_params()
    g = {"fell": False, "steps": 30, "step_length_m": 0.35, "step_frequency_hz": 1.2,
         "speed_m_s": 0.42, "interleg_at_heelstrike_rad": 0.55, "knee_extension_s": 0.5,
         "pitch_max_rad": 0.1, "interleg_rate_rad_s": -0.58, "body_rate_rad_s": 1.04,
         "min_clearance_m": 0.004}
    assert tool.misses(p, g) == []
    off = dict(g, interleg_rate_rad_s=-0.58 - 0.09, body_rate_rad_s=1.04 + 0.11,
               min_clearance_m=0.0029, step_frequency_hz=1.33)
    assert set(tool.misses(p, off)) == {"interleg_rate_rad_s", "body_rate_rad_s",
                                         "min_clearance_m", "step_frequency_hz"}
    assert tool.misses(p, {"fell": True, "steps": 3}) == ["fell"]


def test_the_basin_walks_the_candidates_figures():
    """--basin's walks (the interleg-rate window of sim/studies/rate_window.py) take the
    candidate's figures: its document has them where the file had its own, and nothing else moves."""
    from maxloop.sim.plant.params import params_from_mapping

    tool = _fit_tool()
    x = {"preload_m": 0.0123, "com_forward_m": 0.0031}
    path = str(CONFIG_DIR / "max.toml")
    a, b = load_params(path), params_from_mapping(tool.doc_with_figures(path, x), path)
    assert (b.muscle_fit.preload_m, b.body.com_forward_m) == (0.0123, 0.0031)
    assert a.replace(body=b.body, muscle_fit=b.muscle_fit) == b.replace(source=a.source)


def test_a_bad_search_box_is_one_error_naming_the_figures():
    from maxloop.core.errors import UserError

    tool = _fit_tool()
    assert tool.search_box(["preload_m=0.005:0.02"])["preload_m"] == (0.005, 0.02)
    for item in ("preload=0.005:0.02", "preload_m=0.02:0.005", "preload_m=0:0.02", "preload_m=a:b"):
        with pytest.raises(UserError) as err:
            tool.search_box([item])
        assert item in err.value.cause and "preload_m" in err.value.fix


def test_the_table_v_variant_walks_table_ivs_gait_to_table_vs_simulated_end_state(tmp_path):
    """tools/fit_muscles.py --write-table-v-variant: the default (the knee as built) with
    TABLE_V_VARIANT's figures walks Table IV's gait and ends its steps in Table V's simulated
    end state, interleg rate -0.58 +- 15 % and body rate 1.04 +- 10 % (issue 23 item 2; measured
    over 200 s: -0.610 / 1.040 rad/s at 1.311 Hz), as the deterministic walker; the default
    does not (-0.979 / 1.158)."""
    path = tmp_path / "table_v.toml"
    import subprocess

    subprocess.run([sys.executable, str(ROOT / "tools" / "fit_muscles.py"), "--write-table-v-variant", str(path)],
                   check=True, capture_output=True)
    p = load_params(path)
    assert p.knee == load_params().knee                     # the knee as built
    assert calibrated_figures(p)["muscle_fit.preload_m"][1].startswith("tools/fit_muscles.py TABLE_V_VARIANT")
    gait = Cosim(p, load_loop_config(path).without_spread(SOURCES)).run(max_time_s=40.0).gait
    s = gait.summary()
    assert not gait.fell and not gait.scuffs
    _assert_reference_gait(s, p)
    end = p.end_state_sim
    assert s["end_state"]["interleg_rate_rad_s"] == pytest.approx(end.interleg_rate_rad_s, rel=0.15)
    assert s["end_state"]["body_rate_rad_s"] == pytest.approx(end.body_rate_rad_s, rel=0.10)
