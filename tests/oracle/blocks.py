"""Draws taken one by one, as the oracle's parts take them (the engine reads the same
blocks: sim/plant/blocks.py)."""
from __future__ import annotations

from maxloop.sim.plant.blocks import Draws as _Blocks


class Draws(_Blocks):
    """sim/plant/blocks.py's Draws with `take`: the next draw, a new block when one is used up."""

    def take(self) -> float:
        if self.next >= len(self.block):
            self.extend()
        value = float(self.block[self.next])
        self.next += 1
        return value
