"""The gait state machine does exactly the valve actions of SPEC "Control", launches, and
reaches the safe state on a fall or a stuck switch."""
from __future__ import annotations

import pytest

from fw_support import control_ticks, launch, run_until, step_swing
from maxloop.firmware.firmware import (
    VALVE_BACK,
    VALVE_FRONT,
    VALVE_LATCH_INNER,
    VALVE_LATCH_OUTER,
    Fault,
    State,
)

DEBOUNCE = 5  # default debounce_ms
PULSE = 60    # default latch_pulse_ms


MIN_STANCE = 50  # these tests' min_stance_ms (the range's low end); plausibility: test_fw_strikes.py


@pytest.fixture
def fw(fw):
    """Strikes here come as soon as 50 ms after the last one (the default min_stance_ms is
    300): the valve actions, not the plausibility rules, are under test."""
    fw.set_params(min_stance_ms=MIN_STANCE)
    return fw


def strike(fw, foot: str, lift_other: bool = True, hold_ticks: int = 200, swing: bool = True):
    """Swing the hip the step's way over MIN_STANCE ticks (the other foot opened first if
    lift_other), then close `foot`'s switch and trace from there."""
    if lift_other:
        fw.set_inputs(**{("inner" if foot == "outer" else "outer"): False})
    if swing:
        step_swing(fw, foot, MIN_STANCE)
    fw.set_inputs(**{foot: True})
    return control_ticks(fw, hold_ticks)


def test_launch_from_inner_stance_pulls_the_outer_legs_forward(fw):
    fw.set_inputs(inner=True, start=True)
    trace = control_ticks(fw, DEBOUNCE + 1)
    # START and INNER are accepted on the debounce_ms-th tick: the inner heel-strike action.
    assert [v for v, _, _ in trace[: DEBOUNCE - 1]] == [0] * (DEBOUNCE - 1)
    assert trace[DEBOUNCE - 1] == (VALVE_FRONT | VALVE_LATCH_OUTER, State.INNER_STANCE, 0)
    assert fw.step_count == 0  # the launch is not a step


def test_outer_heel_strike_switches_muscles_and_pulses_the_inner_latch(fw):
    launch(fw, "inner")
    trace = strike(fw, "outer", hold_ticks=PULSE + 20)
    accepted = DEBOUNCE - 1
    assert all(v & VALVE_FRONT and not v & VALVE_BACK for v, _, _ in trace[:accepted])
    on = [k for k, (v, _, _) in enumerate(trace) if v & VALVE_LATCH_INNER]
    assert on == list(range(accepted, accepted + PULSE))  # exactly latch_pulse_ms ticks
    assert all(v & VALVE_BACK and not v & VALVE_FRONT for v, _, _ in trace[accepted:])
    assert trace[-1][1] == State.OUTER_STANCE and fw.step_count == 1


def test_inner_heel_strike_is_the_mirror_image(fw):
    launch(fw, "outer")
    assert fw.valves == VALVE_BACK | VALVE_LATCH_INNER
    control_ticks(fw, PULSE)
    trace = strike(fw, "inner", hold_ticks=PULSE + 20)
    accepted = DEBOUNCE - 1
    on = [k for k, (v, _, _) in enumerate(trace) if v & VALVE_LATCH_OUTER]
    assert on == list(range(accepted, accepted + PULSE))
    assert all(v & VALVE_FRONT and not v & VALVE_BACK for v, _, _ in trace[accepted:])
    assert fw.state == State.INNER_STANCE and fw.step_count == 1


def test_a_walk_gives_two_valve_actions_per_step_in_order(fw):
    """20 steps of alternating heel strikes: the sequence of valve changes is exactly
    (BACK on + FRONT off + LATCH_INNER pulse) then (FRONT on + BACK off + LATCH_OUTER pulse)."""
    launch(fw, "inner")
    control_ticks(fw, PULSE)
    events = []
    previous = fw.valves
    for k in range(20):
        foot = "outer" if k % 2 == 0 else "inner"
        for v, _, _ in strike(fw, foot, hold_ticks=400):
            if v != previous:
                events.append((previous, v))
                previous = v
    one_step = [
        (VALVE_FRONT, VALVE_BACK | VALVE_LATCH_INNER),   # outer strike
        (VALVE_BACK | VALVE_LATCH_INNER, VALVE_BACK),    # its latch pulse ends
        (VALVE_BACK, VALVE_FRONT | VALVE_LATCH_OUTER),   # inner strike
        (VALVE_FRONT | VALVE_LATCH_OUTER, VALVE_FRONT),  # its latch pulse ends
    ]
    assert events == one_step * 10
    o = fw.outputs()
    assert o.step_count == 20 and o.fault == Fault.NONE
    # switch-on counters: FRONT 1 (launch) + 10, BACK 10, each latch 10 (+1 launch pulse)
    assert o.valve_switch_ons == (11, 10, 11, 10)


@pytest.mark.parametrize("pulse_ms", [5, 37, 400])
def test_latch_pulse_length_follows_the_parameter(fw, pulse_ms):
    fw.set_params(latch_pulse_ms=pulse_ms)
    fw.set_inputs(inner=True, start=True)
    trace = control_ticks(fw, DEBOUNCE + pulse_ms + 10)
    on = [k for k, (v, _, _) in enumerate(trace) if v & VALVE_LATCH_OUTER]
    assert len(on) == pulse_ms and on == list(range(on[0], on[0] + pulse_ms))


def test_a_repeated_strike_of_the_stance_foot_is_ignored(fw):
    launch(fw, "inner")
    control_ticks(fw, PULSE)
    fw.set_inputs(inner=False)
    control_ticks(fw, 20)
    trace = strike(fw, "inner", lift_other=False, hold_ticks=50)  # inner again: rocking foot
    assert all(v == VALVE_FRONT and s == State.INNER_STANCE for v, s, _ in trace)
    assert fw.step_count == 0


@pytest.mark.parametrize(
    "outer,inner,stance,valves",
    [
        (True, False, State.OUTER_STANCE, VALVE_BACK | VALVE_LATCH_INNER),
        (False, True, State.INNER_STANCE, VALVE_FRONT | VALVE_LATCH_OUTER),
        (True, True, State.INNER_STANCE, VALVE_FRONT | VALVE_LATCH_OUTER),   # standing
        (False, False, State.INNER_STANCE, VALVE_FRONT | VALVE_LATCH_OUTER),  # held up
    ],
)
def test_launch_picks_the_foot_on_the_ground_as_stance(fw, outer, inner, stance, valves):
    fw.set_inputs(outer=outer, inner=inner, start=True)
    control_ticks(fw, DEBOUNCE)
    assert (fw.state, fw.valves) == (stance, valves)


def test_launch_delay_keeps_valves_safe_then_acts(fw):
    fw.set_params(launch_delay_ms=250)
    fw.set_inputs(inner=True, start=True)
    trace = control_ticks(fw, DEBOUNCE + 260)
    first = next(k for k, (v, _, _) in enumerate(trace) if v)
    assert first == DEBOUNCE - 1 + 250
    assert all(s == State.LAUNCH for _, s, _ in trace[DEBOUNCE - 1 : first])


def test_start_while_walking_stops_safely(fw):
    launch(fw, "inner")
    control_ticks(fw, 100)
    fw.set_inputs(start=True)
    trace = control_ticks(fw, DEBOUNCE)
    assert trace[-1] == (0, State.IDLE, Fault.NONE)
    assert all(s == State.INNER_STANCE for _, s, _ in trace[:-1])


def test_no_heel_strike_within_the_timeout_is_a_fall_fault(fw):
    launch(fw, "inner")
    trace = control_ticks(fw, 2100)
    faulted = [k for k, (_, s, _) in enumerate(trace) if s == State.FAULT]
    # timer restarted by the launch action; fault on the step_timeout_ms-th tick after it
    assert faulted[0] == 2000 - 1
    assert trace[faulted[0]] == (0, State.FAULT, Fault.NO_HEEL_STRIKE)
    assert all(t == (0, State.FAULT, Fault.NO_HEEL_STRIKE) for t in trace[faulted[0]:])


def test_one_step_just_inside_the_timeout_is_no_fault(fw):
    fw.set_params(step_timeout_ms=1000)
    launch(fw, "inner")
    fw.set_inputs(outer=False)
    step_swing(fw, "outer", MIN_STANCE)
    control_ticks(fw, 1000 - DEBOUNCE - 1 - MIN_STANCE)     # strike accepted on tick 999 after launch
    strike(fw, "outer", lift_other=False, hold_ticks=DEBOUNCE, swing=False)
    assert fw.state == State.OUTER_STANCE and fw.fault == Fault.NONE
    fw.set_inputs(inner=False)
    # the strike restarted the timer: the next fault is a full timeout after it
    assert run_until(fw, lambda f: f.state == State.FAULT, 1100) == 1000


def test_both_switches_stuck_closed_is_a_fault(fw):
    launch(fw, "inner")
    step_swing(fw, "outer", PULSE)
    fw.set_inputs(outer=True)  # outer strike, but the inner switch never opens
    trace = control_ticks(fw, 450)
    faulted = next(k for k, (_, s, _) in enumerate(trace) if s == State.FAULT)
    # both debounced-closed from tick DEBOUNCE-1 on; fault on the 400th such tick
    assert faulted == DEBOUNCE - 1 + 400 - 1
    assert trace[faulted] == (0, State.FAULT, Fault.SWITCHES_STUCK)


@pytest.mark.parametrize("both_closed_ticks,faults", [(399, False), (400, True)])
def test_double_support_limit_is_exact(fw, both_closed_ticks, faults):
    launch(fw, "inner")
    step_swing(fw, "outer", PULSE)
    # Raw both-closed for n ticks: debounced both-closed also lasts n ticks, shifted by the
    # debounce delay of the outer closing and of the inner opening.
    fw.set_inputs(outer=True)
    control_ticks(fw, both_closed_ticks)
    fw.set_inputs(inner=False)
    trace = control_ticks(fw, 100)
    assert (fw.state == State.FAULT) == faults
    if not faults:
        assert all(s == State.OUTER_STANCE and f == Fault.NONE for _, s, f in trace)
    else:
        assert fw.fault == Fault.SWITCHES_STUCK


def test_standing_in_idle_is_no_fault(fw):
    fw.set_inputs(outer=True, inner=True)
    trace = control_ticks(fw, 5000)
    assert set(trace) == {(0, State.IDLE, Fault.NONE)}


def test_a_fault_cuts_a_running_latch_pulse(fw):
    fw.set_params(latch_pulse_ms=400, step_timeout_ms=300)
    launch(fw, "inner")
    trace = control_ticks(fw, 310)
    assert trace[298][0] & VALVE_LATCH_OUTER       # pulse still running
    assert trace[299] == (0, State.FAULT, Fault.NO_HEEL_STRIKE)  # all four off at once


def test_start_clears_a_fault_and_a_second_start_relaunches(fw):
    fw.set_params(step_timeout_ms=300)
    launch(fw, "inner")
    run_until(fw, lambda f: f.state == State.FAULT, 400)
    fw.set_inputs(start=True)
    control_ticks(fw, DEBOUNCE)
    assert (fw.state, fw.fault, fw.valves) == (State.IDLE, Fault.NONE, 0)
    fw.set_inputs(start=False)
    control_ticks(fw, DEBOUNCE)
    fw.set_inputs(start=True)
    control_ticks(fw, DEBOUNCE)
    assert fw.state == State.INNER_STANCE
