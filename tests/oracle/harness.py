"""The oracle of the engine's harness (sim/native/loop.c `read_sensors`, valves.c): the
sensors read after each plant step and the firmware's valves applied, as the Python loop
wired them (sim/loop/harness.py)."""
from __future__ import annotations

import numpy as np

from maxloop.firmware.firmware import IN_INNER, IN_OUTER, IN_START, State
from maxloop.sim.loop.config import LoopConfig
from oracle.encoder import QuadratureEncoders
from oracle.foot_switch import FootSwitch
from oracle.gyro import Gyro
from oracle.robot import Robot
from oracle.spread import ValveJitter

_IDLE = int(State.IDLE)


class Sensors:
    """The sensors of Max on its plant, seeded: noise of the gyro and of each switch's bounce
    (`rngs`: the run's streams, sim/loop/spread.py)."""

    def __init__(self, robot: Robot, loop: LoopConfig, ticks_per_step: int,
                 rngs: dict[str, np.random.Generator], start_steps: int) -> None:
        sens, bounce_s = loop.sensors, loop.spread.switch_bounce_s
        self.robot = robot
        self.encoders = QuadratureEncoders(sens.encoder, ticks_per_step, robot.joint_angles_rad())
        self.gyro = Gyro(sens.gyro, rngs["gyro"])
        self.switches = (FootSwitch(sens.foot_switch, rngs["outer_switch"], bounce_s=bounce_s),
                         FootSwitch(sens.foot_switch, rngs["inner_switch"], bounce_s=bounce_s))
        self.start_steps = start_steps
        self.counts = self.encoders.last_counts          # the ideal counts at the last read
        self.forces = robot.foot_normal_force_n()        # (outer, inner) N at the last read
        # bound once: the hot loop calls read() every physics step
        self._forces, self._angles, self._rate = (robot.foot_normal_force_n, robot.joint_angles_rad,
                                                  robot.body_rate_rad_s)
        self._outer, self._inner = (s.update for s in self.switches)
        self._pins, self._gyro = self.encoders.pins_bytes, self.gyro.update

    def read(self, k: int) -> tuple[int, bytes, int]:
        """(switch byte, encoder pin bytes, ADC code) after plant step k (1-based)."""
        t = self.robot.t_s
        self.forces = f_outer, f_inner = self._forces()
        inputs = ((IN_OUTER if self._outer(f_outer, t) else 0)
                  | (IN_INNER if self._inner(f_inner, t) else 0)
                  | (IN_START if k <= self.start_steps else 0))
        pins = self._pins(self._angles())
        self.counts = self.encoders.last_counts
        return inputs, pins, self._gyro(self._rate())


class Valves:
    """The valve byte the plant gets: the firmware's, masked, once it has left IDLE or the
    launch is over, each edge delayed by the solenoids' `jitter` if there is one
    (sim/loop/spread.py). `applied` is what the plant has now."""

    def __init__(self, robot: Robot, mask: int, initial: int, start_steps: int,
                 jitter: ValveJitter | None = None) -> None:
        self.robot, self.mask, self.start_steps = robot, mask, start_steps
        self.applied = initial
        self._on, self._keep = 0, 0xFF         # a stuck valve (sim/loop/faults.py): forced bits
        self.jitter = jitter
        self._jitter = jitter.delivered_at if jitter is not None else None

    def force(self, stuck_open: int, stuck_shut: int) -> None:
        """Valves stuck open or shut from now on, whatever the firmware commands."""
        self._on, self._keep = stuck_open, 0xFF & ~stuck_shut

    def apply(self, status: int, k: int) -> int:
        if (status >> 8) & 0xFF != _IDLE or k > self.start_steps:
            commanded = status & self.mask
            if self._jitter is not None:
                commanded = self._jitter(commanded, k)
            new = (commanded | self._on) & self._keep
            if new != self.applied:
                self.applied = new
                self.robot.set_valves(new)
        return self.applied
