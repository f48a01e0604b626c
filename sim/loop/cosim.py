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
seeded sensor noise (and a seeded floor, if one is chosen).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
from pymunk._chipmunk_cffi import lib as _cp

from core.errors import UserError
from binding.firmware import IN_INNER, IN_OUTER, IN_START, Firmware, State
from sim.plant.floor import Floor
from sim.loop.gait import GaitResult, StepTracker, analyse
from sim.loop.launch import initial_state
from sim.loop.config import LoopConfig
from sim.plant.params import MaxParams
from sim.plant.pneumatics import ALL_VALVES
from sim.plant.robot import Robot
from sim.plant.sensors import FootSwitch, Gyro, QuadratureEncoders
from sim.loop.trace import FloorHeight, FootGeometry, TruthRecorder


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


class Cosim:
    """One robot, one firmware, their sensors, run in lockstep."""

    def __init__(self, params: MaxParams, loop: LoopConfig, *, seed: int = 0,
                 launch: str = "push", floor: Floor | None = None,
                 firmware: Firmware | None = None, firmware_params: dict | None = None,
                 valve_mask: int = ALL_VALVES, observers: list | None = None) -> None:
        self.params, self.loop, self.seed, self.launch = params, loop, seed, launch
        self.dt_s = params.physics.step_s
        if not 0.0 < self.dt_s <= 1e-3:
            raise UserError(f"{params.source}: [physics] step_s = {self.dt_s} is not in (0, 1 ms]",
                            "use a physics step of at most 0.001 s")
        self.floor = floor if floor is not None else Floor.level()
        try:
            start = initial_state(params, launch)
        except ValueError as err:
            raise UserError(str(err), "use --launch push or --launch standing") from None
        self.robot = Robot(params, self.floor, start)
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
        sens = loop.sensors
        gyro_rng, outer_rng, inner_rng = (np.random.default_rng(s) for s in
                                          np.random.SeedSequence(seed).spawn(3))
        self.encoders = QuadratureEncoders(sens.encoder, self.ticks_per_step,
                                           self.robot.joint_angles_rad())
        self.gyro = Gyro(sens.gyro, gyro_rng)
        self.switches = (FootSwitch(sens.foot_switch, outer_rng),
                         FootSwitch(sens.foot_switch, inner_rng))
        self.floor_height = FloorHeight(self.floor.x_m, self.floor.y_m)
        self.truth = TruthRecorder(self.floor_height, FootGeometry.of(params),
                                   self.encoders.initial_counts,
                                   1.0 / self.fw.control_tick_hz)
        self.tracker = StepTracker(loop.gait)
        self.observers = list(observers or [])
        self.uart = bytearray()
        self.valves = start.valves & ALL_VALVES     # applied to the plant
        self.fw_valves = 0
        self.fw_state = int(State.IDLE)
        self.t_s = 0.0
        self.steps_run = 0

    # ---- the run ------------------------------------------------------------------------
    def run(self, *, max_time_s: float, max_steps: int | None = None,
            progress: Callable[[float, int], None] | None = None) -> RunResult:
        """Walk until `max_steps` complete steps, a fall (plus `settle_after_fall_s`), the
        walker stopping, or `max_time_s` of simulated time."""
        robot, fw, enc, gyro = self.robot, self.fw, self.encoders, self.gyro
        sw_outer, sw_inner = self.switches
        tracker, record = self.tracker, self.truth.append
        floor_h = self.floor_height.height
        # The truth record reads the bodies through Chipmunk's own accessors (as Robot.step
        # does): a pymunk property builds a Python object per read, these do not.
        get_a, get_w, get_p = _cp.cpBodyGetAngle, _cp.cpBodyGetAngularVelocity, _cp.cpBodyGetPosition
        p_body, p_outer, p_inner, p_outer_shank, p_inner_shank = robot.chipmunk_bodies
        pn = robot.pneumatics
        dt, n_ticks, mask = self.dt_s, self.ticks_per_step, self.valve_mask
        # One C call per physics step, without run_pins's argument checks (docs/sim.md).
        step_pins = fw.step_pins_raw
        pins_bytes = enc.pins_bytes
        joint_angles, body_rate = robot.joint_angles_rad, robot.body_rate_rad_s
        foot_forces = robot.foot_normal_force_n
        foot_x = self._foot_x
        uart_every = max(1, int(round(self.loop.cosim.uart_read_every_s / dt)))
        start_steps = max(1, int(round(self.loop.cosim.start_press_s / dt)))
        settle_steps = int(round(self.loop.cosim.settle_after_fall_s / dt))
        progress_every = max(1, int(round(0.1 / dt)))
        on_step = [o.on_step for o in self.observers if hasattr(o, "on_step")]
        on_uart = [o.on_uart for o in self.observers if hasattr(o, "on_uart")]
        on_strike = [o.on_heel_strike for o in self.observers if hasattr(o, "on_heel_strike")]
        if self.steps_run == 0:
            for o in self.observers:
                if hasattr(o, "on_start"):
                    o.on_start(self)
        target_steps = max_steps if max_steps is not None else 1 << 62
        k = self.steps_run
        n_max = k + int(round(max_time_s / dt))
        valves, fw_state, fw_valves = self.valves, self.fw_state, self.fw_valves
        idle = int(State.IDLE)
        strikes_seen = len(tracker.heel_strikes)
        stop_at = n_max
        wall0, cpu0 = time.perf_counter(), time.thread_time()
        while k < stop_at:
            # plant
            robot.step(dt)
            k += 1
            t = robot.t_s
            # sensors
            angles = joint_angles()
            f_outer, f_inner = foot_forces()
            inputs = ((IN_OUTER if sw_outer.update(f_outer, t) else 0)
                      | (IN_INNER if sw_inner.update(f_inner, t) else 0)
                      | (IN_START if k <= start_steps else 0))
            rate = body_rate()
            adc = gyro.update(rate)
            # firmware: the step's fast ticks in one call
            status = step_pins(pins_bytes(angles), n_ticks, inputs, adc)
            fw_valves = status & 0xFF
            fw_state = (status >> 8) & 0xFF
            # valves back to the plant (the operator holds the robot until the launch)
            if fw_state != idle or k > start_steps:
                new_valves = fw_valves & mask
                if new_valves != valves:
                    valves = new_valves
                    robot.set_valves(valves)
            # ground truth and the online step tracker
            hip, ok, ik = get_p(p_body), get_p(p_outer_shank), get_p(p_inner_shank)
            c = enc.last_counts
            record((t, hip.x, hip.y, angles[0], angles[1], angles[2], get_a(p_body),
                    get_a(p_outer), rate, get_w(p_outer), get_w(p_inner), ok.x, ok.y, ik.x, ik.y,
                    f_outer, f_inner, pn.p_front_mpa, pn.p_back_mpa, robot.outer_latched,
                    robot.inner_latched, valves, fw_valves, inputs, adc, c[0], c[1], c[2],
                    fw_state))
            tracker.update(k - 1, t, f_outer, f_inner, hip.y - floor_h(hip.x), foot_x)
            for cb in on_step:
                cb(self)
            if len(tracker.heel_strikes) != strikes_seen:
                strikes_seen = len(tracker.heel_strikes)
                for cb in on_strike:
                    cb(self, tracker.heel_strikes[-1])
                if tracker.steps >= target_steps and stop_at > k:
                    stop_at = k
            if k % uart_every == 0:
                data = fw.read_uart()
                if data:
                    self.uart += data
                    for cb in on_uart:
                        cb(data, t)
            if stop_at == n_max and (tracker.fall_index is not None
                                     or tracker.stopped_s is not None):
                stop_at = min(n_max, k + settle_steps)
            if progress is not None and k % progress_every == 0:
                progress(t, tracker.steps)
        wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
        fw.refresh_status()
        data = fw.read_uart()
        if data:
            self.uart += data
            for cb in on_uart:
                cb(data, robot.t_s)
        self.valves, self.fw_state, self.fw_valves = valves, fw_state, fw_valves
        sim_s = (k - self.steps_run) * dt
        self.steps_run = k
        self.t_s = robot.t_s
        if progress is not None:
            progress(robot.t_s, tracker.steps)
        truth = self.truth.columns()
        for o in self.observers:        # columns an observer adds (the gas account)
            if hasattr(o, "truth_columns"):
                truth.update(o.truth_columns())
        # the online tracker has seen every row of the trace: the analysis reuses its events
        gait = analyse(truth, self.loop.gait, tracker=self.tracker)
        return RunResult(truth=truth, uart=bytes(self.uart), gait=gait, meta=self.meta(),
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
