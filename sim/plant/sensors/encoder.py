"""Incremental quadrature encoders: joint angles -> A/B pin levels at every firmware fast tick.

An encoder of `counts_per_rev` counts (4x counting: every edge of A and of B is one count)
turns a joint angle into an integer count, `floor(angle * counts_per_rev / 2 pi)`, and the
count into the two channel levels by its value modulo 4:

    count mod 4 :   0    1    2    3
    A B         :  0 0  1 0  1 1  0 1      (A leads B while the angle increases)

Between two physics steps the angle is interpolated linearly at the firmware's fast ticks, so a
joint that moves by at most one count per tick shows every edge; one that moves further within
a tick changes A and B together, which the firmware rightly counts as a missed edge.

The pin byte of the firmware holds encoder i on bits 2i (A) and 2i+1 (B). The 2-D model has
three joints for four encoders: the left and right outer knee encoders see the same joint.

Incremental encoders know no absolute angle: the firmware counts from 0 at its reset, when
the pins read 00. The model places each encoder's code wheel so that it reads 00 at the
starting pose (phase = count - initial count), so the firmware's count equals the plant's
count since the start, and `zero_rad` (the starting angle rounded down to a count) turns a
decoded count back into an angle within one count of the truth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from maxloop.core.config import between

TWO_PI = 2.0 * math.pi

# (A, B) levels as a 2-bit field, A in the low bit, indexed by count mod 4.
QUADRATURE_AB: tuple[int, int, int, int] = (0b00, 0b01, 0b11, 0b10)

# Which joint encoder i (pin-byte bits 2i, 2i+1: hip, inner knee, left and right outer knee;
# docs/architecture.md "Encoders") sees: 0 hip interleg, 1 inner knee, 2 outer knee.
ENCODER_JOINT: tuple[int, ...] = (0, 1, 2, 2)


@dataclass(frozen=True)
class EncoderParams:
    """Resolution of the four joint encoders (all alike on Max)."""

    # after 4x counting; the firmware counts in 16 bits and sees one edge per fast tick
    counts_per_rev: int = between(4, 65536)

    @property
    def counts_per_rad(self) -> float:
        return self.counts_per_rev / TWO_PI


def angle_to_count(angle_rad: float, params: EncoderParams) -> int:
    """The count an ideal encoder shows at this angle (zero count at zero angle)."""
    return math.floor(angle_rad * params.counts_per_rad)


class QuadratureEncoders:
    """The four encoders of Max: the code wheels placed at the starting pose and written into
    the engine's `ml_encoders` (`c_side`), the counts read back. The engine makes the
    `ticks_per_step` pin bytes of every physics step (sim/native/sensors.c; its oracle:
    tests/oracle/encoder.py)."""

    def __init__(self, params: EncoderParams, ticks_per_step: int,
                 angles_rad: tuple[float, float, float], c_side) -> None:
        if ticks_per_step < 1:
            raise ValueError(f"ticks_per_step must be >= 1, got {ticks_per_step}")
        self.params = params
        self.ticks_per_step = ticks_per_step
        self._k = params.counts_per_rad
        self._c = c = c_side
        x = [a * self._k for a in angles_rad]  # real-valued counts at the start
        self.initial_counts: tuple[int, int, int] = tuple(math.floor(v) for v in x)  # type: ignore[assignment]
        c.counts_per_rad, c.ticks = self._k, ticks_per_step
        c.x[0:3], c.counts[0:3] = x, list(self.initial_counts)
        # Field of each joint in the pin byte, indexed by its count mod 4 and giving the A/B
        # levels of (count - initial count) mod 4; the outer-knee joint drives two encoders,
        # so its field covers both of them.
        fields = [[0] * 4 for _ in range(3)]
        for shift, joint in enumerate(ENCODER_JOINT):
            origin = self.initial_counts[joint]
            for phase in range(4):
                fields[joint][phase] |= QUADRATURE_AB[(phase - origin) & 3] << (2 * shift)
        for j in range(3):
            c.fields[j][0:4] = fields[j]

    @property
    def zero_rad(self) -> tuple[float, float, float]:
        """The angle each joint's count 0 stands for (hip, inner knee, outer knee)."""
        return tuple(c / self._k for c in self.initial_counts)  # type: ignore[return-value]

    @property
    def last_counts(self) -> list[int]:
        """The ideal joint counts at the end of the last step (hip, inner knee, outer knee)."""
        return list(self._c.counts)

    @property
    def counts(self) -> tuple[int, int, int]:
        return tuple(self._c.counts)  # type: ignore[return-value]
