"""The native loop: `Cosim.run`'s physics steps walked in C (sim/native/), with the same bits.

The Python loop (sim/loop/cosim.py) pays about 25 Python calls between two Chipmunk steps;
here one C call walks many steps: force elements, pneumatics, pymunk's own Chipmunk step (its
space, bodies and joints, Chipmunk's functions out of pymunk's library), sensors, the
firmware's fast ticks (the run's host library), valves, the truth row, the UART and, when the
walk keeps one, the gas account (sim/plant/energy.py's GasObserver), each the C twin of its
Python part, operation for operation (docs/architecture.md, "The native loop"). It comes
back to Python only when Python has something to do:

- the gait tracker (`StepTracker.watch`): a foot's contact changed, the hip may be low enough
  for a fall, a stall's time has come, or one foot stands alone (then every step);
- the progress bar and the truth chunks (every 0.1 s), the stop rule's last step;
- a block of random numbers used up (gyro noise, switch bounce, valve delays: drawn in Python
  from the streams that own them, in the order the Python sensors draw them), or a buffer full;
- UART bytes, if an observer wants each read as it comes (`on_uart`).

State lives in the Python objects between runs: `load` copies it into the C struct before a
run, `store` back after (and before heel-strike observers look), so a walk can go on in the
Python loop, or be read, as if the Python loop had walked it. Being their twin, this is the
one module that reads and writes the parts' private state (Robot, Pneumatics, the sensors,
Valves and ValveJitter, the gas account), and with sim/plant/robot.py the one that uses
pymunk's private cffi layer: for Chipmunk's function addresses and the handles of pymunk's
space, bodies and joints. The test of the claim is tests/test_loop_native.py: the same walks
both ways, byte for byte.
"""
from __future__ import annotations

import ctypes as C
import os
import weakref
from pathlib import Path
from typing import Any, Callable

import numpy as np
from pymunk._chipmunk_cffi import ffi as _cp_ffi
from pymunk._chipmunk_cffi import lib as _cp

from core.errors import UserError
from binding.firmware import Firmware, State
from sim.loop.trace import CHUNK_ROWS, RAW_FIELDS
from sim.plant.energy import MPA, GasObserver
from sim.plant.floor import FLOOR_COLLISION_TYPE
from sim.plant.gas import R_CO2_J_PER_KG_K
from sim.plant.robot import (BODY_X, BODY_Y, FOOT_INNER_COLLISION_TYPE, FOOT_OUTER_COLLISION_TYPE,
                             STATE_FIELDS)

# MAXLOOP_NATIVE_SANITIZED=1: the ASan/UBSan build instead (tests/test_loop_native.py runs
# its walks on it, in a process with the sanitizers' runtime preloaded)
LIBRARY_PATH = Path(__file__).resolve().parents[2] / "build" / "sim" / (
    "libmaxloop_sim_san.so" if os.environ.get("MAXLOOP_NATIVE_SANITIZED") == "1" else "libmaxloop_sim.so")
# why ml_loop_run returned (sim/native/native.h)
ML_LIMIT, ML_WATCH, ML_UART, ML_REFILL, ML_ERROR = 0x01, 0x02, 0x04, 0x08, 0x80
ML_MAX_TICKS, ML_MAX_PENDING = 64, 64
EVENT_KINDS = ("fill", "vent", "latch_release", "latch_return")
EVENT_WHICH = ("front", "back", "outer", "inner")
EVENT_CAP = 4096
UART_CAP = 1 << 18
ROW_CAP = CHUNK_ROWS        # a truth chunk's rows: handed over at the chunk, or when full

d, i64, vp = C.c_double, C.c_int64, C.c_void_p


class _Vect(C.Structure):
    _fields_ = [("x", d), ("y", d)]


class _Chipmunk(C.Structure):
    _fields_ = [(name, vp) for name in (
        "space_step", "body_angle", "body_position", "body_angular_velocity", "body_set_torque",
        "rotary_limit_set_min", "arbiter_total_impulse", "arbiter_normal")]


# the Chipmunk function behind each field of _Chipmunk
CHIPMUNK_FUNCTIONS = dict(zip((f for f, _ in _Chipmunk._fields_), (
    "cpSpaceStep", "cpBodyGetAngle", "cpBodyGetPosition", "cpBodyGetAngularVelocity",
    "cpBodySetTorque", "cpRotaryLimitJointSetMin", "cpArbiterTotalImpulse", "cpArbiterGetNormal")))


class _Draws(C.Structure):
    _fields_ = [("values", vp), ("n", i64), ("next", i64)]


class _Muscle(C.Structure):
    _fields_ = [(n, d) for n in ("arm_m", "limit_rad", "stiffness_per_mpa_n_m", "end_stiffness_n_m",
                                 "preload_m", "end_damping_n_s_m", "force_zero_mpa")] + [("on", i64)]


class _Chain(C.Structure):
    _fields_ = [("stiffness_nm_rad", d), ("damping_nms_rad", d), ("half_slack_rad", d), ("on", i64)]


class _Pneumatics(C.Structure):
    _fields_ = ([(n, d) for n in ("supply_mpa", "relief_mpa", "gain", "delay_s", "target_front",
                                  "target_back", "p_front_mpa", "p_back_mpa", "outer_switch_t",
                                  "inner_switch_t")]
                + [(n, i64) for n in ("valves", "outer_cylinder_on", "inner_cylinder_on",
                                      "fills_front", "fills_back", "latch_strokes_outer",
                                      "latch_strokes_inner")]
                + [("event_t", vp), ("event_code", vp), ("events", i64), ("event_cap", i64)])


class _Switch(C.Structure):
    _fields_ = [("close_force_n", d), ("open_force_n", d), ("bounce_s", d), ("bounce_until_s", d),
                ("settled", i64), ("closed", i64), ("levels", _Draws)]


class _Encoders(C.Structure):
    _fields_ = [("counts_per_rad", d), ("x", d * 3), ("counts", i64 * 3), ("fields", (i64 * 4) * 3),
                ("ticks", i64)]


class _Gyro(C.Structure):
    _fields_ = ([(n, d) for n in ("null_v", "sensitivity_v_per_rad_s", "lo_v", "hi_v", "scale", "volts")]
                + [("top", i64), ("code", i64), ("noise", _Draws)])


class _Valves(C.Structure):
    _fields_ = ([(n, i64) for n in ("mask", "applied", "stuck_on", "keep", "start_steps",
                                    "idle_state", "jitter_on", "commanded", "delivered", "pending")]
                + [("due", i64 * ML_MAX_PENDING), ("bit", i64 * ML_MAX_PENDING),
                   ("level", i64 * ML_MAX_PENDING), ("last_due", i64 * 8),
                   ("last_due_set", i64 * 8), ("delays", _Draws)])


class _Gas(C.Structure):
    _fields_ = ([(n, d) for n in ("r_j_per_kg_k", "temperature_k", "rt_j_per_kg", "canister_volume_m3",
                                  "saturation_pa", "stage1_pa", "stage2_pa", "relief_pa",
                                  "liquid_gone_below_kg", "pa_per_mpa", "co2_left_kg", "drawn_kg",
                                  "exergy_j", "canister_pa", "delivered_pa")]
                + [("saturated", i64), ("line_gas_kg", d * 2)]
                + [(n, d) for n in ("stroke_kg_per_pa", "a", "c2", "d", "s_min")]
                + [("drawn_by_valve_kg", d * 4), ("valves", i64), ("switch_on_counts", i64 * 4)]
                + [(n, d) for n in ("muscle_work_j", "muscle_positive_work_j", "supply_mpa",
                                    "fails_below_kg", "muscle_extended_length_m")]
                + [("on", i64), ("rows", vp)])


class _Sink(C.Structure):
    _fields_ = [("loop", vp), ("foot", i64)]


class _Loop(C.Structure):
    _fields_ = [
        ("cp", _Chipmunk), ("space", vp), ("bodies", vp * 5), ("knees", vp * 2),
        ("t_s", d), ("dt_s", d), ("state", d * len(STATE_FIELDS)), ("forces_n", d * 2),
        ("impulse", d * 2), ("max_flexion_rad", d), ("latch_catch_rad", d),
        ("muscle_torque_nm", d), ("chain_torque_nm", d), ("sinks", _Sink * 2),
        ("outer_latched", i64), ("inner_latched", i64),
        ("muscle", _Muscle), ("chain", _Chain), ("pn", _Pneumatics), ("switches", _Switch * 2),
        ("enc", _Encoders), ("gyro", _Gyro), ("start_steps", i64), ("valves", _Valves), ("gas", _Gas),
        ("fw_step_pins", vp), ("fw_read_uart", vp), ("status", i64), ("inputs", i64), ("adc", i64),
        ("uart", vp), ("uart_len", i64), ("uart_cap", i64), ("uart_steps", i64),
        ("uart_each_read", i64), ("rows", vp), ("n_rows", i64), ("row_cap", i64),
        ("contact_force_n", d), ("floor_top_m", d), ("fall_hip_height_m", d),
        ("last_event_s", d), ("stall_timeout_s", d), ("in_contact", i64 * 2),
        ("fall_armed", i64), ("stall_armed", i64), ("every_step", i64), ("k", i64),
        ("k_limit", i64), ("time_space_step", i64), ("space_step_s", d)]


_library: C.CDLL | None = None


def library() -> C.CDLL:
    """The native loop's library (built by `make lib`), checked against the mirror above."""
    global _library
    if _library is None:
        if not LIBRARY_PATH.is_file():
            raise UserError(f"the native loop's library {LIBRARY_PATH} is not built", "run: make lib")
        lib = C.CDLL(str(LIBRARY_PATH))
        lib.ml_loop_run.argtypes, lib.ml_loop_run.restype = [C.POINTER(_Loop)], C.c_uint32
        lib.ml_loop_size.restype = C.c_uint64
        lib.ml_loop_offsets.argtypes, lib.ml_loop_offsets.restype = [C.POINTER(C.c_uint64), C.c_uint64], C.c_uint64
        offsets = (C.c_uint64 * 64)()
        n = lib.ml_loop_offsets(offsets, 64)
        mine = [getattr(_Loop, name).offset for name, _ in _Loop._fields_]
        if lib.ml_loop_size() != C.sizeof(_Loop) or list(offsets[:n]) != mine:
            raise UserError(f"{LIBRARY_PATH} does not match sim/loop/native.py's mirror of its struct",
                            "rebuild it: make lib")
        _library = lib
    return _library


def _address(cdata) -> int:
    return int(_cp_ffi.cast("uintptr_t", cdata))


def eligible(cosim: Any, step_observers: list) -> bool:
    """Whether this run can walk natively: the host library's firmware (not the PIC), no
    faults, and no observer of every step but the gas account (which has its C twin)."""
    return (isinstance(cosim.fw, Firmware) and cosim.faults is None
            and all(isinstance(o, GasObserver) for o in step_observers)
            and sum(isinstance(o, GasObserver) for o in step_observers) <= 1
            and cosim.ticks_per_step <= ML_MAX_TICKS)


class NativeLoop:
    """One cosim's C struct and buffers; `walk` is the native twin of Cosim.run's loop."""

    def __init__(self, cosim: Any) -> None:
        self.lib = library()
        # a proxy: the cosim holds this loop, and a cycle would leave every walked cosim (its
        # pymunk space, its firmware library) to the cyclic garbage collector
        self.cosim = weakref.proxy(cosim)
        m = self.m = _Loop()
        robot = cosim.robot
        for field, name in CHIPMUNK_FUNCTIONS.items():
            setattr(m.cp, field, _address(_cp_ffi.addressof(_cp, name)))
        m.space = _address(robot.space._space)
        for j, body in enumerate(robot.chipmunk_bodies):
            m.bodies[j] = _address(body)
        m.knees[0], m.knees[1] = _address(robot.outer_knee._constraint), _address(robot.inner_knee._constraint)
        for foot in (0, 1):
            m.sinks[foot].loop, m.sinks[foot].foot = C.addressof(m), foot
        self._post_solve = C.cast(self.lib.ml_loop_post_solve, vp).value
        lib = cosim.fw._lib
        m.fw_step_pins, m.fw_read_uart = C.cast(lib.ml_step_pins, vp).value, C.cast(lib.ml_read_uart, vp).value
        self.events_t, self.events_code = np.zeros(EVENT_CAP), np.zeros(EVENT_CAP, dtype=np.int64)
        m.pn.event_t, m.pn.event_code, m.pn.event_cap = self.events_t.ctypes.data, self.events_code.ctypes.data, EVENT_CAP
        self.uart = (C.c_uint8 * UART_CAP)()
        m.uart, m.uart_cap = C.addressof(self.uart), UART_CAP
        self.rows = np.zeros((ROW_CAP, len(RAW_FIELDS)))
        m.rows, m.row_cap = self.rows.ctypes.data, ROW_CAP
        self.gas_rows = np.zeros((ROW_CAP, 4))
        m.gas.rows = self.gas_rows.ctypes.data
        gas = [o for o in cosim.observers if isinstance(o, GasObserver)]
        self.gas_observer: GasObserver | None = gas[0] if gas else None
        self.time_space_step = False     # `make bench`: time Chipmunk's own steps (space_step_s)
        self._handlers = [_cp.cpSpaceAddCollisionHandler(robot.space._space, foot, FLOOR_COLLISION_TYPE)
                          for foot in (FOOT_OUTER_COLLISION_TYPE, FOOT_INNER_COLLISION_TYPE)]

    # ---- the Python objects' state in and out ----------------------------------------------
    def load(self, uart_steps: int) -> None:
        """The Python objects' state into the struct (before a run)."""
        c, m = self.cosim, self.m
        r, pn, sens, v = c.robot, c.robot.pneumatics, c.sensors, c.valves
        m.t_s, m.dt_s = r.t_s, c.dt_s
        m.state[:] = r.state
        m.forces_n[:] = r.foot_forces_n
        m.max_flexion_rad, m.latch_catch_rad = r._max_flex, r._catch
        m.muscle_torque_nm, m.chain_torque_nm = r.muscle_torque_nm, r.chain_torque_nm
        m.outer_latched, m.inner_latched = r.outer_latched, r.inner_latched
        mu = r.muscle
        m.muscle = _Muscle(mu.arm_m, mu.limit_rad, mu.stiffness_per_mpa_n_m, mu.end_stiffness_n_m,
                           mu.preload_m, mu.end_damping_n_s_m, mu.force_zero_mpa, r.muscles_on)
        ch = r.chain
        m.chain = _Chain(ch.stiffness_nm_rad, ch.damping_nms_rad, ch.half_slack_rad, r.chain_on)
        p = m.pn
        for name in ("supply_mpa", "relief_mpa", "delay_s", "p_front_mpa", "p_back_mpa", "valves",
                     "outer_cylinder_on", "inner_cylinder_on", "fills_front", "fills_back",
                     "latch_strokes_outer", "latch_strokes_inner"):
            setattr(p, name, getattr(pn, name))
        p.gain = pn.gain(c.dt_s)
        p.target_front, p.target_back = pn._target_front, pn._target_back
        p.outer_switch_t, p.inner_switch_t = pn._outer_switch_t, pn._inner_switch_t
        p.events = 0
        for s, sw in zip(m.switches, sens.switches):
            s.close_force_n, s.open_force_n = sw.params.close_force_n, sw.params.open_force_n
            s.bounce_s, s.bounce_until_s = sw.bounce_s, sw._bounce_until_s
            s.settled, s.closed = sw.settled, sw.closed
            _point(s.levels, sw.level_block, sw._next)
        enc, e = sens.encoders, m.enc
        e.counts_per_rad, e.ticks = enc._k, enc.ticks_per_step
        e.x[:], e.counts[:] = enc._x, enc.last_counts
        for j in range(3):
            e.fields[j][:] = enc._fields[j]
        gy, g = sens.gyro, m.gyro
        gp = gy.params
        g.null_v, g.sensitivity_v_per_rad_s, g.lo_v, g.hi_v = gp.null_v, gp.sensitivity_v_per_rad_s, gy._lo, gy._hi
        g.scale, g.volts, g.top, g.code = gy._scale, gy.volts, gy._top, gy.code
        _point(g.noise, gy.noise_block, gy._next)
        m.start_steps = sens.start_steps
        vv = m.valves
        vv.mask, vv.applied, vv.stuck_on, vv.keep = v.mask, v.applied, v._on, v._keep
        vv.start_steps, vv.idle_state = v.start_steps, int(State.IDLE)
        j = v.jitter
        vv.jitter_on = j is not None
        if j is not None:
            vv.commanded, vv.delivered, vv.pending = j.commanded, j.delivered, len(j._pending)
            if len(j._pending) > ML_MAX_PENDING:
                raise RuntimeError("more valve edges in flight than the native loop holds")
            for n, (due, bit, level) in enumerate(j._pending):
                vv.due[n], vv.bit[n], vv.level[n] = due, bit, level
            for b in range(8):
                vv.last_due_set[b] = (1 << b) in j._last_due
                vv.last_due[b] = j._last_due.get(1 << b, 0)
            _point(vv.delays, j.delay_block, j._next)
        m.status = c.status
        m.uart_len, m.uart_steps = 0, uart_steps
        m.n_rows = 0
        gp2 = c.loop.gait
        m.contact_force_n, m.fall_hip_height_m = gp2.contact_force_n, gp2.fall_hip_height_m
        m.stall_timeout_s, m.floor_top_m = gp2.stall_timeout_s, max(c.floor.y_m)
        m.in_contact[0], m.in_contact[1] = c.tracker.in_contact
        self.watch()
        m.k = c.steps_run
        m.time_space_step = self.time_space_step
        m.gas.on = self.gas_observer is not None
        if m.gas.on:
            self._load_gas()

    def _load_gas(self) -> None:
        meter, g = self.gas_observer.meter, self.m.gas
        gs, sup, led = meter.gas, meter.gas.supply, meter.ledger
        gp = gs.params
        g.r_j_per_kg_k, g.temperature_k, g.rt_j_per_kg = R_CO2_J_PER_KG_K, gp.temperature_k, gp.rt_j_per_kg
        g.canister_volume_m3, g.saturation_pa, g.stage1_pa = gp.canister_volume_m3, gp.saturation_pa, gp.stage1_pa
        g.stage2_pa, g.relief_pa, g.liquid_gone_below_kg = gp.stage2_pa, gp.relief_pa, gp.liquid_gone_below_kg
        g.pa_per_mpa = MPA
        g.co2_left_kg, g.drawn_kg, g.exergy_j = sup.co2_left_kg, sup.drawn_kg, sup.exergy_j
        g.canister_pa, g.delivered_pa, g.saturated = sup._canister_pa, sup._delivered_pa, sup._saturated
        if gs._line_gas_kg is None:
            raise RuntimeError("the gas account was not started (PlantEnergyMeter starts it)")
        g.line_gas_kg[:] = gs._line_gas_kg
        g.stroke_kg_per_pa, g.a, g.c2, g.d, g.s_min = gs._stroke_kg_per_pa, gs._a, gs._c2, gs._d, gs._s_min
        g.drawn_by_valve_kg[:], g.valves, g.switch_on_counts[:] = gs.drawn_by_valve_kg, gs._valves, gs.switch_on_counts
        g.muscle_work_j, g.muscle_positive_work_j = led.muscle_work_j, led.muscle_positive_work_j
        g.supply_mpa, g.fails_below_kg = meter._supply_mpa, meter._fails_below_kg
        g.muscle_extended_length_m = meter._muscle.extended_length_m

    def _store_gas(self) -> None:
        meter, g = self.gas_observer.meter, self.m.gas
        gs, sup, led = meter.gas, meter.gas.supply, meter.ledger
        sup.co2_left_kg, sup.drawn_kg, sup.exergy_j = g.co2_left_kg, g.drawn_kg, g.exergy_j
        sup._canister_pa, sup._delivered_pa, sup._saturated = g.canister_pa, g.delivered_pa, bool(g.saturated)
        gs._line_gas_kg = list(g.line_gas_kg)
        gs.drawn_by_valve_kg, gs._valves, gs.switch_on_counts = list(g.drawn_by_valve_kg), g.valves, list(g.switch_on_counts)
        led.muscle_work_j, led.muscle_positive_work_j = g.muscle_work_j, g.muscle_positive_work_j
        meter._supply_mpa = g.supply_mpa

    def store(self) -> None:
        """The struct's state back into the Python objects (after a run)."""
        c, m = self.cosim, self.m
        r, pn, sens, v = c.robot, c.robot.pneumatics, c.sensors, c.valves
        self._drain_events()
        r.t_s = m.t_s
        r.state = tuple(m.state)
        r.foot_forces_n = (m.forces_n[0], m.forces_n[1])
        r.muscle_torque_nm, r.chain_torque_nm = m.muscle_torque_nm, m.chain_torque_nm
        r.outer_latched, r.inner_latched = bool(m.outer_latched), bool(m.inner_latched)
        p = m.pn
        pn.p_front_mpa, pn.p_back_mpa = p.p_front_mpa, p.p_back_mpa
        pn._target_front, pn._target_back = p.target_front, p.target_back
        pn._outer_switch_t, pn._inner_switch_t = p.outer_switch_t, p.inner_switch_t
        pn.valves = p.valves
        pn.outer_cylinder_on, pn.inner_cylinder_on = bool(p.outer_cylinder_on), bool(p.inner_cylinder_on)
        for name in ("fills_front", "fills_back", "latch_strokes_outer", "latch_strokes_inner"):
            setattr(pn, name, getattr(p, name))
        for s, sw in zip(m.switches, sens.switches):
            sw.settled, sw.closed, sw._bounce_until_s = bool(s.settled), bool(s.closed), s.bounce_until_s
            sw._next = s.levels.next
        enc = sens.encoders
        enc._x, enc.last_counts = list(m.enc.x), list(m.enc.counts)
        sens.counts, sens.forces = enc.last_counts, r.foot_forces_n
        gy = sens.gyro
        gy._next, gy.volts, gy.code = m.gyro.noise.next, m.gyro.volts, m.gyro.code
        v.applied = m.valves.applied
        j = v.jitter
        if j is not None:
            vv = m.valves
            j.commanded, j.delivered = vv.commanded, vv.delivered
            j._pending = [(vv.due[n], vv.bit[n], vv.level[n]) for n in range(vv.pending)]
            j._last_due = {1 << b: vv.last_due[b] for b in range(8) if vv.last_due_set[b]}
            j._next = vv.delays.next
        pn.supply_mpa = p.supply_mpa
        c.status = m.status
        if m.gas.on:
            self._store_gas()

    def watch(self) -> None:
        """The tracker's watch into the struct (sim/loop/gait.py StepTracker.watch)."""
        m = self.m
        every, fall, stall, last = self.cosim.tracker.watch()
        m.every_step, m.fall_armed, m.stall_armed, m.last_event_s = every, fall, stall, last

    def _drain_events(self) -> None:
        p = self.m.pn
        if p.events:
            events = self.cosim.robot.pneumatics.events
            for t, code in zip(self.events_t[:p.events].tolist(), self.events_code[:p.events].tolist()):
                events.append((t, EVENT_KINDS[code >> 2], EVENT_WHICH[code & 3]))
            p.events = 0

    def _refill(self) -> None:
        """New random blocks where the C side has used one up; buffers drained."""
        c, m = self.cosim, self.m
        self._drain_events()
        gy = c.sensors.gyro
        if m.gyro.noise.next >= m.gyro.noise.n:
            gy.next_noise_block()
            _point(m.gyro.noise, gy.noise_block, 0)
        for s, sw in zip(m.switches, c.sensors.switches):
            if s.bounce_s > 0.0 and s.levels.next >= s.levels.n:
                sw.next_level_block()
                _point(s.levels, sw.level_block, 0)
        j = c.valves.jitter
        if j is not None and m.valves.delays.n - m.valves.delays.next < 8:
            j.next_delay_block(keep=m.valves.delays.n - m.valves.delays.next)
            _point(m.valves.delays, j.delay_block, 0)

    @property
    def space_step_s(self) -> float:
        """Time (monotonic clock) in Chipmunk's own steps so far, while `time_space_step` was on."""
        return self.m.space_step_s

    # ---- the walk ----------------------------------------------------------------------------
    def walk(self, stop, every, hooks, progress: Callable[[float, int], None] | None) -> int:
        """Cosim.run's loop, natively; returns the last step's number."""
        c, m, run = self.cosim, self.m, self.lib.ml_loop_run
        tracker, floor_h = c.tracker, c.floor_height.height
        m.uart_each_read = bool(hooks.wants_uart)
        strikes = len(tracker.heel_strikes)
        saved = [(h.postSolveFunc, h.userData) for h in self._handlers]
        post_solve = _cp_ffi.cast("cpCollisionPostSolveFunc", self._post_solve)
        self.load(every.uart_steps)
        try:
            for h, sink in zip(self._handlers, m.sinks):
                h.postSolveFunc, h.userData = post_solve, _cp_ffi.cast("void *", C.addressof(sink))
            # back every 0.1 s for the progress bar, else at the truth chunks only
            period = every.progress_steps if progress is not None else every.chunk_steps
            while m.k < stop.stop_at:
                m.k_limit = min(stop.stop_at, (m.k // period + 1) * period)
                why = run(C.byref(m))
                data = self._take_uart()
                if data and why & ML_UART:
                    hooks.on_uart(data, m.t_s)
                if why & ML_ERROR:
                    raise RuntimeError(f"more than {ML_MAX_PENDING} valve edges in flight at step {m.k}")
                if why & ML_REFILL:
                    self._hand_over_rows()
                    self._refill()
                    continue
                k = m.k
                if why & ML_WATCH:
                    st = m.state
                    c.robot.state = tuple(st)
                    tracker.update(k - 1, m.t_s, m.forces_n[0], m.forces_n[1],
                                   st[BODY_Y] - floor_h(st[BODY_X]), c._foot_x)
                    if len(tracker.heel_strikes) != strikes:
                        strikes = len(tracker.heel_strikes)
                        if hooks.wants_strike:
                            self.store()
                        hooks.on_heel_strike(tracker.heel_strikes[-1])
                        stop.after_strike(k, tracker)
                    stop.check(k, tracker)
                    self.watch()
                if k % every.progress_steps == 0:
                    if k % every.chunk_steps == 0:
                        self._hand_over_rows()
                        c.truth.flush()                         # memory does not grow
                    if progress is not None:
                        progress(m.t_s, tracker.steps)
        finally:
            for h, (func, user_data) in zip(self._handlers, saved):
                h.postSolveFunc, h.userData = func, user_data
            self._hand_over_rows()            # an interrupted walk keeps every step it took
            self._take_uart()
            self.store()
        return m.k

    def _hand_over_rows(self) -> None:
        """The rows walked since the last call to the truth recorder (and the gas account)."""
        m = self.m
        if m.n_rows:
            self.cosim.truth.append_block(self.rows[:m.n_rows].copy())
            if m.gas.on:
                self.gas_observer.append_block(self.gas_rows[:m.n_rows].copy())
            m.n_rows = 0

    def _take_uart(self) -> bytes:
        """The UART bytes read since the last call, added to the cosim's; returns them."""
        m = self.m
        if not m.uart_len:
            return b""
        data = bytes(self.uart[:m.uart_len])
        m.uart_len = 0
        self.cosim.uart += data
        return data


def _point(draws: _Draws, block: np.ndarray, used: int) -> None:
    """Point a block of draws at a numpy array (which its Python owner keeps alive)."""
    draws.values, draws.n, draws.next = (block.ctypes.data if len(block) else None), len(block), used
