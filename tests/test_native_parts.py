"""Each part of the engine (sim/native/) against its oracle (tests/oracle/), on inputs a walk
rarely gives: encoders moving several counts in a step either way, saturated gyro, jittered
valve edges piling up, bouncing switches, pressures and angles far from the gait's. Same
inputs, the same bits.

The walks of tests/test_loop_native.py check the parts wired together on the gait (the
engine against the oracle walk); this checks each part's branches one by one. The engine's
side is a cosim's struct as its set-up wrote it; the oracle's is built from the same
parameters, initial state and random streams.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

import maxloop.sim.plant.engine as native_lib
from maxloop.firmware.firmware import State
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.spread import streams
from maxloop.sim.plant.params import load_params
from oracle.chain import ChainLinkage
from oracle.encoder import QuadratureEncoders
from oracle.faults import Faults
from oracle.foot_switch import FootSwitch
from oracle.gyro import Gyro
from oracle.harness import Valves
from oracle.muscle import MuscleModel
from oracle.pneumatics import Pneumatics
from oracle.spread import ValveJitter

PARAMS = load_params()
LOOP = load_loop_config()
ref = native_lib.ffi.addressof      # a pointer to a part's struct inside the walk's
SEED = 11


def _parts():
    """A cosim (the spread on: bounce and valve jitter in play), its struct, the library."""
    cosim = Cosim(PARAMS, LOOP, seed=SEED)
    return cosim, cosim.robot, cosim.robot.lib


def _refill(c_side, draws) -> None:
    """A new block for the engine's side of a stream short of a step's draws (as the loop does)."""
    if c_side.n - c_side.next < c_side.need:
        draws.next = c_side.next
        draws.extend()
        native_lib.point(c_side, draws, c_side.need)


def test_muscle_and_chain_torques_are_the_python_ones():
    cosim, twin, lib = _parts()
    rng = np.random.default_rng(1)
    mu, m = MuscleModel.from_params(PARAMS), twin.m.muscle
    ch, c = ChainLinkage.from_params(PARAMS), twin.m.chain
    for alpha, rate, pf, pb in rng.uniform((-0.6, -8.0, 0.0, 0.0), (0.6, 8.0, 0.8, 0.8), (4000, 4)):
        assert lib.ml_muscle_torque_nm(ref(m), alpha, rate, pf, pb) == mu.torque_nm(alpha, rate, pf, pb)
    for e, rate in rng.uniform((-0.2, -10.0), (0.2, 10.0), (4000, 2)):
        assert lib.ml_chain_torque_nm(ref(c), e, rate) == ch.torque_nm(e, rate)


def test_encoders_moving_several_counts_a_step_either_way():
    cosim, twin, lib = _parts()
    angles = list(cosim.robot.joint_angles_rad())
    enc, e = QuadratureEncoders(LOOP.sensors.encoder, cosim.ticks_per_step, tuple(angles)), twin.m.enc
    rng = np.random.default_rng(2)
    per_count = 1.0 / enc.params.counts_per_rad
    pins = native_lib.ffi.new("uint8_t[]", enc.ticks_per_step)
    for step in range(3000):
        # mostly a fraction of a count, sometimes up to 25 counts (more than the step's ticks)
        scale = per_count * (25.0 if step % 7 == 0 else 0.6)
        angles = [a + rng.uniform(-scale, scale) for a in angles]
        expected = enc.pins_bytes(tuple(angles))
        lib.ml_encoders_pins(ref(e), angles, pins)
        assert native_lib.ffi.buffer(pins)[:] == expected, step
        assert list(e.counts) == enc.last_counts and list(e.x) == enc._x


def test_gyro_codes_with_saturation_and_noise():
    cosim, twin, lib = _parts()
    gy, g = Gyro(LOOP.sensors.gyro, streams(SEED)["gyro"]), twin.m.gyro
    rng = np.random.default_rng(3)
    span = gy.params.range_rad_s * 1.5
    for rate in rng.uniform(-span, span, 10000):     # more than two blocks of noise
        code = gy.update(rate)
        _refill(g.noise, cosim.sensors.gyro.noise)
        assert lib.ml_gyro_update(ref(g), rate) == code and g.volts == gy.volts
    assert len(gy.noise.block) > 0


def test_bouncing_switches_draw_the_same_levels():
    cosim, twin, lib = _parts()
    sw = FootSwitch(LOOP.sensors.foot_switch, streams(SEED)["outer_switch"], bounce_s=LOOP.spread.switch_bounce_s)
    s = twin.m.switches[0]
    assert sw.bounce_s > 0
    rng = np.random.default_rng(4)
    close = sw.params.close_force_n
    t, bounced = 0.0, 0
    for force in rng.uniform(0.0, 2.0 * close, 6000):   # changes often: it bounces a lot
        t += 1e-3
        level = sw.update(force, t)
        _refill(s.levels, cosim.sensors.switches[0].levels)
        assert bool(lib.ml_switch_update(ref(s), force, t)) == level, t
        assert bool(s.settled) == sw.settled
        bounced += t < sw._bounce_until_s
    assert bounced > 1000 and len(sw.levels.block) > 0


def test_pneumatics_and_jittered_valves_follow_the_same_edges():
    cosim, twin, lib = _parts()
    start = cosim.initial
    pn, p = Pneumatics(PARAMS, start.valves, start.p_front_mpa, start.p_back_mpa), twin.m.pn
    t_now = [0.0]
    plant = SimpleNamespace(set_valves=lambda valves_: pn.set_valves(valves_, t_now[0]))
    jitter = ValveJitter(LOOP.spread.valve_jitter_s, cosim.dt_s, streams(SEED)["valve"],
                         start.valves & cosim.valve_mask)
    valves = Valves(plant, cosim.valve_mask, start.valves, cosim.valves.start_steps, jitter)
    v = twin.m.valves
    rng = np.random.default_rng(5)
    dt, t = cosim.dt_s, 0.0
    p.gain = pn.gain(dt)
    running = int(next(s for s in State if s != State.IDLE)) << 8
    view = cosim.robot.pneumatics          # drains the engine's events
    for k in range(1, 6000):
        _refill(v.delays, cosim.valves.jitter.delays)       # as the loop does before a step
        pn.step(dt, t)
        lib.ml_pneumatics_step(ref(p), dt, t)
        t += dt
        t_now[0] = t                           # the time Valves.apply hands the pneumatics
        # a valve byte that changes often: edges of one bit pile up within the jitter's reach
        status = running | int(rng.integers(0, 16)) if k % 3 else running | (k // 3 & 0x0F)
        applied = valves.apply(status, k)
        assert lib.ml_valves_apply(ref(v), ref(p), status, k, t) == applied, k
        assert (p.p_front_mpa, p.p_back_mpa) == (pn.p_front_mpa, pn.p_back_mpa)
        assert (p.outer_cylinder_on, p.inner_cylinder_on) == (pn.outer_cylinder_on, pn.inner_cylinder_on)
        assert v.pending == len(jitter._pending)
        if view.room < 16:
            view.drain()
    assert view.events == pn.events and len(pn.events) > 1000
    assert (p.fills_front, p.latch_strokes_inner) == (pn.fills_front, pn.latch_strokes_inner)


def test_the_fault_filter_is_the_python_one():
    """sim/native/faults.c's filter between the sensors and the firmware against
    Faults.inputs, on random switch bytes, pin bytes and ADC codes, every filtering kind on at
    once (so each acts on what the ones before it left), through the bounce windows."""
    from maxloop.sim.loop.faults import parse_fault
    specs = ("switch-chatter:foot=inner,hz=37", "switch-bounce:foot=outer,ms=20",
             "switch-stuck-open:foot=inner,at=3", "encoder-dead:encoder=outer_knee_left",
             "gyro-bias:rad_s=-3.3", "gyro-stuck:at=2", "switch-stuck-closed:foot=outer,at=4")
    cosim = Cosim(PARAMS, LOOP, seed=13, faults=tuple(parse_fault(s) for s in specs))
    faults = Faults(tuple(parse_fault(s) for s in specs), cosim, 13)
    fs, lib, ffi = cosim.robot.m.faults, cosim.robot.lib, native_lib.ffi
    rng = np.random.default_rng(6)
    ticks, t = cosim.ticks_per_step, 0.0
    inputs, adc, pins = ffi.new("int64_t *"), ffi.new("int64_t *"), ffi.new("uint8_t[]", ticks)
    for step in range(6000):
        t += 1e-3
        for f, cf in zip(faults.items, fs.item):
            f.on = t >= f.spec.at_s
            cf.on = f.on
        raw_inputs, raw_adc = int(rng.integers(0, 8)), int(rng.integers(0, 1024))
        raw_pins = rng.integers(0, 256, ticks, dtype=np.uint8).tobytes()
        want = faults.inputs(t, raw_inputs, raw_pins, raw_adc)
        _refill(fs.levels, cosim.faults.bounce_levels)
        inputs[0], adc[0] = raw_inputs, raw_adc
        ffi.memmove(pins, raw_pins, ticks)
        lib.ml_faults_inputs(ref(fs), t, inputs, pins, ticks, adc)
        assert (inputs[0], ffi.buffer(pins)[:], adc[0]) == want, step
    assert len(faults.bounce_levels.block) > 0          # it bounced


def test_the_encoder_noise_filter_is_the_python_one():
    from maxloop.sim.loop.faults import parse_fault
    spec = parse_fault("encoder-noise:encoder=inner_knee,p=0.3,at=0")
    cosim = Cosim(PARAMS, LOOP, seed=14, faults=(spec,))
    faults = Faults((spec,), cosim, 14)
    fs, lib, ffi = cosim.robot.m.faults, cosim.robot.lib, native_lib.ffi
    faults.items[0].on = True
    fs.item[0].on = 1
    rng = np.random.default_rng(7)
    ticks = cosim.ticks_per_step
    inputs, adc, pins = ffi.new("int64_t *"), ffi.new("int64_t *"), ffi.new("uint8_t[]", ticks)
    flipped = 0
    for step in range(3000):
        _refill(fs.noise, cosim.faults.noise)               # as the loop does before a step
        raw_pins = rng.integers(0, 256, ticks, dtype=np.uint8).tobytes()
        want = faults.inputs(0.0, 0, raw_pins, 512)
        ffi.memmove(pins, raw_pins, ticks)
        inputs[0], adc[0] = 0, 512
        lib.ml_faults_inputs(ref(fs), 0.0, inputs, pins, ticks, adc)
        assert ffi.buffer(pins)[:] == want[1], step
        flipped += want[1] != raw_pins
    assert flipped > 1000
