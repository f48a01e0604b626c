"""tools/fit_muscles.py --search (docs/plant.md, "Item 2's search"): the Latin hypercube puts
one point in each of its strata of every figure, inside the box, and the end-state tolerances
are Table V's simulation column's (issue 23 item 2: -0.58 rad/s +- 15 %, 1.04 rad/s +- 10 %)."""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

from maxloop.sim.plant.params import load_params

ROOT = Path(__file__).resolve().parent.parent


def _tool():
    spec = importlib.util.spec_from_file_location("fit_muscles", ROOT / "tools" / "fit_muscles.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fit_muscles", mod)
    spec.loader.exec_module(sys.modules["fit_muscles"])
    return sys.modules["fit_muscles"]


def test_latin_hypercube_has_one_point_per_stratum_of_each_figure():
    tool = _tool()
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
    tool = _tool()
    p = load_params()
    assert tool.end_state_tolerance(p, "interleg_rate_rad_s") == pytest.approx(0.087)
    assert tool.end_state_tolerance(p, "body_rate_rad_s") == pytest.approx(0.104)


def test_misses_names_every_target_a_walk_misses():
    tool = _tool()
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
