"""The oracle walk: the closed loop of sim/loop/cosim.py's diagram in Python, one physics step a
turn, over the per-step oracles of this directory (the plant, the sensors, the valves and
their jitter, the faults, the gas and dissipation accounts) and the host library's firmware.
It was `Cosim._walk`, the Python loop, until the engine took over every walk (issue 22); it
is kept as the reference the engine must match to the bit (tests/test_loop_native.py).

    walk = OracleWalk(params, loop, seed=0)
    result = walk.run(max_time_s=4.0)    # truth columns, UART bytes, heel strikes

The set-up is Cosim's (the same streams of the same seed, the same launch, floor and
firmware parameters); the truth recorder and the gait tracker are the product's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from maxloop.firmware.firmware import Firmware, State
from maxloop.sim.loop.config import LoopConfig
from maxloop.sim.loop.faults import FaultSpec
from maxloop.sim.loop.gait import StepTracker
from maxloop.sim.loop.harness import StopRule
from maxloop.sim.loop.launch import initial_state
from maxloop.sim.loop.spread import launch_rates, plant_as_built, streams
from maxloop.sim.loop.trace import CHUNK_ROWS, TruthRecorder
from maxloop.sim.plant.floor import Floor, FloorHeight
from maxloop.sim.plant.geometry import FootGeometry
from maxloop.sim.plant.params import MaxParams
from maxloop.sim.plant.pneumatics import ALL_VALVES
from maxloop.sim.plant.robot import BODY_X, BODY_Y
from oracle.faults import Faults
from oracle.harness import Sensors, Valves
from oracle.robot import Robot
from oracle.spread import ValveJitter


@dataclass
class OracleResult:
    truth: dict[str, np.ndarray]
    uart: bytes
    heel_strikes: list
    status: int


class OracleWalk:
    """One robot, the firmware (the host library's, or the PIC image), their sensors, stepped
    in Python."""

    def __init__(self, params: MaxParams, loop: LoopConfig, *, seed: int = 0, launch: str = "push",
                 floor: Floor | None = None, valve_mask: int = ALL_VALVES,
                 faults: tuple[FaultSpec, ...] = (), observers: list | None = None,
                 firmware: Any = None) -> None:
        self.params, self.loop, self.dt_s = params, loop, params.physics.step_s
        spread, rngs = loop.spread, streams(seed)
        self.floor = floor if floor is not None else Floor.level()
        if spread.floor_roughness_m > 0:
            self.floor = self.floor.roughened(rngs["floor"], spread.floor_roughness_m, spread.floor_spacing_m)
        start = initial_state(params, launch, launch_rates(rngs["launch"], spread.launch_rate_rad_s)
                              if spread.launch_rate_rad_s > 0 else (0.0, 0.0))
        self.robot = Robot(plant_as_built(params, spread, rngs["knee"]), self.floor, start)
        self.fw = firmware if firmware is not None else Firmware()
        self.fw.reset()
        self.ticks_per_step = int(round(self.fw.fast_tick_hz * self.dt_s))
        mask = valve_mask & ALL_VALVES
        start_steps = max(1, int(round(loop.cosim.start_press_s / self.dt_s)))
        self.sensors = Sensors(self.robot, loop, self.ticks_per_step, rngs, start_steps)
        jitter = (ValveJitter(spread.valve_jitter_s, self.dt_s, rngs["valve"], start.valves & mask)
                  if spread.valve_jitter_s > 0 else None)
        self.valves = Valves(self.robot, mask, start.valves & ALL_VALVES, start_steps, jitter)
        self.floor_height = FloorHeight(self.floor.x_m, self.floor.y_m)
        self.observers = list(observers or [])
        self.truth = TruthRecorder(self.floor_height, FootGeometry.of(params),
                                   self.sensors.encoders.initial_counts, 1.0 / self.fw.control_tick_hz,
                                   drains=tuple(o.drain_truth_columns for o in self.observers
                                                if hasattr(o, "drain_truth_columns")))
        self.tracker = StepTracker(loop.gait)
        self.faults = Faults(tuple(faults), self, seed) if faults else None
        self.uart = bytearray()
        self.status = int(State.IDLE) << 8

    def _foot_x(self) -> tuple[float, float]:
        (ox, _), (ix, _) = self.robot.foot_points()
        return ox, ix

    def run(self, *, max_time_s: float, max_steps: int | None = None) -> OracleResult:
        """Walk as Cosim.run does (the same stop rule), in Python."""
        for o in self.observers:
            if hasattr(o, "on_start"):
                o.on_start(self)
        stop = StopRule(0, self.dt_s, max_time_s, max_steps, self.loop.cosim.settle_after_fall_s)
        uart_steps = max(1, int(round(self.loop.cosim.uart_read_every_s / self.dt_s)))
        plant, sensors, valves, fw_step = self.robot, self.sensors, self.valves, self.fw.step_pins_raw
        record, tracker, floor_h, n_ticks = self.truth.append, self.tracker, self.floor_height.height, self.ticks_per_step
        faults, observers = self.faults, self.observers
        k, dt, status, strikes = 0, self.dt_s, self.status, 0
        while k < stop.stop_at:
            k += 1
            state = plant.step(dt)                                   # plant: force elements + pymunk
            if faults is not None:
                faults.tick(k, plant.t_s)                            # faults due now act
            inputs, pins, adc = sensors.read(k)                      # sensors -> firmware inputs
            if faults is not None:
                inputs, pins, adc = faults.inputs(plant.t_s, inputs, pins, adc)
            status = fw_step(pins, n_ticks, inputs, adc)             # firmware: the step's fast ticks
            applied = valves.apply(status, k)                        # its valves back to the plant
            c = sensors.counts
            record(plant.truth_row() + (applied, status & 0xFF, inputs, adc,   # the truth row
                                        c[0], c[1], c[2], (status >> 8) & 0xFF))
            f_outer, f_inner = sensors.forces                        # the online gait tracker
            tracker.update(k - 1, plant.t_s, f_outer, f_inner, state[BODY_Y] - floor_h(state[BODY_X]), self._foot_x)
            for o in observers:
                if hasattr(o, "on_step"):
                    o.on_step(self)
            if len(tracker.heel_strikes) != strikes:
                strikes = len(tracker.heel_strikes)
                for o in observers:
                    if hasattr(o, "on_heel_strike"):
                        o.on_heel_strike(self, tracker.heel_strikes[-1])
                if faults is not None:
                    faults.on_heel_strike()
                stop.after_strike(k, tracker)
            if k % uart_steps == 0:
                self._read_uart()
            stop.check(k, tracker)
            if k % CHUNK_ROWS == 0:
                self.truth.flush()
        self.status = status
        self.fw.refresh_status()
        self._read_uart()
        return OracleResult(self.truth.columns(), bytes(self.uart), list(tracker.heel_strikes), status)

    def _read_uart(self) -> None:
        data = self.fw.read_uart()
        if data and self.faults is not None:
            data = self.faults.uart(data, self.robot.t_s)
        if data:
            self.uart += data
            for o in self.observers:
                if hasattr(o, "on_uart"):
                    o.on_uart(data, self.robot.t_s)
