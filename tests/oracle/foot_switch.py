"""A foot switch: closed while the foot's contact normal force holds it down.

The switch closes when the normal force rises above `close_force_n` and opens when it falls
below `open_force_n` (a little hysteresis, as a real lever switch has). After every change the
contacts may bounce for `bounce_s` (the robot's spread, `[spread] switch_bounce_s`:
sim/loop/spread.py): during that time each sample reads a random level from a seeded
generator, then the switch settles. `bounce_s = 0` gives a clean switch and draws nothing.
The levels are drawn `LEVEL_BLOCK` at a time and taken in order (sim/plant/blocks.py): the
same levels single draws would give, in blocks the native loop (sim/native/sensors.c) reads.
"""
from __future__ import annotations

import numpy as np

from maxloop.sim.plant.sensors.foot_switch import FootSwitchParams
from oracle.blocks import Draws

LEVEL_BLOCK = 256


class FootSwitch:
    """One foot switch; `update(force_n, t_s)` once per physics step returns the level."""

    def __init__(self, params: FootSwitchParams, rng: np.random.Generator,
                 closed: bool = False, bounce_s: float = 0.0) -> None:
        if not bounce_s >= 0.0:
            raise ValueError(f"bounce_s must be >= 0, got {bounce_s!r}")
        self.params = params
        self.bounce_s = bounce_s
        self.settled = closed       # the switch's level without bounce
        self.closed = closed        # what the firmware's pin reads
        self._bounce_until_s = -1.0
        self.levels = Draws(lambda n: rng.integers(2, size=n).astype(np.float64), LEVEL_BLOCK)

    def update(self, force_n: float, t_s: float) -> bool:
        p = self.params
        if self.settled:
            if force_n < p.open_force_n:
                self.settled = False
                self._bounce_until_s = t_s + self.bounce_s
        elif force_n > p.close_force_n:
            self.settled = True
            self._bounce_until_s = t_s + self.bounce_s
        if t_s < self._bounce_until_s:
            self.closed = self.levels.take() != 0.0
        else:
            self.closed = self.settled
        return self.closed
