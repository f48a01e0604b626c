"""Numbers kept in blocks: random draws drawn ahead a block at a time (`Draws`), which the
engine reads from C (sim/plant/engine.py `point`), and rows gathered as whole blocks or one
by one (`Rows`), which the engine hands over in blocks (sim/loop/native.py).
"""
from __future__ import annotations

from typing import Callable

import numpy as np


class Draws:
    """One random stream's draws, `size` at a time (`draw(size)`: a float64 array), taken in
    order (by the engine, which says how far it got in `next`). The numbers taken are the
    stream's whatever the block size or the moment a block is drawn: numpy draws a block value
    by value (tests/test_loop_native.py checks it for the draws used here)."""

    def __init__(self, draw: Callable[[int], np.ndarray], size: int) -> None:
        self._draw, self._size = draw, size
        self.block = np.zeros(0)     # the current block (the engine reads it)
        self.next = 0                # the next one to take

    @property
    def left(self) -> int:
        return len(self.block) - self.next

    def extend(self) -> None:
        """A new block: the numbers not yet taken, then `size` more."""
        fresh = self._draw(self._size)
        self.block = np.concatenate((self.block[self.next:], fresh)) if self.left else fresh
        self.next = 0


class Rows:
    """Rows of `width` numbers, appended one at a time (`append`: the list's own, bound once
    for a hot loop) or as (rows, width) arrays (`append_block`), in order; `take` returns all
    of them as one float64 array and starts over."""

    def __init__(self, width: int) -> None:
        self.width = width
        self._one_by_one: list[tuple] = []
        self.append = self._one_by_one.append
        self._blocks: list[np.ndarray] = []
        self._in_blocks = 0

    def __len__(self) -> int:
        return self._in_blocks + len(self._one_by_one)

    def append_block(self, raw: np.ndarray) -> None:
        self._close_block()
        self._blocks.append(raw)
        self._in_blocks += len(raw)

    def take(self) -> np.ndarray:
        self._close_block()
        blocks = self._blocks
        out = (blocks[0] if len(blocks) == 1 else np.concatenate(blocks) if blocks
               else np.zeros((0, self.width)))
        self._blocks, self._in_blocks = [], 0
        return out

    def _close_block(self) -> None:
        if self._one_by_one:
            self._blocks.append(np.array(self._one_by_one, dtype=np.float64).reshape(-1, self.width))
            self._in_blocks += len(self._one_by_one)
            self._one_by_one.clear()          # the same list: `append` stays bound to it
