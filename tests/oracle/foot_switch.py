"""The oracle of the engine's foot switches (sim/native/sensors.c), as the Python loop updated
them (the model: sim/plant/sensors/foot_switch.py's module text)."""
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
