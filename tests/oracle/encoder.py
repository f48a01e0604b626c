"""The oracle of the engine's quadrature encoders (sim/native/sensors.c): joint angles to the
A/B pin levels of every firmware fast tick, as the Python loop computed them (the model:
sim/plant/sensors/encoder.py's module text)."""
from __future__ import annotations

import math
import numpy as np

from maxloop.sim.plant.sensors.encoder import ENCODER_JOINT, QUADRATURE_AB, EncoderParams


class QuadratureEncoders:
    """The four encoders of Max, producing one pin byte per firmware fast tick.

    `pins_bytes(angles)` is called once per physics step with the joint angles at the end of
    the step; it returns `ticks_per_step` pin bytes (a `bytes` object, which ctypes hands to C
    as a pointer), the last one at the step's end. `pins(angles)` gives the same as a numpy
    uint8 array.
    """

    def __init__(self, params: EncoderParams, ticks_per_step: int,
                 angles_rad: tuple[float, float, float]) -> None:
        if ticks_per_step < 1:
            raise ValueError(f"ticks_per_step must be >= 1, got {ticks_per_step}")
        self.params = params
        self.ticks_per_step = ticks_per_step
        self._k = params.counts_per_rad
        self._x = [a * self._k for a in angles_rad]  # real-valued counts at the last step
        self.last_counts = [math.floor(x) for x in self._x]
        self.initial_counts: tuple[int, int, int] = tuple(self.last_counts)  # type: ignore[assignment]
        # Field of each joint in the pin byte, indexed by its count mod 4 and giving the A/B
        # levels of (count - initial count) mod 4; the outer-knee joint drives two encoders,
        # so its field covers both of them.
        self._fields = [[0] * 4 for _ in range(3)]
        for shift, joint in enumerate(ENCODER_JOINT):
            origin = self.initial_counts[joint]
            for phase in range(4):
                ab = QUADRATURE_AB[(phase - origin) & 3]
                self._fields[joint][phase] |= ab << (2 * shift)
        # One pin byte repeated for a whole step, per byte value: a step in which no count
        # changes (most of them) costs a lookup.
        self._byte = [bytes([b]) for b in range(256)]
        self._constant = [bytes([b]) * ticks_per_step for b in range(256)]

    @property
    def zero_rad(self) -> tuple[float, float, float]:
        """The angle each joint's count 0 stands for (hip, inner knee, outer knee)."""
        return tuple(c / self._k for c in self.initial_counts)  # type: ignore[return-value]

    @property
    def counts(self) -> tuple[int, int, int]:
        """The ideal joint counts at the end of the last step (hip, inner knee, outer knee)."""
        return tuple(self.last_counts)  # type: ignore[return-value]

    def byte(self) -> int:
        """The pin byte at the end of the last step."""
        f = self._fields
        c = self.last_counts
        return f[0][c[0] & 3] | f[1][c[1] & 3] | f[2][c[2] & 3]

    def pins(self, angles_rad: tuple[float, float, float]) -> np.ndarray:
        """Pin bytes for the fast ticks of the step that ends at these joint angles."""
        return np.frombuffer(self.pins_bytes(angles_rad), dtype=np.uint8)

    def pins_bytes(self, angles_rad: tuple[float, float, float]) -> bytes:
        """The same as `pins`, as bytes (the hot path: no numpy)."""
        k = self._k
        x0 = self._x
        c0 = self.last_counts
        x1 = [angles_rad[0] * k, angles_rad[1] * k, angles_rad[2] * k]
        # no count changed (most steps): floor(x) == c exactly when c <= x < c + 1
        if (c0[0] <= x1[0] < c0[0] + 1 and c0[1] <= x1[1] < c0[1] + 1
                and c0[2] <= x1[2] < c0[2] + 1):
            self._x = x1
            return self._constant[self.byte()]
        floor = math.floor
        c1 = [floor(x1[0]), floor(x1[1]), floor(x1[2])]
        self._x = x1
        n = self.ticks_per_step
        last = n - 1
        ceil = math.ceil
        events: list[tuple[int, int]] = []     # (tick, XOR of the pin byte from that tick on)
        for j in range(3):
            a, b = c0[j], c1[j]
            if a == b:
                continue
            field = self._fields[j]
            xa = x0[j]
            d = x1[j] - xa
            # The count at 0-based tick t < last is floor(xa + d (t + 1) / n), at the last
            # tick it is b. For each count on the way from a to b, the first tick showing
            # it: estimated in closed form, then settled against that formula so that
            # rounding cannot disagree with it.
            if b > a:
                for m in range(a + 1, b + 1):
                    t = ceil((m - xa) * n / d) - 1
                    t = 0 if t < 0 else (last if t > last else t)
                    while t > 0 and floor(xa + d * t / n) >= m:
                        t -= 1
                    while t < last and floor(xa + d * (t + 1) / n) < m:
                        t += 1
                    events.append((t, field[(m - 1) & 3] ^ field[m & 3]))
            else:
                for m in range(a - 1, b - 1, -1):
                    t = floor((m + 1 - xa) * n / d)
                    t = 0 if t < 0 else (last if t > last else t)
                    while t > 0 and floor(xa + d * t / n) <= m:
                        t -= 1
                    while t < last and floor(xa + d * (t + 1) / n) > m:
                        t += 1
                    events.append((t, field[(m + 1) & 3] ^ field[m & 3]))
        byte, one = self.byte(), self._byte
        self.last_counts = c1
        if len(events) == 1:                   # the common case: one edge in the step
            t, flip = events[0]
            return one[byte] * t + one[byte ^ flip] * (n - t)
        events.sort()
        parts = []
        start = 0
        for t, flip in events:
            if t > start:
                parts.append(one[byte] * (t - start))
                start = t
            byte ^= flip
        parts.append(one[byte] * (n - start))
        return b"".join(parts)
