"""A foot switch: closed while the foot's contact normal force holds it down.

The switch closes when the normal force rises above `close_force_n` and opens when it falls
below `open_force_n` (a little hysteresis, as a real lever switch has). After every change the
contacts may bounce for `bounce_s` (the robot's spread, `[spread] switch_bounce_s`:
sim/loop/spread.py): during that time each sample reads a random level from a seeded
generator, then the switch settles. `bounce_s = 0` gives a clean switch and draws nothing.
The levels are drawn `LEVEL_BLOCK` at a time and taken in order (sim/plant/blocks.py): the
same levels single draws would give, in blocks the engine (sim/native/sensors.c) reads.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maxloop.core.config import nonneg, positive
from maxloop.sim.plant.blocks import Draws
from maxloop.sim.plant.engine import point

LEVEL_BLOCK = 256


@dataclass(frozen=True)
class FootSwitchParams:
    close_force_n: float = positive()
    open_force_n: float = nonneg()


class FootSwitch:
    """One foot switch: its parameters and bounce levels written into the engine's
    `ml_switch` (`c_side`), its level read back (`closed`, `settled`). The engine updates it
    every physics step (sim/native/sensors.c; its oracle: tests/oracle/foot_switch.py)."""

    def __init__(self, params: FootSwitchParams, rng: np.random.Generator, c_side,
                 closed: bool = False, bounce_s: float = 0.0) -> None:
        if not bounce_s >= 0.0:
            raise ValueError(f"bounce_s must be >= 0, got {bounce_s!r}")
        self.params = params
        self.bounce_s = bounce_s
        self._c = c = c_side
        c.close_force_n, c.open_force_n, c.bounce_s = params.close_force_n, params.open_force_n, bounce_s
        c.settled = c.closed = closed
        c.bounce_until_s = -1.0
        self.levels = Draws(lambda n: rng.integers(2, size=n).astype(np.float64), LEVEL_BLOCK)
        point(c.levels, self.levels, 1 if bounce_s > 0.0 else 0)

    settled = property(lambda self: bool(self._c.settled), doc="the switch's level without bounce")
    closed = property(lambda self: bool(self._c.closed), doc="what the firmware's pin reads")
