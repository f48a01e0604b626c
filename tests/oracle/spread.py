"""The oracle of the engine's valve jitter (sim/native/valves.c): sim/loop/spread.py's
ValveJitter as the Python loop delayed the valve edges, step by step."""
from __future__ import annotations

import numpy as np

from maxloop.sim.loop.spread import DELAY_BLOCK
from oracle.blocks import Draws


class ValveJitter:
    """The valve byte as the solenoids deliver it: every edge of every bit of the commanded
    byte arrives `delay` physics steps later, delay uniform in 0..`jitter_s`, rounded to a step.
    Edges of one bit keep their order (a later edge never overtakes an earlier one)."""

    def __init__(self, jitter_s: float, dt_s: float, rng: np.random.Generator, initial: int) -> None:
        max_steps = jitter_s / dt_s
        # each edge's delay in steps, DELAY_BLOCK draws at a time (the native loop reads the blocks)
        self.delays = Draws(lambda n: rng.uniform(0.0, max_steps, n), DELAY_BLOCK)
        self.commanded = self.delivered = initial
        self._pending: list[tuple[int, int, int]] = []   # (due step, bit mask, level 0/mask)
        self._last_due: dict[int, int] = {}

    def delivered_at(self, commanded: int, k: int) -> int:
        """The byte the plant gets at physics step k while the firmware commands `commanded`."""
        changed = commanded ^ self.commanded
        if changed:
            self.commanded = commanded
            bit = 1
            while changed >= bit:
                if changed & bit:
                    due = k + int(round(self.delays.take()))
                    due = max(due, self._last_due.get(bit, due))
                    self._last_due[bit] = due
                    self._pending.append((due, bit, commanded & bit))
                bit <<= 1
        if self._pending:
            keep = []
            for due, bit, level in self._pending:
                if due <= k:
                    self.delivered = (self.delivered & ~bit) | level
                else:
                    keep.append((due, bit, level))
            self._pending = keep
        return self.delivered
