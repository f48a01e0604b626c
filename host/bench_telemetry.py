"""Telemetry decoder throughput, for `make bench`: `python -m host.bench_telemetry`.

Decodes a stream of 50 000 frames (1000 s of telemetry) fed in chunks of several sizes, and
the same stream with 1 % of its frames damaged, and prints frames per second and the ratio to
the 50 frames/s the robot sends.
"""
from __future__ import annotations

import random
import time

from host.telemetry import FRAME_LEN, Decoder, encode, make_frame

FRAMES = 50_000
ROBOT_FRAMES_PER_S = 50


def _stream(n: int, damaged_fraction: float = 0.0, seed: int = 1) -> bytes:
    rng = random.Random(seed)
    out = bytearray()
    for k in range(n):
        b = bytearray(encode(make_frame(
            seq=k & 0xFF, tick_ms=20 * k,
            encoder_counts=tuple(rng.randint(-3000, 3000) for _ in range(4)),
            gyro_x16=rng.randint(0, 16368))))
        if rng.random() < damaged_fraction:
            b[rng.randrange(FRAME_LEN)] ^= 1 << rng.randrange(8)
        out += b
    return bytes(out)


def _rate(data: bytes, chunk: int) -> tuple[float, int]:
    best = 0.0
    frames = 0
    for _ in range(3):
        d = Decoder()
        t0 = time.perf_counter()
        n = 0
        for i in range(0, len(data), chunk):
            n += len(d.feed(data[i:i + chunk]))
        dt = time.perf_counter() - t0
        best = max(best, n / dt)
        frames = n
    return best, frames


def main() -> None:
    clean = _stream(FRAMES)
    damaged = _stream(FRAMES, damaged_fraction=0.01)
    print(f"telemetry decoder, {FRAMES} frames of {FRAME_LEN} bytes (best of 3)")
    print(f"{'stream':>10} {'chunk B':>8} {'frames/s':>12} {'x robot rate':>13}")
    for name, data in (("clean", clean), ("1% damaged", damaged)):
        for chunk in (37, 512, 4096):
            rate, n = _rate(data, chunk)
            print(f"{name:>10} {chunk:>8} {rate:>12,.0f} {rate / ROBOT_FRAMES_PER_S:>13,.0f}"
                  + ("" if n == FRAMES or name != "clean" else f"  (decoded {n}!)"))


if __name__ == "__main__":
    main()
