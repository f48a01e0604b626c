"""The walk in the engine (sim/native/): the struct the plant allocated (sim/plant/robot.py)
given the loop's part (the firmware's entry points, the rows, the UART, the watch), and
`Cosim.run`'s loop, which one C call walks many steps of: force elements, pneumatics,
pymunk's own Chipmunk step, sensors, the faults' filter, the firmware's fast ticks (the run's
host library or the PIC image), valves, the truth row, the UART and the accounts
(docs/architecture.md, "The native loop"). It comes back to Python only when Python has
something to do:

- the gait tracker (`StepTracker.watch`): a foot's contact changed, the hip may be low enough
  for a fall, a stall's time has come, or one foot stands alone (then every step);
- the progress bar and the truth chunks (every 0.1 s), the stop rule's last step;
- a block of random numbers used up (gyro noise, switch bounce, valve delays, the faults':
  drawn in Python from the streams that own them), or a buffer full;
- UART bytes, if an observer wants each read as it comes (`on_uart`);
- an observer of every step (`on_step`, the callback slot): then after every step.

The state stays in the struct: the Python objects read it through views, before, during
(an observer) and after a run. The oracle of the whole walk is tests/oracle/walk.py, the
Python loop over the per-step oracles (tests/test_loop_native.py: the same bits).
"""
from __future__ import annotations

import ctypes as C
import weakref
from typing import Any, Callable

import numpy as np

from maxloop.core.errors import UserError
from maxloop.firmware.firmware import Firmware
from maxloop.firmware.pic import PicFirmware
from maxloop.firmware.signals import VALVES
from maxloop.sim.loop.trace import CHUNK_ROWS, RAW_FIELDS
from maxloop.sim.plant.dissipation import DissipationObserver
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.engine import (ML_ERROR, ML_INSTANT, ML_MAX_LATCH_EDGES, ML_MAX_PENDING, ML_MAX_TICKS, ML_REFILL, ML_UART,
                                      ML_WATCH, UART_CAP, ffi, point, set_function)
from maxloop.sim.plant.robot import BODY_X, BODY_Y

VALVE_BITS = len(VALVES)     # a step delays at most one edge per valve bit
ROW_CAP = CHUNK_ROWS         # a truth chunk's rows: handed over at the chunk, or when full


def _doubles(array: np.ndarray):
    """A C pointer to a float64 array's data (which the caller keeps alive)."""
    return ffi.cast("double *", array.ctypes.data)


# The firmware behind the engine's function pointers (native.h ml_loop fw_step_pins,
# fw_read_uart; ml_faults fw_status, fw_reset): the host library's entry points, or the gpsim
# shim's for the PIC image (host/pil/pil_shim.h: the same signatures). The PIC's reset (a
# brown-out) needs its EEPROM and timing set up: the engine returns before the step it is due
# in and Python resets it (the firmware does not run in the plant's part of the step).
ENTRY_POINTS = ((Firmware, ("ml_step_pins", "ml_read_uart", "ml_status", "ml_reset")),
                (PicFirmware, ("pil_step_pins", "pil_read_uart", "pil_status", None)))


def _entry_points(fw: Any) -> tuple[str, str, str, str | None]:
    names = next((names for kind, names in ENTRY_POINTS if isinstance(fw, kind)), None)
    if names is None:
        raise UserError(f"the firmware {type(fw).__name__} is neither the host library nor the PIC image: "
                        "the engine walks only those", "give Cosim firmware=Firmware() (the default) "
                        "or the PIC image (maxloop.firmware.pic.firmware_for)")
    return names


def _function(fw: Any, name: str) -> int:
    """The address of one of the firmware library's functions."""
    return C.cast(getattr(fw._lib, name), C.c_void_p).value


def engine_observers(observers: list) -> dict[type, Any]:
    """The observers whose step the engine walks: the gas and the dissipation account (one of
    each a walk, sim/plant/energy.py, dissipation.py)."""
    parts: dict[type, Any] = {}
    for o in observers:
        for part in (GasObserver, DissipationObserver):
            if isinstance(o, part):
                if part in parts:
                    raise UserError(f"two {part.__name__}s in one walk: the engine keeps one account of each",
                                    f"give the walk one {part.__name__} (walk again for another)")
                parts[part] = o
    return parts


class NativeLoop:
    """One cosim's loop part of the engine's struct and buffers; `walk` is Cosim.run's loop."""

    def __init__(self, cosim: Any) -> None:
        # a proxy: the cosim holds this loop, and a cycle would leave every walked cosim (its
        # pymunk space, its firmware library) to the cyclic garbage collector
        self.cosim = weakref.proxy(cosim)
        robot = cosim.robot
        self.lib, m = robot.lib, robot.m
        self.m = m
        if cosim.ticks_per_step > ML_MAX_TICKS:
            raise UserError(f"{cosim.ticks_per_step} firmware fast ticks a physics step: the engine takes "
                            f"at most {ML_MAX_TICKS}", "choose a shorter [physics] step_s")
        # each valve bit has at most one edge a step in flight for at most jitter_s / dt_s steps
        if VALVE_BITS * (cosim.loop.spread.valve_jitter_s / cosim.dt_s + 2) > ML_MAX_PENDING:
            raise UserError(f"[spread] valve_jitter_s = {cosim.loop.spread.valve_jitter_s} s holds more valve "
                            f"edges in flight than the engine's {ML_MAX_PENDING}",
                            "choose a smaller valve_jitter_s or a longer physics step")
        # a latch valve changes at most once a step: delay / dt + 1 edges in flight to its cylinder
        delay_s = robot.pneumatics.delay_s
        if delay_s / cosim.dt_s + 2 > ML_MAX_LATCH_EDGES:
            raise UserError(f"[latch] cylinder_delay_s = {delay_s} s holds more valve edges in flight "
                            f"than the engine's {ML_MAX_LATCH_EDGES}",
                            "choose a shorter cylinder_delay_s or a longer physics step")
        fw = cosim.fw
        step_pins, read_uart, status, reset = _entry_points(fw)
        set_function(m, "fw_step_pins", _function(fw, step_pins))
        set_function(m, "fw_read_uart", _function(fw, read_uart))
        m.dt_s = cosim.dt_s
        robot.pneumatics.use_step(cosim.dt_s)
        self.uart = ffi.new("uint8_t[]", UART_CAP)
        m.uart, m.uart_cap = self.uart, UART_CAP
        self.rows = np.zeros((ROW_CAP, len(RAW_FIELDS)))
        m.rows, m.row_cap = _doubles(self.rows), ROW_CAP
        self.gas_rows = np.zeros((ROW_CAP, 4))
        m.gas.rows = _doubles(self.gas_rows)
        gp = cosim.loop.gait
        m.contact_force_n, m.fall_hip_height_m = gp.contact_force_n, gp.fall_hip_height_m
        m.stall_timeout_s, m.floor_top_m = gp.stall_timeout_s, max(cosim.floor.y_m)
        fs = m.faults
        set_function(fs, "fw_status", _function(fw, status))
        if reset is not None:
            set_function(fs, "fw_reset", _function(fw, reset))
        self._reset = reset
        self.time_space_step = False     # `make bench`: time Chipmunk's own steps (space_step_s)

    def start_faults(self) -> None:
        """The faults' firmware side: which starts are the caller's, the block a reset reads."""
        faults, fs = self.cosim.faults, self.m.faults
        for f in faults.items:
            f._c.caller_starts = f.spec.kind == "brownout" and self._reset is None
        if self._reset is not None:
            self._stored = self.cosim.fw._stored._to_c()      # the block a brown-out resets from (Firmware.reset)
            fs.fw_stored = ffi.cast("void *", C.addressof(self._stored))

    def watch(self) -> None:
        """The tracker's watch into the struct (sim/loop/gait.py StepTracker.watch)."""
        m = self.m
        every, fall, stall, last = self.cosim.tracker.watch()
        m.every_step = every or bool(self.step_callbacks)     # a callback: back every step
        m.fall_armed, m.stall_armed, m.last_event_s = fall, stall, last

    def _refill(self) -> None:
        """A new block for each stream whose C side is short of a step's draws; events drained."""
        c, m = self.cosim, self.m
        c.robot.pneumatics.drain()
        streams = [(m.gyro.noise, c.sensors.gyro.noise)]
        streams += [(s.levels, sw.levels) for s, sw in zip(m.switches, c.sensors.switches)]
        if c.valves.jitter is not None:
            streams.append((m.valves.delays, c.valves.jitter.delays))
        if c.faults is not None:
            streams += [(c_side, draws) for c_side, draws, _ in c.faults.draws(c.ticks_per_step)]
        for c_side, draws in streams:
            if c_side.n - c_side.next < c_side.need:
                draws.next = c_side.next
                draws.extend()
                point(c_side, draws, c_side.need)

    def _start_caller_faults(self) -> None:
        """The faults due in the next step whose start is Python's: the PIC's brown-out."""
        m = self.m
        for cf in m.faults.item[0:m.faults.n]:
            if cf.caller_starts and not cf.caller_started and not cf.on and m.t_s + m.dt_s >= cf.at_s:
                self.cosim.fw.reset()
                cf.caller_started = 1

    @property
    def space_step_s(self) -> float:
        """Time (monotonic clock) in Chipmunk's own steps so far, while `time_space_step` was on."""
        return self.m.space_step_s

    # ---- the walk ----------------------------------------------------------------------------
    def walk(self, stop, every, hooks, progress: Callable[[float, int], None] | None) -> int:
        """Cosim.run's loop; returns the last step's number."""
        c, m, run = self.cosim, self.m, self.lib.ml_loop_run
        tracker, floor_h = c.tracker, c.floor_height.height
        faults = c.faults
        parts = engine_observers(c.observers)
        self.gas_observer = parts.get(GasObserver) if m.gas.on else None
        # the observers of every step the engine calls back (after the tracker)
        self.step_callbacks = [o.on_step for o in c.observers if hasattr(o, "on_step")]
        # the UART's faults act on each read's bytes, as the link delivers them
        m.uart_each_read = bool(hooks.wants_uart) or (
            faults is not None and any(f.spec.kind.startswith("uart-") for f in faults.items))
        m.uart_steps, m.time_space_step = every.uart_steps, self.time_space_step
        m.in_contact[0], m.in_contact[1] = tracker.in_contact
        self.watch()
        strikes = len(tracker.heel_strikes)
        try:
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
                    tracker.update(k - 1, m.t_s, m.forces_n[0], m.forces_n[1],
                                   st[BODY_Y] - floor_h(st[BODY_X]), c._foot_x)
                    if self.step_callbacks:                     # the callback slot
                        self._hand_over_rows()                  # the step's row in the trace
                        for on_step in self.step_callbacks:
                            on_step(c)
                    if len(tracker.heel_strikes) != strikes:
                        strikes = len(tracker.heel_strikes)
                        hooks.on_heel_strike(tracker.heel_strikes[-1])
                        if faults is not None:          # the chain's wear, at the strike
                            faults.on_heel_strike()
                        stop.after_strike(k, tracker)
                if data and why & ML_UART and hooks.wants_uart:  # after the strike
                    hooks.on_uart(data, m.t_s)          # a live view reads the plant as the frame leaves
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
            self._hand_over_rows()            # an interrupted walk keeps every step it took
            self._take_uart()
            c.robot.pneumatics.drain()
        return m.k

    def _hand_over_rows(self) -> None:
        """The rows walked since the last call to the truth recorder (and the gas account)."""
        m = self.m
        if m.n_rows:
            self.cosim.truth.append_block(self.rows[:m.n_rows].copy())
            if self.gas_observer is not None:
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
            data = faults.uart(data, m.t_s)
            if not data:
                return b""
        self.cosim.uart += data
        return data
