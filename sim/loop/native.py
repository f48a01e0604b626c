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
import weakref
from typing import Any, Callable

import numpy as np
from pymunk._chipmunk_cffi import ffi as _cp_ffi
from pymunk._chipmunk_cffi import lib as _cp

from maxloop.firmware.firmware import Firmware, State
from maxloop.firmware.signals import VALVES
from maxloop.sim.loop.native_lib import (CHIPMUNK_FUNCTIONS, EVENT_CAP, EVENT_KINDS, EVENT_WHICH, ML_ERROR,
                                 ML_MAX_PENDING, ML_MAX_TICKS, ML_REFILL, ML_UART, ML_WATCH, ROW_CAP,
                                 UART_CAP, ChainStruct, LoopStruct, MuscleStruct, library, point)
from maxloop.sim.loop.trace import RAW_FIELDS
from maxloop.sim.plant.energy import MPA, GasObserver
from maxloop.sim.plant.floor import FLOOR_COLLISION_TYPE
from maxloop.sim.plant.gas import R_CO2_J_PER_KG_K
from maxloop.sim.plant.robot import BODY_X, BODY_Y, FOOT_INNER_COLLISION_TYPE, FOOT_OUTER_COLLISION_TYPE


VALVE_BITS = len(VALVES)     # a step delays at most one edge per valve bit


def _address(cdata) -> int:
    return int(_cp_ffi.cast("uintptr_t", cdata))


def eligible(cosim: Any, step_observers: list) -> bool:
    """Whether this run can walk natively: the host library's firmware (not the PIC), no
    faults, and no observer of every step but the gas account (which has its C twin)."""
    # each valve bit has at most one edge a step in flight for at most jitter_s / dt_s steps
    in_flight = VALVE_BITS * (cosim.loop.spread.valve_jitter_s / cosim.dt_s + 2)
    return (isinstance(cosim.fw, Firmware) and cosim.faults is None
            and all(isinstance(o, GasObserver) for o in step_observers)
            and sum(isinstance(o, GasObserver) for o in step_observers) <= 1
            and cosim.ticks_per_step <= ML_MAX_TICKS and in_flight <= ML_MAX_PENDING)


class NativeLoop:
    """One cosim's C struct and buffers; `walk` is the native twin of Cosim.run's loop."""

    def __init__(self, cosim: Any) -> None:
        self.lib = library()
        # a proxy: the cosim holds this loop, and a cycle would leave every walked cosim (its
        # pymunk space, its firmware library) to the cyclic garbage collector
        self.cosim = weakref.proxy(cosim)
        m = self.m = LoopStruct()
        robot = cosim.robot
        for field, name in CHIPMUNK_FUNCTIONS.items():
            setattr(m.cp, field, _address(_cp_ffi.addressof(_cp, name)))
        m.space = _address(robot.space._space)
        for j, body in enumerate(robot.chipmunk_bodies):
            m.bodies[j] = _address(body)
        m.knees[0], m.knees[1] = _address(robot.outer_knee._constraint), _address(robot.inner_knee._constraint)
        self._post_solve = C.cast(self.lib.ml_loop_post_solve, C.c_void_p).value
        lib = cosim.fw._lib
        m.fw_step_pins, m.fw_read_uart = C.cast(lib.ml_step_pins, C.c_void_p).value, C.cast(lib.ml_read_uart, C.c_void_p).value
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
        m.muscle = MuscleStruct(mu.arm_m, mu.limit_rad, mu.stiffness_per_mpa_n_m, mu.end_stiffness_n_m,
                                mu.preload_m, mu.end_damping_n_s_m, mu.force_zero_mpa, r.muscles_on)
        ch = r.chain
        m.chain = ChainStruct(ch.stiffness_nm_rad, ch.damping_nms_rad, ch.half_slack_rad, r.chain_on)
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
            point(s.levels, sw.levels, 1 if sw.bounce_s > 0.0 else 0)
        enc, e = sens.encoders, m.enc
        e.counts_per_rad, e.ticks = enc._k, enc.ticks_per_step
        e.x[:], e.counts[:] = enc._x, enc.last_counts
        for j in range(3):
            e.fields[j][:] = enc._fields[j]
        gy, g = sens.gyro, m.gyro
        gp = gy.params
        g.null_v, g.sensitivity_v_per_rad_s, g.lo_v, g.hi_v = gp.null_v, gp.sensitivity_v_per_rad_s, gy._lo, gy._hi
        g.scale, g.volts, g.top, g.code = gy._scale, gy.volts, gy._top, gy.code
        point(g.noise, gy.noise, 1)
        m.start_steps = sens.start_steps
        vv = m.valves
        vv.mask, vv.applied, vv.stuck_on, vv.keep = v.mask, v.applied, v._on, v._keep
        vv.start_steps, vv.idle_state = v.start_steps, int(State.IDLE)
        j = v.jitter
        vv.jitter_on = j is not None
        vv.delays.need = 0
        if j is not None:                     # eligible() made room for all its edges in flight
            vv.commanded, vv.delivered, vv.pending = j.commanded, j.delivered, len(j._pending)
            for n, (due, bit, level) in enumerate(j._pending):
                vv.due[n], vv.bit[n], vv.level[n] = due, bit, level
            for b in range(8):
                vv.last_due_set[b] = (1 << b) in j._last_due
                vv.last_due[b] = j._last_due.get(1 << b, 0)
            point(vv.delays, j.delays, VALVE_BITS)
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
            sw.levels.next = s.levels.next
        enc = sens.encoders
        enc._x, enc.last_counts = list(m.enc.x), list(m.enc.counts)
        sens.counts, sens.forces = enc.last_counts, r.foot_forces_n
        gy = sens.gyro
        gy.noise.next, gy.volts, gy.code = m.gyro.noise.next, m.gyro.volts, m.gyro.code
        v.applied = m.valves.applied
        j = v.jitter
        if j is not None:
            vv = m.valves
            j.commanded, j.delivered = vv.commanded, vv.delivered
            j._pending = [(vv.due[n], vv.bit[n], vv.level[n]) for n in range(vv.pending)]
            j._last_due = {1 << b: vv.last_due[b] for b in range(8) if vv.last_due_set[b]}
            j.delays.next = vv.delays.next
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
        """A new block for each stream whose C side is short of a step's draws; events drained."""
        c, m = self.cosim, self.m
        self._drain_events()
        streams = [(m.gyro.noise, c.sensors.gyro.noise)]
        streams += [(s.levels, sw.levels) for s, sw in zip(m.switches, c.sensors.switches)]
        if c.valves.jitter is not None:
            streams.append((m.valves.delays, c.valves.jitter.delays))
        for c_side, draws in streams:
            if c_side.n - c_side.next < c_side.need:
                draws.next = c_side.next
                draws.extend()
                point(c_side, draws, c_side.need)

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
                    self.store()        # a live view reads the plant as the frame leaves (host/live_truth.py)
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
                    if k % every.chunk_steps == 0 or c.truth.due():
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
