"""Each C twin of sim/native/ against its Python part, on inputs a walk rarely gives: encoders
moving several counts in a step either way, saturated gyro, jittered valve edges piling up,
bouncing switches, pressures and angles far from the gait's. Same inputs, the same bits.

The walks of tests/test_loop_native.py check the parts wired together on the gait; this
checks each part's branches one by one. Both sides start from one cosim's state (the native
loop's `load` copies it into the C struct).
"""
from __future__ import annotations

import numpy as np

import maxloop.sim.loop.native_lib as native_lib
from maxloop.firmware.firmware import State
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.plant.chain import ChainLinkage
from maxloop.sim.plant.muscle import MuscleModel
from maxloop.sim.plant.params import load_params

PARAMS = load_params()
LOOP = load_loop_config()
ref = native_lib.ffi.addressof      # a pointer to a part's struct inside the loop's


def _parts():
    """A cosim (the spread on: bounce and valve jitter in play), its native twin loaded, the library."""
    cosim = Cosim(PARAMS, LOOP, seed=11)
    twin = cosim.native_loop()
    twin.load(uart_steps=10)
    lib = twin.lib          # its functions as native.h declares them (sim/loop/native_lib.py)
    return cosim, twin, lib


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
    enc, e = cosim.sensors.encoders, twin.m.enc
    rng = np.random.default_rng(2)
    angles = list(cosim.robot.joint_angles_rad())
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


def _follow(c_side, draws, seen):
    """Point the C side at the Python side's block of draws once the Python side has drawn a
    new one (it does so at the draw that needs it: the C side's block is used up then)."""
    if draws.block is not seen[0]:
        assert c_side.next == c_side.n
        native_lib.point(c_side, draws, c_side.need)
        c_side.next = 0                  # the Python side took the first already, the C side not
        seen[0] = draws.block


def test_gyro_codes_with_saturation_and_noise():
    cosim, twin, lib = _parts()
    gy, g = cosim.sensors.gyro, twin.m.gyro
    rng = np.random.default_rng(3)
    span = gy.params.range_rad_s * 1.5
    seen = [gy.noise.block]
    for rate in rng.uniform(-span, span, 10000):     # more than two blocks of noise
        code = gy.update(rate)
        _follow(g.noise, gy.noise, seen)
        assert lib.ml_gyro_update(ref(g), rate) == code and g.volts == gy.volts
        assert g.noise.next == gy.noise.next


def test_bouncing_switches_draw_the_same_levels():
    cosim, twin, lib = _parts()
    sw, s = cosim.sensors.switches[0], twin.m.switches[0]
    assert sw.bounce_s > 0
    rng = np.random.default_rng(4)
    close = sw.params.close_force_n
    seen, t, bounced = [sw.levels.block], 0.0, 0
    for force in rng.uniform(0.0, 2.0 * close, 6000):   # changes often: it bounces a lot
        t += 1e-3
        level = sw.update(force, t)
        _follow(s.levels, sw.levels, seen)
        assert bool(lib.ml_switch_update(ref(s), force, t)) == level, t
        assert (s.levels.next, bool(s.settled)) == (sw.levels.next, sw.settled)
        bounced += t < sw._bounce_until_s
    assert bounced > 1000 and len(sw.levels.block) > 0


def test_pneumatics_and_jittered_valves_follow_the_same_edges():
    cosim, twin, lib = _parts()
    pn, p = cosim.robot.pneumatics, twin.m.pn
    valves, v = cosim.valves, twin.m.valves
    jitter = valves.jitter
    assert jitter is not None
    rng = np.random.default_rng(5)
    dt, t = cosim.dt_s, cosim.robot.t_s
    running = int(next(s for s in State if s != State.IDLE)) << 8
    start, c_events = len(pn.events), []
    for k in range(1, 6000):
        if v.delays.n - v.delays.next < v.delays.need:     # as the loop does before a step
            jitter.delays.next = v.delays.next
            jitter.delays.extend()
            native_lib.point(v.delays, jitter.delays, v.delays.need)
        pn.step(dt, t)
        lib.ml_pneumatics_step(ref(p), dt, t)
        t += dt
        cosim.robot.t_s = t                      # the time Valves.apply hands the pneumatics
        # a valve byte that changes often: edges of one bit pile up within the jitter's reach
        status = running | int(rng.integers(0, 16)) if k % 3 else running | (k // 3 & 0x0F)
        applied = valves.apply(status, k)
        assert lib.ml_valves_apply(ref(v), ref(p), status, k, t) == applied, k
        assert (p.p_front_mpa, p.p_back_mpa) == (pn.p_front_mpa, pn.p_back_mpa)
        assert (p.outer_cylinder_on, p.inner_cylinder_on) == (pn.outer_cylinder_on, pn.inner_cylinder_on)
        assert v.pending == len(jitter._pending) and v.delays.next == jitter.delays.next
        if p.events > native_lib.EVENT_CAP - 16:
            c_events += _events(twin)
    c_events += _events(twin)
    assert c_events == pn.events[start:] and len(c_events) > 1000
    assert (p.fills_front, p.latch_strokes_inner) == (pn.fills_front, pn.latch_strokes_inner)


def _events(twin) -> list:
    p = twin.m.pn
    out = [(t, native_lib.EVENT_KINDS[code >> 2], native_lib.EVENT_WHICH[code & 3])
           for t, code in zip(twin.events_t[:p.events].tolist(), twin.events_code[:p.events].tolist())]
    p.events = 0
    return out


def test_the_fault_filter_is_the_python_one():
    """sim/native/faults.c's filter between the sensors and the firmware against
    Faults.inputs, on random switch bytes, pin bytes and ADC codes, every filtering kind on at
    once (so each acts on what the ones before it left), through the bounce windows."""
    from maxloop.sim.loop.faults import parse_fault
    specs = ("switch-chatter:foot=inner,hz=37", "switch-bounce:foot=outer,ms=20",
             "switch-stuck-open:foot=inner,at=3", "encoder-dead:encoder=outer_knee_left",
             "gyro-bias:rad_s=-3.3", "gyro-stuck:at=2", "switch-stuck-closed:foot=outer,at=4")
    cosim = Cosim(PARAMS, LOOP, seed=13, faults=tuple(parse_fault(s) for s in specs))
    twin = cosim.native_loop()
    twin.load(uart_steps=10)
    faults, fs, lib, ffi = cosim.faults, twin.m.faults, twin.lib, native_lib.ffi
    rng = np.random.default_rng(6)
    ticks, t = cosim.ticks_per_step, 0.0
    inputs, adc, pins = ffi.new("int64_t *"), ffi.new("int64_t *"), ffi.new("uint8_t[]", ticks)
    seen = [faults.bounce_levels.block]
    for step in range(6000):
        t += 1e-3
        for f, cf in zip(faults.items, fs.item):
            f.on = cf.on = t >= f.spec.at_s
        raw_inputs, raw_adc = int(rng.integers(0, 8)), int(rng.integers(0, 1024))
        raw_pins = rng.integers(0, 256, ticks, dtype=np.uint8).tobytes()
        want = faults.inputs(t, raw_inputs, raw_pins, raw_adc)
        _follow(fs.levels, faults.bounce_levels, seen)
        inputs[0], adc[0] = raw_inputs, raw_adc
        ffi.memmove(pins, raw_pins, ticks)
        lib.ml_faults_inputs(ref(fs), t, inputs, pins, ticks, adc)
        assert (inputs[0], ffi.buffer(pins)[:], adc[0]) == want, step
        assert fs.levels.next == faults.bounce_levels.next
    assert len(faults.bounce_levels.block) > 0          # it bounced


def test_the_encoder_noise_filter_is_the_python_one():
    from maxloop.sim.loop.faults import parse_fault
    cosim = Cosim(PARAMS, LOOP, seed=14, faults=(parse_fault("encoder-noise:encoder=inner_knee,p=0.3,at=0"),))
    twin = cosim.native_loop()
    twin.load(uart_steps=10)
    faults, fs, lib, ffi = cosim.faults, twin.m.faults, twin.lib, native_lib.ffi
    faults.items[0].on = fs.item[0].on = True
    rng = np.random.default_rng(7)
    ticks = cosim.ticks_per_step
    inputs, adc, pins = ffi.new("int64_t *"), ffi.new("int64_t *"), ffi.new("uint8_t[]", ticks)
    fs.noise.need, flipped = ticks, 0
    for step in range(3000):
        if fs.noise.n - fs.noise.next < fs.noise.need:      # as the loop does before a step
            faults.noise.next = fs.noise.next
            faults.noise.extend()
            native_lib.point(fs.noise, faults.noise, ticks)
        raw_pins = rng.integers(0, 256, ticks, dtype=np.uint8).tobytes()
        want = faults.inputs(0.0, 0, raw_pins, 512)
        ffi.memmove(pins, raw_pins, ticks)
        inputs[0], adc[0] = 0, 512
        lib.ml_faults_inputs(ref(fs), 0.0, inputs, pins, ticks, adc)
        assert ffi.buffer(pins)[:] == want[1], step
        assert fs.noise.next == faults.noise.next
        flipped += want[1] != raw_pins
    assert flipped > 1000
