"""Telemetry decoder throughput and pty pacing, for `make bench`: `python -m host.bench_telemetry`.

1. Decodes a stream of 50 000 frames (1000 s of telemetry) fed in chunks of several sizes,
   and the same stream with 1 % of its frames damaged; prints frames per second and the ratio
   to the 50 frames/s the robot sends.
2. Serves 10 s of frames on a pseudo-terminal in real time (at 5x, to keep it short) and reads
   them with pyserial; prints how late each frame arrived against the instant its last byte
   leaves the simulated UART.
"""
from __future__ import annotations

import random
import threading
import time

import numpy as np
import serial

from maxloop.host.link import PtySink
from maxloop.host.telemetry import FRAME_LEN, Decoder, encode, make_frame

FRAMES = 50_000
ROBOT_FRAMES_PER_S = 50


def _stream(n: int, damaged_fraction: float = 0.0, seed: int = 1) -> bytes:
    """Frames a firmware can send (docs/telemetry.md "Plausibility"): encoders moving by up
    to 150 counts a frame, gyro anywhere in range."""
    rng = random.Random(seed)
    out = bytearray()
    counts = [0, 0, 0, 0]
    for k in range(n):
        counts = [(c + rng.randint(-150, 150) + 0x8000) % 0x10000 - 0x8000 for c in counts]
        b = bytearray(encode(make_frame(
            seq=k & 0xFF, tick_ms=20 * (k + 1), encoder_counts=tuple(counts),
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
        # CPU time of this process: the figure stays meaningful on a shared, busy machine
        t0 = time.process_time()
        n = 0
        for i in range(0, len(data), chunk):
            n += len(d.feed(data[i:i + chunk]))
        n += len(d.finish())
        dt = time.process_time() - t0
        best = max(best, n / dt)
        frames = n
    return best, frames


def pacing(sim_s: float = 10.0, speed: float = 5.0) -> np.ndarray:
    """Lateness of each frame's arrival at a pyserial reader, in simulated ms."""
    sink = PtySink(realtime=True, speed=speed)
    port = serial.Serial(sink.path, 57600, timeout=0.05)
    arrivals: list[tuple[float, int]] = []
    done = threading.Event()

    def read() -> None:
        # the link's own timing: without the plausibility checks' one frame of hold-back
        d = Decoder(plausibility=False)
        while not done.is_set():
            chunk = port.read(port.in_waiting or 1)
            if chunk:
                now = time.monotonic()
                arrivals.extend((now, f.seq) for f in d.feed(chunk))

    reader = threading.Thread(target=read)
    reader.start()
    sink.wait_for_reader(5.0)
    n = int(sim_s * ROBOT_FRAMES_PER_S)
    byte_s = sink.pacer.byte_time_s
    for k in range(n):
        # a frame queued at tick 20 k is complete on the wire 37 byte times later
        sink.on_uart(encode(make_frame(seq=k & 0xFF, tick_ms=20 * (k + 1))), 0.02 * k + FRAME_LEN * byte_s)
    time.sleep(0.2)
    done.set()
    reader.join()
    port.close()
    sink.close()
    wall0, t0 = sink.pacer._wall0, sink.pacer._t0_s
    assert wall0 is not None
    late = [((wall - wall0) * speed + t0 - (0.02 * k + FRAME_LEN * byte_s)) * 1000.0
            for k, (wall, _) in enumerate(arrivals)]
    return np.array(late)


def main() -> None:
    clean = _stream(FRAMES)
    damaged = _stream(FRAMES, damaged_fraction=0.01)
    print(f"telemetry decoder, {FRAMES} frames of {FRAME_LEN} bytes (best of 3, per CPU second)")
    print(f"{'stream':>10} {'chunk B':>8} {'frames/s':>12} {'x robot rate':>13}")
    for name, data in (("clean", clean), ("1% damaged", damaged)):
        for chunk in (37, 512, 4096):
            rate, n = _rate(data, chunk)
            print(f"{name:>10} {chunk:>8} {rate:>12,.0f} {rate / ROBOT_FRAMES_PER_S:>13,.0f}"
                  + ("" if n == FRAMES or name != "clean" else f"  (decoded {n}!)"))
    late = pacing()
    print(f"pty in real time (at 5x): {late.size} frames, arrival after the UART's last byte "
          f"median {np.median(late):.2f} ms, 99th percentile {np.percentile(late, 99):.2f} ms, "
          f"max {late.max():.2f} ms (simulated time; the pacer writes up to 2 ms early)")


if __name__ == "__main__":
    main()
