"""The oracle of a knee-latch cylinder (sim/native/pneumatics.c valve_edge, cylinder_step):
it follows its valve `delay_s` later, every edge of it.

The valve fills or vents the cylinder through its line; the piston moves a transport delay
after the valve's edge. A pulse shorter than the delay is still a pulse, only late: the
release it carries happens `delay_s` after the valve opened and lasts as long as the valve
was open (before this model a valve edge that came back within the delay cancelled the stroke,
and at a delay equal to the firmware's `latch_pulse_ms` every release was lost).

`pending` holds the edges in flight, oldest first, as (due time s, level). The valve changes
at most once a physics step, so at most delay_s / dt_s + 1 edges are in flight; the cylinder
takes at most one edge a step (sim/native/pneumatics.c does the same, in the same order).
"""
from __future__ import annotations

from collections import deque


class CylinderDelay:
    def __init__(self, delay_s: float, on: bool) -> None:
        self.delay_s = delay_s
        self.on = on                                    # pressurised: latch released
        self.pending: deque[tuple[float, bool]] = deque()

    def valve_edge(self, level: bool, t_s: float) -> None:
        """The valve changed to `level` at t_s: the cylinder follows at t_s + delay_s."""
        self.pending.append((t_s + self.delay_s, level))

    def step(self, t_end_s: float) -> bool:
        """Advance to t_end_s; True if the cylinder changed (then `on` is its new state)."""
        if self.pending and t_end_s >= self.pending[0][0]:
            _, level = self.pending.popleft()
            if level != self.on:
                self.on = level
                return True
        return False
