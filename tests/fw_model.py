"""An independent model of the firmware, written from docs/firmware.md and docs/telemetry.md
alone (not from the C): what the property test (tests/test_fw_properties.py) compares the
host library with, control tick by control tick.

It models what the documents promise: the quadrature decoders at the fast tick ("Encoders"),
debouncing, the controller's states, launch, strikes and their plausibility ("Strikes"),
latch pulses, faults, the valve switch-on counters, the parameter block's refusal and flags
("Parameters"), the gyro mean ("Gyro") and each frame's fields ("Field semantics"). The UART
timing is not modelled: a frame may be dropped only while the transmitter is held, and the
test checks the sequence and flag rules around the drops instead.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

OUTER, INNER, START = 1, 2, 4
FRONT, BACK, LATCH_OUTER, LATCH_INNER = 1, 2, 4, 8
IDLE, LAUNCH, INNER_STANCE, OUTER_STANCE, FAULT = range(5)
NO_FAULT, NO_HEEL_STRIKE, SWITCHES_STUCK, CHATTER = range(4)
FLAG_REFUSED, FLAG_DEFAULTS, FLAG_OVERFLOW = 1, 2, 4
FAST_PER_CONTROL = 10
FRAME_PERIOD = 20
# s = (B << 1) | A; the forward sequence 0, 1, 3, 2: the position of s in it
_GRAY_POS = np.array([0, 1, 3, 2])


def param_ok(value: int, low: int, high: int, power_of_two: bool) -> bool:
    return low <= value <= high and (not power_of_two or (value & (value - 1)) == 0)


@dataclass
class Snapshot:
    """The outputs after one control tick (the frame of that tick carries these)."""

    tick_ms: int
    counts: tuple[int, ...]
    errors: tuple[int, ...]
    inputs: int
    valves: int
    state: int
    fault: int
    step_count: int
    switch_ons: tuple[int, ...]
    param_flags: int
    gyro_x16: int | None = None       # set on frame ticks


@dataclass
class FirmwareModel:
    """docs/firmware.md as a program. `params` is a dict of the parameter table's names."""

    params: dict[str, int]
    specs: dict[str, tuple[int, int, bool]]           # name -> (low, high, power_of_two)
    tick_ms: int = 0
    # encoders
    pos: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.int64))
    counts: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.int64))
    errors: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.int64))
    fast_in_tick: int = 0
    # switches
    level: int = 0
    differ: list[int] = field(default_factory=lambda: [0, 0, 0])
    raw: int = 0
    # controller
    state: int = IDLE
    fault: int = NO_FAULT
    muscles: int = 0
    latch_outer: int = 0
    latch_inner: int = 0
    timer: int = 0
    both_closed: int = 0
    chatter: int = 0
    launch_stance: bool = False        # from the launch to the first accepted strike
    hip_ref: int = 0
    steps: int = 0
    # valves
    valves: int = 0
    switch_ons: list[int] = field(default_factory=lambda: [0, 0, 0, 0])
    # params flags
    param_flags: int = 0
    # gyro
    gyro_sum: int = 0
    gyro_count: int = 0
    gyro_n: int = 16

    def __post_init__(self) -> None:
        self.gyro_n = self.params["gyro_avg_samples"]

    # ---- parameters ---------------------------------------------------------------------
    def set_params(self, new: dict[str, int]) -> bool:
        """A live change: validated whole before it is copied (docs/firmware.md)."""
        if all(param_ok(new[n], *self.specs[n]) for n in self.specs):
            self.params = dict(new)
            self.param_flags &= ~FLAG_DEFAULTS
            return True
        self.param_flags |= FLAG_REFUSED
        return False

    # ---- encoders: one pin byte per fast tick ------------------------------------------
    def fast_ticks(self, pins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Decode a run of pin bytes, one per fast tick: the counts (wrapped to 16 bits) and
        error counters after each fast tick, both (n, 4)."""
        p = pins.astype(np.int64)
        counts = np.empty((len(p), 4), dtype=np.int64)
        errors = np.empty((len(p), 4), dtype=np.int64)
        for i in range(4):
            g = _GRAY_POS[(p >> (2 * i)) & 3]
            prev = np.concatenate([[self.pos[i]], g[:-1]])
            d = (g - prev) % 4           # 1 forward, 3 backward, 2 both channels: missed
            counts[:, i] = self.counts[i] + np.cumsum(np.where(d == 1, 1, np.where(d == 3, -1, 0)))
            errors[:, i] = np.minimum(255, self.errors[i] + np.cumsum(d == 2))
        if len(p):
            self.pos = _GRAY_POS[(p[-1] >> (2 * np.arange(4))) & 3]
            self.counts, self.errors = counts[-1].copy(), errors[-1].copy()
        return self._wrap(counts), errors

    # ---- one control tick ---------------------------------------------------------------
    def control_tick(self, inputs: int, adc: int, counts: np.ndarray,
                     errors: np.ndarray) -> Snapshot:
        """One control tick; `counts`, `errors`: the decoders' after this tick's fast ticks
        (fast_ticks), read by the controller (the hip count) and sent in a frame."""
        hip_count = int(counts[0])
        self.tick_ms += 1
        prm = self.params
        raw = inputs & (OUTER | INNER | START)
        self.raw = raw
        before = self.level
        for bit in range(3):
            mask = 1 << bit
            if (raw ^ self.level) & mask:
                self.differ[bit] += 1
                if self.differ[bit] >= prm["debounce_ms"]:
                    self.level ^= mask
                    self.differ[bit] = 0
            else:
                self.differ[bit] = 0
        rising = self.level & ~before
        self._controller(rising, hip_count)
        valves = self.muscles | (LATCH_OUTER if self.latch_outer else 0) | (
            LATCH_INNER if self.latch_inner else 0)
        for bit in range(4):
            if valves & ~self.valves & (1 << bit):
                self.switch_ons[bit] = (self.switch_ons[bit] + 1) & 0xFF
        self.valves = valves
        # gyro: the last gyro_n codes of the 20-tick period, the frame's tick included
        ticks_left = FRAME_PERIOD - (self.tick_ms - 1) % FRAME_PERIOD
        if ticks_left <= self.gyro_n:
            self.gyro_sum += adc
            self.gyro_count += 1
        snap = Snapshot(self.tick_ms, tuple(int(c) for c in counts),
                        tuple(int(e) for e in errors),
                        self.level | ((raw & (OUTER | INNER)) << 4), valves, self.state,
                        self.fault, self.steps & 0xFFFF, tuple(self.switch_ons),
                        self.param_flags)
        if self.tick_ms % FRAME_PERIOD == 0:
            snap.gyro_x16 = self.gyro_sum * 16 // self.gyro_count if self.gyro_count else 0
            self.gyro_sum = self.gyro_count = 0
            self.gyro_n = prm["gyro_avg_samples"]
        return snap

    @staticmethod
    def _wrap(c: np.ndarray) -> np.ndarray:
        return (c + 0x8000) % 0x10000 - 0x8000

    def _safe(self, state: int, fault: int) -> None:
        self.state, self.fault = state, fault
        self.muscles = self.latch_outer = self.latch_inner = 0
        self.timer = self.both_closed = self.chatter = 0
        self.launch_stance = False

    def _strike_action(self, stance: int) -> None:
        """The heel-strike action making `stance` the stance leg (SPEC "Control")."""
        pulse = self.params["latch_pulse_ms"]
        if stance == INNER_STANCE:
            self.muscles, self.latch_outer, self.latch_inner = FRONT, pulse, 0
        else:
            self.muscles, self.latch_inner, self.latch_outer = BACK, pulse, 0
        self.state, self.timer, self.chatter = stance, 0, 0
        self.launch_stance = False

    def _controller(self, rising: int, hip: int) -> None:
        prm = self.params
        # a pulse is on for latch_pulse_ms ticks, its strike's tick included
        self.latch_outer = max(0, self.latch_outer - 1)
        self.latch_inner = max(0, self.latch_inner - 1)
        launch = False
        if self.state == IDLE:
            if rising & START:
                self.state, self.timer = LAUNCH, 0
                launch = prm["launch_delay_ms"] == 0
        elif self.state == LAUNCH:
            if rising & START:
                self._safe(IDLE, NO_FAULT)
            else:
                self.timer += 1
                launch = self.timer >= prm["launch_delay_ms"]
        elif self.state in (INNER_STANCE, OUTER_STANCE):
            if rising & START:
                self._safe(IDLE, NO_FAULT)
                return
            self.timer += 1
            if rising & (OUTER | INNER):
                if self.timer < prm["min_stance_ms"] and not self.launch_stance:
                    self.chatter += 1
                    if self.chatter >= prm["chatter_edges"]:
                        self._safe(FAULT, CHATTER)
                        return
                else:
                    swing_foot = OUTER if self.state == INNER_STANCE else INNER
                    if rising & swing_foot:
                        sign = 1 if swing_foot == OUTER else -1
                        swing = ((hip - self.hip_ref) * sign + 0x8000) % 0x10000 - 0x8000
                        need = prm["strike_hip_counts"]
                        if need == 0 or swing >= need or self.launch_stance:
                            self.hip_ref = hip
                            self._strike_action(OUTER_STANCE if swing_foot == OUTER
                                                else INNER_STANCE)
                            self.steps += 1
            if self.timer >= prm["step_timeout_ms"]:
                self._safe(FAULT, NO_HEEL_STRIKE)
                return
            if self.level & (OUTER | INNER) == OUTER | INNER:
                self.both_closed += 1
                if self.both_closed >= prm["double_support_max_ms"]:
                    self._safe(FAULT, SWITCHES_STUCK)
            else:
                self.both_closed = 0
        else:  # FAULT
            if rising & START:
                self._safe(IDLE, NO_FAULT)
        if launch:
            self.hip_ref = hip
            self._strike_action(OUTER_STANCE if self.level & (OUTER | INNER) == OUTER
                                else INNER_STANCE)
            self.launch_stance = True       # no stance to time, no swing to measure yet
            self.both_closed = 0
