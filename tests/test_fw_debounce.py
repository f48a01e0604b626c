"""Switch debouncing: bounce shorter than debounce_ms is rejected, real contacts accepted
with a latency of exactly debounce_ms - 1 control ticks."""
from __future__ import annotations

import numpy as np
import pytest

from fw_support import control_ticks, launch, step_swing
from maxloop.firmware.firmware import VALVE_BACK, State


@pytest.fixture
def fw(fw):
    """Strikes 50 ms apart are allowed here (min_stance_ms at its low end): debouncing is
    under test; every strike comes after the hip swing a step needs (test_fw_strikes.py)."""
    fw.set_params(min_stance_ms=50)
    return fw


def _apply_levels(fw, foot: str, levels) -> list[int]:
    """One raw switch level per control tick; the states after each tick."""
    states = []
    for level in levels:
        fw.set_inputs(**{foot: bool(level)})
        fw.run(10)
        states.append(int(fw.state))
    return states


@pytest.mark.parametrize("debounce_ms", [1, 5, 20, 50])
def test_a_pulse_shorter_than_debounce_is_rejected(fw, debounce_ms):
    fw.set_params(debounce_ms=debounce_ms)
    launch(fw, "inner")
    step_swing(fw, "outer")
    if debounce_ms > 1:
        states = _apply_levels(fw, "outer", [1] * (debounce_ms - 1) + [0] * 60)
        assert set(states) == {State.INNER_STANCE} and fw.step_count == 0
    states = _apply_levels(fw, "outer", [1] * debounce_ms)
    assert states[-1] == State.OUTER_STANCE and fw.step_count == 1
    assert states[:-1] == [State.INNER_STANCE] * (debounce_ms - 1)


def test_chatter_on_closing_gives_one_strike_after_settling(fw):
    rng = np.random.default_rng(7)
    launch(fw, "inner")
    step_swing(fw, "outer", 100)
    # 4-tick bursts never stable for 5 ticks, then closed for good
    bounce = [int(b) for b in rng.integers(0, 2, 30)]
    for k in range(4, len(bounce), 5):
        bounce[k] = 0  # break any run of five ones
    states = _apply_levels(fw, "outer", bounce + [1] * 10)
    first = states.index(State.OUTER_STANCE)
    assert first == len(bounce) + 4      # accepted on the 5th settled tick
    assert fw.step_count == 1 and fw.valves & VALVE_BACK


def test_chatter_at_toe_off_is_not_taken_for_a_heel_strike(fw):
    """The lifting foot is the one whose strike comes next: its opening chatter must not
    count as that strike."""
    launch(fw, "inner")
    step_swing(fw, "outer", 100)
    _apply_levels(fw, "outer", [1] * 10)           # outer heel strike
    fw.set_inputs(inner=False)
    step_swing(fw, "inner", 200)                   # inner leg swings
    _apply_levels(fw, "inner", [1] * 10)           # inner heel strike
    assert fw.step_count == 2 and fw.state == State.INNER_STANCE
    # outer toe-off: the switch opens with blips of up to 4 ticks
    levels = [0, 1, 0, 1, 1, 0, 0, 1, 1, 1, 1, 0, 1, 0] + [0] * 50
    states = _apply_levels(fw, "outer", levels)
    assert set(states) == {State.INNER_STANCE} and fw.step_count == 2


def test_debounced_and_raw_levels_are_both_visible(fw):
    fw.set_inputs(outer=True)
    fw.run(10 * 2)
    o = fw.outputs()
    assert o.inputs == 0x10          # raw OUTER only, not yet debounced
    fw.run(10 * 3)
    assert fw.outputs().inputs == 0x11


def test_start_button_is_debounced_too(fw):
    fw.set_inputs(inner=True)
    control_ticks(fw, 10)
    states = _apply_levels(fw, "start", [1, 1, 1, 1, 0] * 10)
    assert set(states) == {State.IDLE}
    states = _apply_levels(fw, "start", [1] * 5)
    assert states[-1] == State.INNER_STANCE
