"""Which foot-switch edges are steps (docs/firmware.md "Strikes"): implausible strikes are
rejected, chatter is a fault, every latch pulse is bounded and never restarted, scuffs do
not restart the step timer, the launch stance's first strike is a step on its own, and a
closed-loop fall is counted as the gait analysis counts it and detected.

The checks apply to a stance timed from a strike: the tests of a check walk one step first
(fw_support.launch_walking), since the first strike after the launch is not checked."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fw_support import control_ticks, launch, launch_walking, step_swing, swing_hip

from maxloop.firmware.firmware import (
    VALVE_BACK,
    VALVE_FRONT,
    VALVE_LATCH_INNER,
    VALVE_LATCH_OUTER,
    Fault,
    State,
)

DEBOUNCE = 5
PULSE = 60
MIN_STANCE = 300
HIP = 80
LATCHES = VALVE_LATCH_OUTER | VALVE_LATCH_INNER


def close(fw, foot: str, ticks: int) -> list[tuple[int, int, int]]:
    fw.set_inputs(**{foot: True})
    return control_ticks(fw, ticks)


@pytest.mark.parametrize("start", ["launch", "walking"])
def test_the_100_hz_alternating_pattern_is_chatter_not_100_steps(fw, start):
    """The issue's case, default parameters: OUTER and INNER alternating every 5 ms for
    500 ms right after a launch (or after a first step). Before: LATCH_OUTER on for the whole
    500 ms, 100 steps, no fault, one switch-on. Now: one step at most (right after the
    launch the first OUTER edge is the launch stance's strike, taken unchecked), CHATTER
    within 25 ms, every latch pulse on once and shorter than its 60 ms."""
    (launch if start == "launch" else launch_walking)(fw, "inner")
    before = fw.outputs().valve_switch_ons
    trace = []
    for k in range(50):
        fw.set_inputs(outer=k % 2 == 0, inner=k % 2 == 1)
        trace += control_ticks(fw, 5)
    o = fw.outputs()
    assert o.step_count == 1
    assert o.fault == Fault.CHATTER and o.state == State.FAULT and o.valves == 0
    for bit in (VALVE_LATCH_OUTER, VALVE_LATCH_INNER):   # each on for one stretch at most
        on = [k for k, (v, _, _) in enumerate(trace) if v & bit]
        assert len(on) < PULSE and on == list(range(on[0], on[0] + len(on)) if on else [])
    assert any(v & VALVE_LATCH_OUTER for v, _, _ in trace)          # the running pulse, cut
    if start == "launch":      # the launch's FRONT + LATCH_OUTER, the first step's BACK + LATCH_INNER
        assert before == (1, 0, 1, 0) and o.valve_switch_ons == (1, 1, 1, 1)
    else:                      # nothing switched on after the first step
        assert o.valve_switch_ons == before == (1, 1, 1, 1)
    faulted = next(k for k, (_, s, _) in enumerate(trace) if s == State.FAULT)
    assert faulted < 25
    assert all(t == (0, State.FAULT, Fault.CHATTER) for t in trace[faulted:])


@pytest.mark.parametrize("chatter_edges", [2, 4, 50])
def test_chatter_fault_comes_on_exactly_the_chatter_edges_th_too_soon_edge(fw, chatter_edges):
    fw.set_params(chatter_edges=chatter_edges, min_stance_ms=2000)   # room for 50 edges
    launch_walking(fw, "inner")
    control_ticks(fw, DEBOUNCE)              # the lifted OUTER foot's opening debounced
    edges = 0
    while fw.state != State.FAULT:
        fw.set_inputs(outer=True)
        control_ticks(fw, DEBOUNCE)          # one debounced rising edge of OUTER
        edges += 1
        assert fw.step_count == 1
        if fw.state != State.FAULT:
            fw.set_inputs(outer=False)
            control_ticks(fw, DEBOUNCE)
        assert edges <= chatter_edges
    assert edges == chatter_edges and fw.fault == Fault.CHATTER
    assert fw.tick_ms < 2000                 # all inside the stance's min_stance_ms


@pytest.mark.parametrize("stance,accepted", [(MIN_STANCE - 1, False), (MIN_STANCE, True)])
def test_a_strike_needs_min_stance_ms_since_the_last_one(fw, stance, accepted):
    """Stance time = control ticks since the last accepted strike, the strike's tick included.
    A strike accepted at tick t + debounce_ms - 1 of a closing first sampled at tick t."""
    launch_walking(fw, "inner")               # the first strike on this tick: stance time 0
    step_swing(fw, "outer", 100)
    control_ticks(fw, stance - 100 - DEBOUNCE)
    trace = close(fw, "outer", DEBOUNCE)
    assert (trace[-1][1] == State.OUTER_STANCE) == accepted
    assert fw.step_count == 1 + int(accepted)
    if not accepted:                          # a too-soon edge: no valve change at all
        assert all(v & VALVE_FRONT and not v & VALVE_BACK for v, _, _ in trace)


@pytest.mark.parametrize("swing,accepted", [(HIP - 1, False), (HIP, True), (400, True),
                                            (-400, False), (0, False)])
def test_an_outer_strike_needs_the_hip_to_swing_up(fw, swing, accepted):
    launch_walking(fw, "inner")
    swing_hip(fw, swing, MIN_STANCE)
    close(fw, "outer", DEBOUNCE)
    assert (fw.state == State.OUTER_STANCE) == accepted and fw.step_count == 1 + int(accepted)


@pytest.mark.parametrize("swing,accepted", [(-HIP + 1, False), (-HIP, True), (HIP, False)])
def test_an_inner_strike_needs_the_hip_to_swing_down(fw, swing, accepted):
    launch_walking(fw, "outer")
    swing_hip(fw, swing, MIN_STANCE)
    close(fw, "inner", DEBOUNCE)
    assert (fw.state == State.INNER_STANCE) == accepted and fw.step_count == 1 + int(accepted)


def test_the_hip_swing_is_measured_from_the_last_accepted_strike(fw):
    """A hip at +30000 counts (wrapping near the 16-bit limit) and a scuff in between: the
    reference is the last accepted strike, not the scuff."""
    swing_hip(fw, 30_000, 3000)
    launch_walking(fw, "inner")
    swing_hip(fw, 50, MIN_STANCE)
    close(fw, "outer", 20)                   # scuff: only 50 counts
    assert fw.state == State.INNER_STANCE and fw.step_count == 1
    fw.set_inputs(outer=False)
    swing_hip(fw, 3000, 400)                 # past +32767: the count wraps
    close(fw, "outer", DEBOUNCE)
    assert fw.state == State.OUTER_STANCE and fw.step_count == 2
    assert fw.encoder_counts[0] < 0          # it did wrap


def test_no_hip_check_when_strike_hip_counts_is_0(fw):
    fw.set_params(strike_hip_counts=0)
    launch_walking(fw, "inner")
    swing_hip(fw, -500, MIN_STANCE)          # even the wrong way
    close(fw, "outer", DEBOUNCE)
    assert fw.state == State.OUTER_STANCE and fw.step_count == 2


@pytest.mark.parametrize("launch_on", ["inner", "outer"])
def test_the_first_strike_after_the_launch_is_a_step_unchecked(fw, launch_on):
    """A robot launched mid-stride (the basin and survival studies start ~10 ms before a
    heel strike): the launch is no strike, so the launch stance has no stance time or hip
    swing to check, and the swing foot's first edge, 5 ms after the launch and with the hip
    still, is a step. The next strike is checked again: too soon it is a bounce, without the
    hip's swing a scuff."""
    swing_foot = "outer" if launch_on == "inner" else "inner"
    launch(fw, launch_on)
    close(fw, swing_foot, DEBOUNCE)
    assert fw.step_count == 1 and fw.fault == Fault.NONE
    assert fw.state == (State.OUTER_STANCE if swing_foot == "outer" else State.INNER_STANCE)
    fw.set_inputs(**{launch_on: False})
    control_ticks(fw, 20)
    close(fw, launch_on, DEBOUNCE)           # 25 ms into a timed stance: not a step
    assert fw.step_count == 1 and fw.state != State.FAULT
    fw.set_inputs(**{launch_on: False})
    control_ticks(fw, MIN_STANCE)
    close(fw, launch_on, DEBOUNCE)           # long enough, but the hip never swung: a scuff
    assert fw.step_count == 1
    fw.set_inputs(**{launch_on: False})
    step_swing(fw, launch_on, 50)
    close(fw, launch_on, DEBOUNCE)           # a real step
    assert fw.step_count == 2 and fw.fault == Fault.NONE


def test_the_stance_foot_rocking_in_the_launch_stance_is_ignored(fw):
    """Until the first strike the stance foot's edges are neither steps nor chatter (a
    rocking foot); the swing foot's strike after them is the first step."""
    launch(fw, "inner")
    for _ in range(10):                      # 10 edges in 100 ms, far above chatter_edges
        fw.set_inputs(inner=False)
        control_ticks(fw, DEBOUNCE)
        fw.set_inputs(inner=True)
        control_ticks(fw, DEBOUNCE)
    assert fw.state == State.INNER_STANCE and fw.step_count == 0 and fw.fault == Fault.NONE
    close(fw, "outer", DEBOUNCE)
    assert fw.state == State.OUTER_STANCE and fw.step_count == 1


def test_scuffs_do_not_restart_the_step_timer_so_a_fall_is_detected(fw):
    """After one real strike the swing foot touches every 400 ms without a hip swing (a
    fallen robot's scuffs): no step is counted, and NO_HEEL_STRIKE comes step_timeout_ms
    after the real strike, as if the foot had never touched."""
    launch(fw, "inner")
    fw.set_inputs(outer=False)
    step_swing(fw, "outer", MIN_STANCE)
    close(fw, "outer", DEBOUNCE)             # the real strike
    strike_tick = fw.tick_ms
    assert fw.step_count == 1
    while fw.state != State.FAULT:
        fw.set_inputs(inner=False)
        control_ticks(fw, 200)
        fw.set_inputs(inner=True)            # the inner foot touches: a scuff
        control_ticks(fw, 200)
        assert fw.step_count == 1
    assert fw.fault == Fault.NO_HEEL_STRIKE
    assert fw.tick_ms - strike_tick <= 2000 and fw.tick_ms - strike_tick > 2000 - 200


def test_a_strike_cuts_the_other_latch_pulse_so_one_latch_at_most_is_released(fw):
    """latch_pulse_ms longer than the stance: the strike ends the swing leg's pulse (that
    leg is now in stance) on its own tick and starts the other; never both latches."""
    fw.set_params(latch_pulse_ms=400, min_stance_ms=100, double_support_max_ms=5000)
    launch(fw, "inner")
    assert fw.valves == VALVE_FRONT | VALVE_LATCH_OUTER
    fw.set_inputs(outer=False)
    step_swing(fw, "outer", 100)
    trace = close(fw, "outer", 500)
    assert all(v & LATCHES != LATCHES for v, _, _ in trace)
    accepted = DEBOUNCE - 1
    assert trace[accepted - 1][0] == VALVE_FRONT | VALVE_LATCH_OUTER
    assert trace[accepted][0] == VALVE_BACK | VALVE_LATCH_INNER     # one tick: cut + start
    on = [k for k, (v, _, _) in enumerate(trace) if v & VALVE_LATCH_INNER]
    assert on == list(range(accepted, accepted + 400))               # the new one runs whole
    assert fw.outputs().valve_switch_ons == (1, 1, 1, 1)


def test_every_latch_on_period_is_one_switch_on_at_most_latch_pulse_ms_long(fw):
    """Hurried walking: strikes as fast as min_stance_ms allows, latch pulses as long as
    their range allows: each on-period of a latch valve is one counted switch-on, no
    longer than latch_pulse_ms, and is followed by at least min_stance_ms off."""
    fw.set_params(latch_pulse_ms=400, min_stance_ms=50)
    launch(fw, "inner")
    trace = [(fw.valves, 0, 0)]
    for k in range(20):
        foot = "outer" if k % 2 == 0 else "inner"
        fw.set_inputs(**{("inner" if foot == "outer" else "outer"): False})
        for _ in range(50):                  # one control tick at a time: a trace per tick
            swing_hip(fw, (1 if foot == "outer" else -1) * 2, 1)
            trace.append((fw.valves, 0, 0))
        trace += close(fw, foot, 20 + 7 * k)
    assert fw.step_count == 20 and fw.fault == Fault.NONE
    for bit, counter in ((VALVE_LATCH_OUTER, 2), (VALVE_LATCH_INNER, 3)):
        on = np.array([bool(v & bit) for v, _, _ in trace], dtype=np.int8)
        starts = np.flatnonzero(np.diff(on) == 1) + 1
        ends = np.flatnonzero(np.diff(on) == -1) + 1
        starts = np.concatenate([[0], starts]) if on[0] else starts
        lengths = ends[:len(starts)] - starts[:len(ends)]
        assert lengths.max() <= 400
        assert len(starts) == fw.outputs().valve_switch_ons[counter]
        if len(starts) > 1:
            assert (starts[1:] - ends[:len(starts) - 1]).min() >= 50


# ---- closed loop: a fall ------------------------------------------------------------------

def test_a_closed_loop_fall_is_counted_like_the_gait_analysis_and_detected():
    """A 10 mm step up trips the default walker. The old firmware counted 16 steps where
    the gait analysis found 9 heel strikes (its scuffs were strikes; 18 on the published
    walker); the firmware now counts at most one more than the gait (the falling step's own
    strike) and reaches the safe state within step_timeout_ms of the last heel strike: by
    the timeout, or sooner when the fallen robot's feet rest together (SWITCHES_STUCK) or
    bounce (CHATTER, as here)."""
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.loop.spread import SOURCES
    from maxloop.sim.plant.floor import Floor
    from maxloop.sim.plant.params import load_params

    loop = load_loop_config().without_spread(SOURCES)     # the deterministic walker, as measured
    loop = dataclasses.replace(loop, cosim=dataclasses.replace(loop.cosim, settle_after_fall_s=3.0))
    cosim = Cosim(load_params(), loop, seed=0, floor=Floor.steps([3.0], [0.01]))
    res = cosim.run(max_time_s=30.0)
    assert res.gait.fell
    strikes = len(res.gait.heel_strikes)
    fw_end = res.meta["firmware_end"]
    assert strikes - 1 <= fw_end["step_count"] <= strikes + 1
    assert fw_end["fault"] in ("NO_HEEL_STRIKE", "SWITCHES_STUCK", "CHATTER")
    t = np.asarray(res.truth["t_s"])
    state = np.asarray(res.truth["fw_state"])
    i_fault = np.flatnonzero(state == int(State.FAULT))[0]
    t_fault = t[i_fault]
    # the firmware's last accepted strike: its last change of stance before the fault; it may
    # be the falling step's own touch, after the gait's last heel strike and before the fall
    # (measured: gait 7.19 s, firmware 8.25 s, fall 8.64 s, SWITCHES_STUCK 9.56 s)
    changes = np.flatnonzero(np.diff(state[:i_fault]) != 0) + 1
    t_last_fw_strike = t[changes[-1]]
    assert res.gait.heel_strikes[-1].t_s <= t_last_fw_strike <= res.gait.fall.t_s
    assert t_fault - t_last_fw_strike <= 2.0 + 0.1
