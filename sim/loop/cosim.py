"""The lockstep co-simulation: the real firmware walking the pymunk Max.

One physics step of `[physics] step_s` (at most 1 ms), wired like this:

    robot.step(dt)                                  plant: force elements + pymunk
        |-- joint angles ---> encoders ----------> pin byte per fast tick  --+
        |-- body rate ------> gyro + ADC --------> ADC code                --+--> firmware:
        |-- foot forces ----> foot switches -----> OUTER/INNER bits        --+    fast ticks of
        '-- (START button, held at the launch) --> START bit               --+    the same dt
    robot.set_valves(firmware valves & valve_mask)  <------------------------------'

so the firmware sees every input of a step before deciding the valves of the next one, and
runs `fast_tick_hz * dt` fast ticks (with its 1 kHz control ticks among them) per step: its
time is the plant's time. The whole firmware side of a step is one C call. Until the
firmware leaves IDLE (the operator still holds the robot) the plant keeps the valves of its
initial state. Identical seed and parameters give identical runs: the only randomness is the
seeded sensor noise, the seeded robot's spread (launch, switch bounce, valve timing, floor
micro-roughness, the knee as built: sim/loop/spread.py, `[spread]`) and a seeded floor, if one is chosen.

Every walk runs in the engine (sim/native/, sim/loop/native.py), whose struct holds the walk's
state from the moment the Cosim is built: the plant, sensors, valves, faults and accounts
here set it up and read it back. The firmware is the host library or the PIC image, behind
the engine's function pointers. The diagram's oracle, the same loop in Python over the
per-step oracles, is tests/oracle/walk.py (the same bits: tests/test_loop_native.py).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from maxloop.core.errors import UserError
from maxloop.firmware.firmware import Firmware, State
from maxloop.sim.plant.floor import Floor
from maxloop.sim.loop.faults import Faults, FaultSpec
from maxloop.sim.loop.gait import GaitResult, StepTracker, analyse
from maxloop.sim.loop.harness import Sensors, StopRule, Valves
from maxloop.sim.loop.launch import initial_state
from maxloop.sim.loop.native import NativeLoop
from maxloop.sim.loop.config import LoopConfig
from maxloop.sim.loop.spread import ValveJitter, launch_rates, plant_as_built, streams
from maxloop.sim.plant.params import MaxParams
from maxloop.sim.plant.state import InitialState
from maxloop.sim.plant.pneumatics import ALL_VALVES
from maxloop.sim.plant.robot import Robot
from maxloop.sim.loop.trace import CHUNK_ROWS, TRUTH_DIR_NAME, TruthRecorder
from maxloop.sim.plant.floor import FloorHeight
from maxloop.sim.plant.geometry import FootGeometry


class Observer(Protocol):
    """Something that watches the run (gas accounting, a telemetry pty...). Optional hooks:
    `on_start(cosim)`, `on_step(cosim)` (every physics step: keep it cheap),
    `on_uart(data: bytes, t_s: float)`, `on_heel_strike(cosim, strike)`,
    `summary(result) -> dict` merged into summary.json, and `truth_columns() -> dict` of
    arrays (one value per physics step, named in sim/loop/trace.py) added to the truth trace."""


@dataclass
class RunResult:
    truth: dict[str, np.ndarray]
    uart: bytes
    gait: GaitResult
    meta: dict
    wall_s: float          # wall-clock time of the loop
    sim_s: float
    observers: list = field(default_factory=list)
    cpu_s: float = 0.0     # CPU time of the loop's thread (on one core; the load of others aside)

    @property
    def speed_x_real_time(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    @property
    def speed_x_real_time_cpu(self) -> float:
        return self.sim_s / self.cpu_s if self.cpu_s > 0 else float("inf")


class _Hooks:
    """The observers' optional hooks, looked up once per run."""

    def __init__(self, observers: list, cosim: "Cosim") -> None:
        if cosim.steps_run == 0:
            for o in observers:
                if hasattr(o, "on_start"):
                    o.on_start(cosim)
        self._cosim = cosim
        self._uart = [o.on_uart for o in observers if hasattr(o, "on_uart")]
        self._strike = [o.on_heel_strike for o in observers if hasattr(o, "on_heel_strike")]
        self.wants_uart, self.wants_strike = bool(self._uart), bool(self._strike)

    def on_uart(self, data: bytes, t_s: float) -> None:
        for cb in self._uart:
            cb(data, t_s)

    def on_heel_strike(self, strike) -> None:
        for cb in self._strike:
            cb(self._cosim, strike)


class _Every:
    """How many physics steps between the loop's periodic chores."""

    def __init__(self, dt_s: float, uart_read_every_s: float) -> None:
        self.uart_steps = max(1, int(round(uart_read_every_s / dt_s)))
        self.progress_steps = max(1, int(round(0.1 / dt_s)))     # the progress bar: 0.1 s
        self.chunk_steps = CHUNK_ROWS // self.progress_steps * self.progress_steps  # a truth chunk


class Cosim:
    """One robot, one firmware, their sensors, run in lockstep."""

    def __init__(self, params: MaxParams, loop: LoopConfig, *, seed: int = 0,
                 launch: str = "push", floor: Floor | None = None,
                 firmware: Firmware | None = None, firmware_params: dict | None = None,
                 valve_mask: int = ALL_VALVES, observers: list | None = None,
                 truth_dir: Path | None = None, faults: tuple[FaultSpec, ...] = (),
                 initial: InitialState | None = None) -> None:
        """`truth_dir`: stream the truth trace to `truth_dir/truth/` and the UART bytes to
        `truth_dir/telemetry.bin` as the walk goes, a chunk at least every 0.5 s of wall time
        (memory stays flat at any length; a kill loses at most the last chunk); without it
        both stay in memory. `faults`:
        injected as the walk goes (sim/loop/faults.py). `initial`: start from this state
        instead of the `launch` of the parameter file. `firmware`: the host library (by
        default) or the PIC image (binding/pic.py); another firmware object is a UserError."""
        self.params, self.loop, self.seed, self.launch = params, loop, seed, launch
        self.dt_s = params.physics.step_s
        if not 0.0 < self.dt_s <= 1e-3:
            raise UserError(f"{params.source}: [physics] step_s = {self.dt_s} is not in (0, 1 ms]",
                            "use a physics step of at most 0.001 s")
        spread, rngs = loop.spread, streams(seed)
        self.floor = floor if floor is not None else Floor.level()
        if spread.floor_roughness_m > 0:
            self.floor = self.floor.roughened(rngs["floor"], spread.floor_roughness_m,
                                              spread.floor_spacing_m)
        try:
            start = initial if initial is not None else initial_state(
                params, launch, launch_rates(rngs["launch"], spread.launch_rate_rad_s)
                if spread.launch_rate_rad_s > 0 else (0.0, 0.0))
        except ValueError as err:
            raise UserError(str(err), "use --launch push or --launch standing") from None
        self.initial = start                         # the state the plant starts from
        self.robot = Robot(plant_as_built(params, spread, rngs["knee"]), self.floor, start)
        self.fw = firmware if firmware is not None else Firmware()
        if firmware_params:
            self.fw.set_params(**firmware_params)
        self.fw.reset()
        ticks = self.fw.fast_tick_hz * self.dt_s
        self.ticks_per_step = int(round(ticks))
        if abs(ticks - self.ticks_per_step) > 1e-6 or self.ticks_per_step < 1:
            raise UserError(
                f"physics step {self.dt_s} s is not a whole number of firmware fast ticks "
                f"({self.fw.fast_tick_hz} Hz)",
                f"choose [physics] step_s as a multiple of {1 / self.fw.fast_tick_hz:g} s")
        self.valve_mask = valve_mask & ALL_VALVES
        start_steps = max(1, int(round(loop.cosim.start_press_s / self.dt_s)))
        self.sensors = Sensors(self.robot, loop, self.ticks_per_step, rngs, start_steps)
        self.encoders, self.gyro, self.switches = (self.sensors.encoders, self.sensors.gyro,
                                                   self.sensors.switches)
        jitter = (ValveJitter(spread.valve_jitter_s, self.dt_s, rngs["valve"], start.valves & self.valve_mask)
                  if spread.valve_jitter_s > 0 else None)
        self.valves = Valves(self.robot, self.valve_mask, start.valves & ALL_VALVES, start_steps, jitter)
        self.floor_height = FloorHeight(self.floor.x_m, self.floor.y_m)
        self.observers = list(observers or [])
        self.truth = TruthRecorder(
            self.floor_height, FootGeometry.of(params), self.encoders.initial_counts,
            1.0 / self.fw.control_tick_hz,
            parts_dir=truth_dir / TRUTH_DIR_NAME if truth_dir is not None else None,
            drains=tuple(o.drain_truth_columns for o in self.observers
                         if hasattr(o, "drain_truth_columns")),
            on_chunk=self._stream_uart if truth_dir is not None else None)
        self.tracker = StepTracker(loop.gait)
        self.robot.m.status = int(State.IDLE) << 8   # the firmware's last (state << 8 | valves)
        self._native = NativeLoop(self)             # the engine's loop part (a bad firmware: UserError)
        self.faults = Faults(tuple(faults), self, seed) if faults else None
        if self.faults is not None:
            self._native.start_faults()
        self.uart = bytearray()
        self._uart_file = open(truth_dir / "telemetry.bin", "wb", buffering=0) if truth_dir else None
        self._uart_streamed = 0
        self.t_s = 0.0
        self.steps_run = 0

    @property
    def status(self) -> int:
        """The firmware's last status word (state << 8 | valves), as the engine read it."""
        return int(self.robot.m.status)

    # ---- the run ------------------------------------------------------------------------
    def run(self, *, max_time_s: float, max_steps: int | None = None,
            progress: Callable[[float, int], None] | None = None) -> RunResult:
        """Walk until `max_steps` complete steps, a fall (plus `settle_after_fall_s`), the
        walker stopping, or `max_time_s` of simulated time."""
        hooks = _Hooks(self.observers, self)
        stop = StopRule(self.steps_run, self.dt_s, max_time_s, max_steps, self.loop.cosim.settle_after_fall_s)
        every = _Every(self.dt_s, self.loop.cosim.uart_read_every_s)
        wall0, cpu0 = time.perf_counter(), time.thread_time()
        k = self._native.walk(stop, every, hooks, progress)
        return self._finish(k, hooks, progress, time.perf_counter() - wall0, time.thread_time() - cpu0)

    def native_loop(self) -> NativeLoop:
        """This cosim's loop part of the engine (its buffers; `make bench` times Chipmunk in it)."""
        return self._native

    def _stream_uart(self) -> None:
        """The UART bytes since the last chunk, appended to the run's telemetry.bin."""
        if self._uart_file is not None and len(self.uart) > self._uart_streamed:
            self._uart_file.write(self.uart[self._uart_streamed:])
            self._uart_streamed = len(self.uart)

    def _read_uart(self, hooks: "_Hooks") -> None:
        data = self.fw.read_uart()
        if data and self.faults is not None:
            data = self.faults.uart(data, self.robot.t_s)
        if data:
            self.uart += data
            hooks.on_uart(data, self.robot.t_s)

    def _finish(self, k: int, hooks: "_Hooks", progress, wall: float, cpu: float) -> RunResult:
        self.fw.refresh_status()
        self._read_uart(hooks)
        sim_s = (k - self.steps_run) * self.dt_s
        self.steps_run = k
        self.t_s = self.robot.t_s
        if progress is not None:
            progress(self.robot.t_s, self.tracker.steps)
        truth = self.truth.columns()
        # the online tracker has seen every row of the trace: the analysis reuses its events
        gait = analyse(truth, self.loop.gait, tracker=self.tracker)
        meta = self.meta()
        if self.faults is not None:
            meta["faults"] = self.faults.report()
        return RunResult(truth=truth, uart=bytes(self.uart), gait=gait, meta=meta,
                         wall_s=wall, sim_s=sim_s, observers=self.observers, cpu_s=cpu)

    def _foot_x(self) -> tuple[float, float]:
        (ox, _), (ix, _) = self.robot.foot_points()
        return ox, ix

    def meta(self) -> dict:
        """What a reader of the run needs besides the trace (run.json)."""
        out = self.fw.outputs()
        return {
            "seed": self.seed,
            "launch": self.launch,
            "floor": self.floor.name,
            "spread": self.loop.spread.as_dict(),
            "physics_step_s": self.dt_s,
            "fast_tick_hz": self.fw.fast_tick_hz,
            "control_tick_hz": self.fw.control_tick_hz,
            "firmware_version": self.fw.firmware_version,
            "firmware_params": dict(vars(self.fw.params)),
            "valve_mask": self.valve_mask,
            "encoder_counts_per_rev": self.loop.sensors.encoder.counts_per_rev,
            "encoder_zero_rad": dict(zip(("hip", "inner_knee", "outer_knee"),
                                         self.encoders.zero_rad)),
            "gyro": dict(vars(self.loop.sensors.gyro)),
            "firmware_end": {
                "state": out.state.name, "fault": out.fault.name, "step_count": out.step_count,
                "encoder_counts": list(out.encoder_counts),
                "encoder_errors": list(out.encoder_errors),
                "tick_ms": out.tick_ms,
            },
            "params_source": self.loop.source,
        }
