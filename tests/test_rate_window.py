"""The interleg-rate window (sim/studies/rate_window.py, issue 23 item 2): the study's claim that
the muscles take the swing leg to its end position whatever its rate, measured on the section."""
from __future__ import annotations

import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.sim.studies.basin import fixed_point
from maxloop.sim.studies.endstate import EndState
from maxloop.sim.studies.rate_window import HOLDS, ISSUE_RATES_RAD_S, rate_window, start_at_rate

FIXED = EndState(0.55, 1.08, 0.66)


@pytest.mark.parametrize("hold", HOLDS)
def test_a_start_changes_the_interleg_rate_and_keeps_what_it_holds(hold):
    s = start_at_rate(FIXED, -1.5, hold)
    assert s.interleg_rate_rad_s == pytest.approx(-1.5, abs=1e-12)
    assert s.interleg_rad == FIXED.interleg_rad
    kept = {"body": ("body_rate_rad_s",), "stance": ("stance_rate_rad_s",), "swing": ("swing_rate_rad_s",)}[hold]
    for name in kept:
        assert getattr(s, name) == pytest.approx(getattr(FIXED, name), abs=1e-12)


def test_an_unknown_hold_is_one_clear_error():
    with pytest.raises(UserError, match="no such state"):
        start_at_rate(FIXED, -1.0, "hip")


@pytest.fixture(scope="module")
def default_fixed():
    doc = read_toml(DEFAULT_PARAMS_PATH)
    return doc, fixed_point(doc, str(DEFAULT_PARAMS_PATH))


@pytest.mark.slow
def test_the_swing_legs_rate_alone_is_forgotten_over_the_issues_range(default_fixed):
    """With the stance leg's rate held, only the swing leg's rate changes (by up to 2 rad/s):
    the muscles take it to its end position and the walker comes back to its cycle from every
    start of -2.0..-0.25 rad/s (measured: 8 of the 9 starts, the ideal knee's -2.0 and the
    knee as built's 0 scuff)."""
    doc, fixed = default_fixed
    rows = rate_window(doc, str(DEFAULT_PARAMS_PATH), fixed, "stance")
    assert [r["interleg_rate_rad_s"] for r in rows] == list(ISSUE_RATES_RAD_S)
    assert sum(r["outcome"] == "walks" for r in rows) >= 8
    assert all(r["outcome"] == "walks" for r in rows if -1.75 <= r["interleg_rate_rad_s"] <= -0.25)


@pytest.mark.slow
def test_with_the_body_rate_held_a_slow_stance_leg_falls_backward(default_fixed):
    """Holding the body rate (the study's coordinates), the interleg rate moves the stance leg's
    rate by half of it: at -2.0 rad/s the stance leg is almost still 10 ms before the strike
    and the walker cannot vault over the new stance foot. The window is the walker's energy,
    not the muscles' (docs/plant.md, "Item 2"): measured 2 to 3 of the 9 starts walk."""
    doc, fixed = default_fixed
    rows = rate_window(doc, str(DEFAULT_PARAMS_PATH), fixed, "body", rates_rad_s=(-2.0, fixed.interleg_rate_rad_s))
    assert rows[0]["stance_rate_rad_s"] < 0.15
    assert rows[0]["outcome"] == "falls_backward"
    assert rows[1]["outcome"] == "walks"                  # the fixed point itself
