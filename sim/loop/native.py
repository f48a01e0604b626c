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

from maxloop.firmware.firmware import Fault, Firmware, State
from maxloop.firmware.pic import PicFirmware
from maxloop.sim.loop.faults import ENCODER_INDEX, FAULT_KINDS, VALVE_BITS as FAULT_VALVE_BITS
from maxloop.firmware.signals import VALVES
from maxloop.sim.loop.native_lib import (EVENT_CAP, EVENT_KINDS, EVENT_WHICH, ML_ERROR, ML_MAX_LATCH_EDGES,
                                         ML_MAX_PENDING,
                                         ML_INSTANT, ML_MAX_FAULTS, ML_MAX_TICKS, ML_REFILL, ML_UART, ML_WATCH, ROW_CAP, UART_CAP, address,
                                         ffi, library, point, set_function)
from maxloop.sim.loop.trace import RAW_FIELDS
from maxloop.sim.plant.dissipation import (HEEL_STRIKE_WINDOW_STEPS, KEYS as DISSIPATION_KEYS,
                                            KNEE_WINDOW_STEPS, AccountState, DissipationObserver)
from maxloop.sim.plant.energy import MPA, GasObserver
from maxloop.sim.plant.floor import FLOOR_COLLISION_TYPE
from maxloop.sim.plant.gas import R_CO2_J_PER_KG_K
from maxloop.sim.plant.robot import BODY_X, BODY_Y, FOOT_INNER_COLLISION_TYPE, FOOT_OUTER_COLLISION_TYPE


VALVE_BITS = len(VALVES)     # a step delays at most one edge per valve bit
# the Chipmunk function behind each field of native.h's ml_chipmunk
CHIPMUNK_FUNCTIONS = {
    "space_step": "cpSpaceStep", "body_angle": "cpBodyGetAngle", "body_position": "cpBodyGetPosition",
    "body_angular_velocity": "cpBodyGetAngularVelocity", "body_set_torque": "cpBodySetTorque",
    "rotary_limit_set_min": "cpRotaryLimitJointSetMin", "arbiter_total_impulse": "cpArbiterTotalImpulse",
    "arbiter_normal": "cpArbiterGetNormal", "body_apply_impulse_at_world_point": "cpBodyApplyImpulseAtWorldPoint",
    "body_local_to_world": "cpBodyLocalToWorld", "body_center_of_gravity": "cpBodyGetCenterOfGravity",
    "body_velocity": "cpBodyGetVelocity"}
# each fault kind's code in the engine (native.h enum ml_fault_kind: ML_F_ and the kind's name)
_FAULT_CODES = ffi.typeof("enum ml_fault_kind").relements
FAULT_CODE = {kind: _FAULT_CODES["ML_F_" + kind.upper().replace("-", "_")] for kind in FAULT_KINDS}
FEET = ("outer", "inner")


def _address(cdata) -> int:
    return int(_cp_ffi.cast("uintptr_t", cdata))


def _doubles(array: np.ndarray):
    """A C pointer to a float64 array's data (which the caller keeps alive)."""
    return ffi.cast("double *", array.ctypes.data)


def _put(c_array, values) -> None:
    """A C array's elements set from a sequence of as many."""
    c_array[0:len(values)] = list(values)


# The firmware behind the engine's function pointers (native.h ml_loop fw_step_pins,
# fw_read_uart; ml_faults fw_status, fw_reset): the host library's entry points, or the gpsim
# shim's for the PIC image (host/pil/pil_shim.h: the same signatures). The PIC's reset (a
# brown-out) needs its EEPROM and timing set up: the engine returns before the step it is due
# in and Python resets it (the firmware does not run in the plant's part of the step).
ENTRY_POINTS = ((Firmware, ("ml_step_pins", "ml_read_uart", "ml_status", "ml_reset")),
                (PicFirmware, ("pil_step_pins", "pil_read_uart", "pil_status", None)))


def _put_edges(c_edges, pending) -> None:
    """A latch cylinder's edges in flight (sim/plant/latch_cylinder.py) into the struct."""
    for n, (due_t, level) in enumerate(pending):
        c_edges.due_t[n], c_edges.level[n] = due_t, level
    c_edges.pending = len(pending)


def _take_edges(c_edges, pending) -> None:
    """The struct's edges in flight back into the cylinder's deque."""
    pending.clear()
    pending.extend((c_edges.due_t[n], bool(c_edges.level[n])) for n in range(c_edges.pending))


def _entry_points(fw: Any) -> tuple[str, str, str, str | None] | None:
    return next((names for kind, names in ENTRY_POINTS if isinstance(fw, kind)), None)


def _function(fw: Any, name: str) -> int:
    """The address of one of the firmware library's functions."""
    return C.cast(getattr(fw._lib, name), C.c_void_p).value


def _engine_part(observer: Any) -> type | None:
    """The observer's class if the engine walks its step (the gas and the dissipation
    accounts, their `on_step` not overridden), else None."""
    for part in (GasObserver, DissipationObserver):
        if isinstance(observer, part) and type(observer).on_step is part.on_step:
            return part
    return None


def engine_observers(observers: list) -> dict[type, Any]:
    """The observers whose step the engine walks: the first gas and the first dissipation
    account (their `on_step` not overridden). Any other `on_step` is called back from Python
    after each step (the engine returns every step then)."""
    parts: dict[type, Any] = {}
    for o in observers:
        part = _engine_part(o)
        if part is not None and part not in parts:
            parts[part] = o
    return parts


def eligible(cosim: Any, step_observers: list) -> bool:
    """Whether this run can walk natively: the host library's firmware or the PIC image's,
    and faults whose draws come from one kind (sim/loop/faults.py).
    Observers of every step: the engine walks the gas and dissipation accounts' steps, and
    calls any other back after each step."""
    # each valve bit has at most one edge a step in flight for at most jitter_s / dt_s steps
    in_flight = VALVE_BITS * (cosim.loop.spread.valve_jitter_s / cosim.dt_s + 2)
    # a latch valve changes at most once a step: delay / dt + 1 edges in flight to its cylinder
    latch_edges = cosim.robot.pneumatics.delay_s / cosim.dt_s + 2
    faults, names = cosim.faults, _entry_points(cosim.fw)
    return (names is not None
            and (faults is None or len(faults.items) <= ML_MAX_FAULTS)
            and cosim.ticks_per_step <= ML_MAX_TICKS and in_flight <= ML_MAX_PENDING
            and latch_edges <= ML_MAX_LATCH_EDGES)


class NativeLoop:
    """One cosim's C struct and buffers; `walk` is the native twin of Cosim.run's loop."""

    def __init__(self, cosim: Any) -> None:
        self.lib = library()
        # a proxy: the cosim holds this loop, and a cycle would leave every walked cosim (its
        # pymunk space, its firmware library) to the cyclic garbage collector
        self.cosim = weakref.proxy(cosim)
        m = self.m = ffi.new("ml_loop *")
        robot = cosim.robot
        for field, name in CHIPMUNK_FUNCTIONS.items():
            set_function(m.cp, field, _address(_cp_ffi.addressof(_cp, name)))
        m.space = ffi.cast("void *", _address(robot.space._space))
        for j, body in enumerate(robot.chipmunk_bodies):
            m.bodies[j] = ffi.cast("void *", _address(body))
        for j, knee in enumerate((robot.outer_knee, robot.inner_knee)):
            m.knees[j] = ffi.cast("void *", _address(knee._constraint))
        self._post_solve = address(self.lib.ml_loop_post_solve)
        step_pins, read_uart, _, _ = _entry_points(cosim.fw)
        set_function(m, "fw_step_pins", _function(cosim.fw, step_pins))
        set_function(m, "fw_read_uart", _function(cosim.fw, read_uart))
        self.events_t, self.events_code = np.zeros(EVENT_CAP), np.zeros(EVENT_CAP, dtype=np.int64)
        m.pn.event_t, m.pn.event_code = _doubles(self.events_t), ffi.cast("int64_t *", self.events_code.ctypes.data)
        m.pn.event_cap = EVENT_CAP
        self.uart = ffi.new("uint8_t[]", UART_CAP)
        m.uart, m.uart_cap = self.uart, UART_CAP
        self.rows = np.zeros((ROW_CAP, len(RAW_FIELDS)))
        m.rows, m.row_cap = _doubles(self.rows), ROW_CAP
        self.gas_rows = np.zeros((ROW_CAP, 4))
        m.gas.rows = _doubles(self.gas_rows)
        parts = engine_observers(cosim.observers)
        self.gas_observer: GasObserver | None = parts.get(GasObserver)
        self.dissipation_observer: DissipationObserver | None = parts.get(DissipationObserver)
        # the observers of every step the engine calls back (after the tracker, as Cosim._walk)
        self.step_callbacks = [o.on_step for o in cosim.observers
                               if hasattr(o, "on_step") and o not in parts.values()]
        self.time_space_step = False     # `make bench`: time Chipmunk's own steps (space_step_s)
        self._handlers = [_cp.cpSpaceAddCollisionHandler(robot.space._space, foot, FLOOR_COLLISION_TYPE)
                          for foot in (FOOT_OUTER_COLLISION_TYPE, FOOT_INNER_COLLISION_TYPE)]

    # ---- the Python objects' state in and out ----------------------------------------------
    def load(self, uart_steps: int) -> None:
        """The Python objects' state into the struct (before a run)."""
        c, m = self.cosim, self.m
        r, pn, sens, v = c.robot, c.robot.pneumatics, c.sensors, c.valves
        m.t_s, m.dt_s = r.t_s, c.dt_s
        _put(m.state, r.state)
        _put(m.forces_n, r.foot_forces_n)
        m.max_flexion_rad, m.latch_catch_rad, m.latch_play_rad = r._max_flex, r._catch, r.params.knee.latch_play_rad
        m.muscle_torque_nm, m.chain_torque_nm = r.muscle_torque_nm, r.chain_torque_nm
        m.outer_latched, m.inner_latched = r.outer_latched, r.inner_latched
        mu, c_mu = r.muscle, m.muscle
        for name in ("arm_m", "limit_rad", "stiffness_per_mpa_n_m", "end_stiffness_n_m", "preload_m",
                     "end_damping_n_s_m", "force_zero_mpa"):
            setattr(c_mu, name, getattr(mu, name))
        c_mu.on = r.muscles_on
        ch, c_ch = r.chain, m.chain
        c_ch.stiffness_nm_rad, c_ch.damping_nms_rad, c_ch.half_slack_rad = (
            ch.stiffness_nm_rad, ch.damping_nms_rad, ch.half_slack_rad)
        c_ch.on = r.chain_on
        p = m.pn
        for name in ("supply_mpa", "relief_mpa", "delay_s", "p_front_mpa", "p_back_mpa", "valves",
                     "outer_cylinder_on", "inner_cylinder_on", "fills_front", "fills_back",
                     "latch_strokes_outer", "latch_strokes_inner"):
            setattr(p, name, getattr(pn, name))
        p.gain = pn.gain(c.dt_s)
        p.target_front, p.target_back = pn._target_front, pn._target_back
        _put_edges(p.outer_edges, pn.outer_cylinder.pending)
        _put_edges(p.inner_edges, pn.inner_cylinder.pending)
        p.events = 0
        for s, sw in zip(m.switches, sens.switches):
            s.close_force_n, s.open_force_n = sw.params.close_force_n, sw.params.open_force_n
            s.bounce_s, s.bounce_until_s = sw.bounce_s, sw._bounce_until_s
            s.settled, s.closed = sw.settled, sw.closed
            point(s.levels, sw.levels, 1 if sw.bounce_s > 0.0 else 0)
        enc, e = sens.encoders, m.enc
        e.counts_per_rad, e.ticks = enc._k, enc.ticks_per_step
        _put(e.x, enc._x)
        _put(e.counts, enc.last_counts)
        for j in range(3):
            _put(e.fields[j], enc._fields[j])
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
        self._load_faults()
        self._load_dissipation()

    def _load_dissipation(self) -> None:
        d, account, c = self.m.dissipation, self.dissipation_observer, self.cosim
        d.on = account is not None
        if account is None:
            return
        r = c.robot
        for j, body in enumerate((r.body, r.outer_thigh, r.inner_thigh, r.outer_shank, r.inner_shank)):
            d.mass_kg[j], d.moment_kg_m2[j] = body.mass, body.moment
        d.gravity_m_s2, d.contact_force_n = c.params.physics.gravity_m_s2, account._contact_n
        d.strike_window_steps, d.knee_window_steps = HEEL_STRIKE_WINDOW_STEPS, KNEE_WINDOW_STEPS
        _put(d.totals_j, [account.totals[k] for k in DISSIPATION_KEYS])
        p, q = account._prev, d.prev
        q.body_rad, q.outer_rad, q.inner_rad, q.energy_j, q.chain_energy_j = (
            p.body_rad, p.outer_rad, p.inner_rad, p.energy_j, p.chain_energy_j)
        _put(q.foot_forces_n, p.foot_forces_n)
        _put(q.latched, p.latched)
        d.strike_left, d.knee_left = account._strike_left, account._knee_left

    def _store_dissipation(self) -> None:
        d, account = self.m.dissipation, self.dissipation_observer
        for k, value in zip(DISSIPATION_KEYS, d.totals_j):
            account.totals[k] = value
        q = d.prev
        account._prev = AccountState(q.body_rad, q.outer_rad, q.inner_rad, q.energy_j, q.chain_energy_j,
                                     (q.foot_forces_n[0], q.foot_forces_n[1]),
                                     (bool(q.latched[0]), bool(q.latched[1])))
        account._strike_left, account._knee_left = d.strike_left, d.knee_left
        account.last_events = ((bool(d.struck[0]), bool(d.struck[1])), (bool(d.caught[0]), bool(d.caught[1])))

    def _load_faults(self) -> None:
        fs, faults, c = self.m.faults, self.cosim.faults, self.cosim
        fs.n = 0 if faults is None else len(faults.items)
        fs.levels.need = fs.noise.need = 0
        if faults is None:
            return
        fs.poll_steps, fs.fault_none, fs.state_fault = faults._poll_steps, int(Fault.NONE), int(State.FAULT)
        fs.adc_max_code = c.sensors.gyro.params.adc_max_code
        for cf, f in zip(fs.item, faults.items):
            kind, a = f.spec.kind, f.spec.args
            cf.kind, cf.at_s = FAULT_CODE[kind], f.spec.at_s
            cf.which = (FEET.index(a["foot"]) if "foot" in a else ENCODER_INDEX[a["encoder"]] if "encoder" in a
                        else FAULT_VALVE_BITS[a["valve"]] if "valve" in a else 0)
            cf.value = (faults.gyro_bias_codes(a["rad_s"]) if kind == "gyro-bias"
                        else next((float(a[k]) for k in ("hz", "ms", "p", "mpa_per_s", "j") if k in a), 0.0))
            cf.on, cf.detected = f.on, f.detected_s is not None
            cf.caller_starts = kind == "brownout" and _entry_points(c.fw)[3] is None
            cf.caller_started = f.on
            cf.detected_s = f.detected_s if f.detected_s is not None else 0.0
        fs.frozen_adc_set = faults._frozen_adc is not None
        fs.frozen_adc = faults._frozen_adc if faults._frozen_adc is not None else 0
        for i in range(4):
            fs.enc_frozen[i] = i in faults._enc_level
            fs.enc_level[i] = faults._enc_level.get(i, 0)
        for j, foot in enumerate(FEET):
            fs.last_level_set[j] = foot in faults._last_level
            fs.last_level[j] = faults._last_level.get(foot, 0)
            fs.bounce_until_s[j] = faults._bounce_until.get(foot, -1.0)
        fs.supply_mpa = faults._supply_mpa
        for c_side, draws, need in self._fault_draws():
            point(c_side, draws, need)
        fw = c.fw
        _, _, status, reset = _entry_points(fw)
        set_function(fs, "fw_status", _function(fw, status))
        if reset is not None:
            set_function(fs, "fw_reset", _function(fw, reset))
            self._stored = fw._stored._to_c()      # the block a brown-out resets from (Firmware.reset)
            fs.fw_stored = ffi.cast("void *", C.addressof(self._stored))

    def _fault_draws(self) -> list:
        """(C side, Python side, a step's need) of each fault stream the engine reads."""
        faults, fs = self.cosim.faults, self.m.faults
        kinds = [f.spec.kind for f in faults.items]
        out = []
        if "switch-bounce" in kinds:
            out.append((fs.levels, faults.bounce_levels, kinds.count("switch-bounce")))
        if "encoder-noise" in kinds:
            out.append((fs.noise, faults.noise, kinds.count("encoder-noise") * self.cosim.ticks_per_step))
        return out

    def _start_caller_faults(self) -> None:
        """The faults due in the next step whose start is Python's: the PIC's brown-out."""
        m = self.m
        for cf in m.faults.item[0:m.faults.n]:
            if cf.caller_starts and not cf.caller_started and not cf.on and m.t_s + m.dt_s >= cf.at_s:
                self.cosim.fw.reset()
                cf.caller_started = 1

    def _store_faults(self) -> None:
        fs, faults, c = self.m.faults, self.cosim.faults, self.cosim
        self._sync_faults_on()
        for cf, f in zip(fs.item, faults.items):
            if cf.detected and f.detected_s is None:
                f.detected_s = cf.detected_s
                f.fault_code, f.state_after = Fault(cf.fault_code).name, State(cf.state_after).name
        faults._frozen_adc = fs.frozen_adc if fs.frozen_adc_set else None
        faults._enc_level = {i: fs.enc_level[i] for i in range(4) if fs.enc_frozen[i]}
        for j, foot in enumerate(FEET):
            if fs.last_level_set[j]:
                faults._last_level[foot] = fs.last_level[j]
            if fs.bounce_until_s[j] != -1.0:
                faults._bounce_until[foot] = fs.bounce_until_s[j]
        for c_side, draws, _ in self._fault_draws():
            draws.next = c_side.next
        v = self.m.valves
        faults.force_on, faults.force_off = v.stuck_on, 0xFF & ~v.keep
        c.valves.force(faults.force_on, faults.force_off)

    def _sync_faults_on(self) -> None:
        """Which faults have started, from the engine (the UART's and the chain's act in Python)."""
        for cf, f in zip(self.m.faults.item, self.cosim.faults.items):
            f.on = bool(cf.on)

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
        _put(g.line_gas_kg, gs._line_gas_kg)
        g.stroke_kg_per_pa, g.a, g.c2, g.d, g.s_min = gs._stroke_kg_per_pa, gs._a, gs._c2, gs._d, gs._s_min
        _put(g.drawn_by_valve_kg, gs.drawn_by_valve_kg)
        _put(g.switch_on_counts, gs.switch_on_counts)
        g.valves = gs._valves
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
        _take_edges(p.outer_edges, pn.outer_cylinder.pending)
        _take_edges(p.inner_edges, pn.inner_cylinder.pending)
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
        if c.faults is not None:
            self._store_faults()
        if m.dissipation.on:
            self._store_dissipation()

    def watch(self) -> None:
        """The tracker's watch into the struct (sim/loop/gait.py StepTracker.watch)."""
        m = self.m
        every, fall, stall, last = self.cosim.tracker.watch()
        m.every_step = every or bool(self.step_callbacks)     # a callback: back every step
        m.fall_armed, m.stall_armed, m.last_event_s = fall, stall, last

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
        if c.faults is not None:
            streams += [(c_side, draws) for c_side, draws, _ in self._fault_draws()]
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
        faults = c.faults
        # the UART's faults act on each read's bytes, as the link delivers them
        m.uart_each_read = bool(hooks.wants_uart) or (
            faults is not None and any(f.spec.kind.startswith("uart-") for f in faults.items))
        strikes = len(tracker.heel_strikes)
        saved = [(h.postSolveFunc, h.userData) for h in self._handlers]
        post_solve = _cp_ffi.cast("cpCollisionPostSolveFunc", self._post_solve)
        self.load(every.uart_steps)
        try:
            for h, sink in zip(self._handlers, m.sinks):
                h.postSolveFunc, h.userData = post_solve, _cp_ffi.cast("void *", address(ffi.addressof(sink)))
            # back every 0.1 s for the progress bar, else at the truth chunks only
            period = every.progress_steps if progress is not None else every.chunk_steps
            while m.k < stop.stop_at:
                m.k_limit = min(stop.stop_at, (m.k // period + 1) * period)
                why = run(m)
                data = self._take_uart()
                if why & ML_ERROR:
                    raise RuntimeError(f"more than {ML_MAX_PENDING} valve edges in flight at step {m.k}")
                if why & ML_REFILL:
                    self._hand_over_rows()
                    self._refill()
                    continue
                if why & ML_INSTANT:
                    self._start_caller_faults()
                    continue
                k = m.k
                if why & ML_WATCH:
                    st = m.state
                    c.robot.state = tuple(st)
                    tracker.update(k - 1, m.t_s, m.forces_n[0], m.forces_n[1],
                                   st[BODY_Y] - floor_h(st[BODY_X]), c._foot_x)
                    if self.step_callbacks:                     # the callback slot
                        self._hand_over_rows()                  # the step's row in the trace
                        self.store()
                        for on_step in self.step_callbacks:
                            on_step(c)
                    if len(tracker.heel_strikes) != strikes:
                        strikes = len(tracker.heel_strikes)
                        if hooks.wants_strike:
                            self.store()
                        hooks.on_heel_strike(tracker.heel_strikes[-1])
                        if faults is not None:          # the chain's wear, at the strike
                            self._sync_faults_on()
                            faults.on_heel_strike()
                            m.chain.half_slack_rad = c.robot.chain.half_slack_rad
                        stop.after_strike(k, tracker)
                if data and why & ML_UART and hooks.wants_uart:  # after the strike, as Cosim._walk
                    self.store()        # a live view reads the plant as the frame leaves (host/live_truth.py)
                    hooks.on_uart(data, m.t_s)
                if why & ML_WATCH:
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
        data = ffi.buffer(self.uart, m.uart_len)[:]
        m.uart_len = 0
        faults = self.cosim.faults
        if faults is not None:
            self._sync_faults_on()
            data = faults.uart(data, m.t_s)
            if not data:
                return b""
        self.cosim.uart += data
        return data
