"""The robot's harness: which sensor feeds which firmware input, which valve bit drives the
plant, and when the walk is over. The co-simulation (sim/loop/cosim.py) wires these parts.

- `Sensors`: after each plant step, the firmware's inputs: the switch byte (OUTER and INNER
  foot switches, START held for the launch), one encoder pin byte per fast tick, the gyro's
  ADC code;
- `Valves`: the firmware's valve byte (masked) to the plant, once the operator has let go of
  the robot (until then the plant keeps its initial valves).

The engine reads the sensors and applies the valves every step (sim/native/loop.c,
valves.c; their oracle: tests/oracle/harness.py); these classes set them up and read them.
- `StopRule`: the step budget, the step target, and a fall or a stall (plus a settling time).
"""
from __future__ import annotations

import numpy as np

from maxloop.firmware.firmware import State
from maxloop.sim.loop.config import LoopConfig
from maxloop.sim.loop.gait import StepTracker
from maxloop.sim.loop.spread import ValveJitter
from maxloop.sim.plant.robot import Robot
from maxloop.sim.plant.sensors import FootSwitch, Gyro, QuadratureEncoders

_IDLE = int(State.IDLE)


class Sensors:
    """The sensors of Max on its plant, seeded: noise of the gyro and of each switch's bounce
    (`rngs`: the run's streams, sim/loop/spread.py), written into the plant's engine struct."""

    def __init__(self, robot: Robot, loop: LoopConfig, ticks_per_step: int,
                 rngs: dict[str, np.random.Generator], start_steps: int) -> None:
        sens, bounce_s = loop.sensors, loop.spread.switch_bounce_s
        m = robot.m
        self.robot = robot
        self.encoders = QuadratureEncoders(sens.encoder, ticks_per_step, robot.joint_angles_rad(), m.enc)
        self.gyro = Gyro(sens.gyro, rngs["gyro"], m.gyro)
        self.switches = (FootSwitch(sens.foot_switch, rngs["outer_switch"], m.switches[0], bounce_s=bounce_s),
                         FootSwitch(sens.foot_switch, rngs["inner_switch"], m.switches[1], bounce_s=bounce_s))
        self.start_steps = m.start_steps = start_steps

    @property
    def counts(self) -> list[int]:
        """The ideal joint counts at the last read."""
        return self.encoders.last_counts

    @property
    def forces(self) -> tuple[float, float]:
        """(outer, inner) N at the last read."""
        return self.robot.foot_forces_n


class Valves:
    """The valve byte the plant gets: the firmware's, masked, once it has left IDLE or the
    launch is over, each edge delayed by the solenoids' `jitter` if there is one
    (sim/loop/spread.py). Written into the plant's engine struct; `applied` is what the plant
    has now."""

    def __init__(self, robot: Robot, mask: int, initial: int, start_steps: int,
                 jitter: ValveJitter | None = None) -> None:
        self.robot, self.start_steps = robot, start_steps
        self._c = v = robot.m.valves
        v.mask, v.applied, v.stuck_on, v.keep = mask, initial, 0, 0xFF
        v.start_steps, v.idle_state = start_steps, _IDLE
        self.jitter = jitter
        v.jitter_on = jitter is not None
        if jitter is not None:
            jitter.place(v)

    applied = property(lambda self: int(self._c.applied), doc="the valve byte the plant has now")

    @property
    def mask(self) -> int:
        return int(self._c.mask)

    @mask.setter
    def mask(self, mask: int) -> None:
        self._c.mask = mask

    def force(self, stuck_open: int, stuck_shut: int) -> None:
        """Valves stuck open or shut from now on, whatever the firmware commands."""
        self._c.stuck_on, self._c.keep = stuck_open, 0xFF & ~stuck_shut


class StopRule:
    """Walk until `max_steps` complete steps, a fall or a stall (plus `settle_s` to show it),
    or `max_time_s`. `k` counts physics steps since the cosim was made."""

    def __init__(self, k0: int, dt_s: float, max_time_s: float, max_steps: int | None,
                 settle_s: float) -> None:
        self.n_max = k0 + int(round(max_time_s / dt_s))
        self.stop_at = self.n_max
        self.target_steps = max_steps if max_steps is not None else 1 << 62
        self.settle_steps = int(round(settle_s / dt_s))

    def after_strike(self, k: int, tracker: StepTracker) -> None:
        if tracker.steps >= self.target_steps and self.stop_at > k:
            self.stop_at = k

    def check(self, k: int, tracker: StepTracker) -> None:
        if self.stop_at == self.n_max and (tracker.fall_index is not None
                                           or tracker.stopped_s is not None):
            self.stop_at = min(self.n_max, k + self.settle_steps)
