"""Pacing a walk to the wall clock (`maxloop sim --realtime [--speed X]`, docs/live.md).

A Cosim observer: at every drain of the firmware's UART (every 10 ms of simulated time, the
moments the telemetry leaves for a pty, UDP or Foxglove) it sleeps until the wall clock has
caught up with `t_s / speed` since the walk began, so everything downstream arrives at the
robot's own rate. A walk slower than real time is never slowed further; how far it fell
behind is reported (`lag_max_s`).
"""
from __future__ import annotations

import time

from maxloop.core.errors import UserError

MAX_SPEED = 1000.0


def check_speed(speed: float) -> float:
    if not (0 < speed <= MAX_SPEED):
        raise UserError(f"--speed {speed:g} is not a pace", f"give --speed above 0, at most {MAX_SPEED:g} "
                        "(1: real time, 0.5: half speed, 4: four times faster)")
    return speed


class Pacer:
    """Sleeps the walk to the wall clock; an observer of the co-simulation (on_start, on_uart)."""

    def __init__(self, speed: float = 1.0, clock=time.monotonic, sleep=time.sleep) -> None:
        self.speed = check_speed(speed)
        self.clock, self.sleep = clock, sleep
        self.wall0: float | None = None
        self.lag_max_s = 0.0

    def on_start(self, cosim) -> None:
        self.wall0 = self.clock()

    def on_uart(self, data: bytes, t_s: float) -> None:
        if self.wall0 is None:
            self.wall0 = self.clock() - t_s / self.speed
        ahead = self.wall0 + t_s / self.speed - self.clock()
        if ahead > 0:
            self.sleep(ahead)
        else:
            self.lag_max_s = max(self.lag_max_s, -ahead)

    def summary(self, result) -> dict:
        return {"realtime": {"speed": self.speed, "lag_max_s": round(self.lag_max_s, 4)}}
