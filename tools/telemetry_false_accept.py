"""How often a damaged telemetry frame is taken for a good one: CRC alone, and with the
decoder's plausibility checks (host/telemetry.py, docs/telemetry.md "Plausibility").

    .venv/bin/python tools/telemetry_false_accept.py [--trials 1000000] [--lucky 100000]

The stream is the real firmware's, from a closed-loop walk (30 s, 1500 frames). Two figures:

1. End to end: `--trials` times, one frame of the stream gets 2-6 of its 37 bytes replaced by
   random ones, and the frame before, the damaged frame and the frame after are decoded:
   a false accept is a yielded frame that is not one of the two intact ones. CRC-16 lets
   about 1 in 65536 of them through; the plausibility checks should let almost none through.
2. Given that the CRC let one through (the rate above is too small to measure the checks
   well): `--lucky` times, the same damage with the CRC recomputed, so every damaged frame
   passes the CRC; the share the checks still yield is the conditional pass rate. By damage
   kind: random bytes anywhere, one field, a whole random payload.

False-accept rate with the checks = (1) without them x (2).
"""
from __future__ import annotations

import argparse
import json
import random
import struct
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from maxloop.host.telemetry import FRAME_LEN, crc16_ccitt_false, decode_all  # noqa: E402

# field byte ranges in a frame (docs/telemetry.md "Byte layout")
FIELDS = {"version/seq": (4, 6), "tick_ms": (6, 10), "encoders": (10, 18), "gyro": (18, 20),
          "inputs..fault": (20, 24), "steps": (24, 26), "errors": (26, 30),
          "switch-ons": (30, 34), "flags": (34, 35)}


def walk_stream(seconds: float = 30.0) -> bytes:
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.plant.params import load_params

    res = Cosim(load_params(), load_loop_config(), seed=0).run(max_time_s=seconds)
    return res.uart


def frames_of(stream: bytes) -> list[bytes]:
    start = stream.index(b"\xa5\x5a\x20")
    n = (len(stream) - start) // FRAME_LEN
    return [stream[start + k * FRAME_LEN:start + (k + 1) * FRAME_LEN] for k in range(n)]


def damage(frame: bytes, rng: random.Random, kind: str) -> bytearray:
    bad = bytearray(frame)
    if kind == "bytes":                       # 2-6 bytes anywhere after the sync and LEN
        for pos in rng.sample(range(3, FRAME_LEN), rng.randint(2, 6)):
            bad[pos] = rng.randrange(256)
    elif kind == "payload":                   # a whole random payload
        bad[3:FRAME_LEN - 2] = bytes(rng.randrange(256) for _ in range(FRAME_LEN - 5))
    else:                                     # one field's bytes at random
        lo, hi = FIELDS[kind]
        for pos in range(lo, hi):
            bad[pos] = rng.randrange(256)
    if bad == bytearray(frame):
        bad[5] ^= 0x80
    return bad


def fix_crc(bad: bytearray) -> bytes:
    crc = crc16_ccitt_false(bytes(bad[2:FRAME_LEN - 2]))
    bad[FRAME_LEN - 2:] = struct.pack("<H", crc)
    return bytes(bad)


def accepted_damaged(window: bytes, intact: tuple[bytes, bytes], plausibility: bool) -> int:
    frames, _ = decode_all(window, plausibility=plausibility)
    from maxloop.host.telemetry import encode
    return sum(1 for f in frames if encode(f) not in intact)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1_000_000)
    ap.add_argument("--lucky", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    frames = frames_of(walk_stream())
    rng = random.Random(args.seed)
    out: dict[str, object] = {"stream_frames": len(frames)}

    crc_only = with_checks = 0
    for _ in range(args.trials):
        i = rng.randrange(1, len(frames) - 1)
        bad = bytes(damage(frames[i], rng, "bytes"))
        intact = (frames[i - 1], frames[i + 1])
        window = frames[i - 1] + bad + frames[i + 1]
        if accepted_damaged(window, intact, plausibility=False):
            crc_only += 1
            with_checks += accepted_damaged(window, intact, plausibility=True)
    out["end_to_end"] = {"trials": args.trials, "false_accepts_crc_only": crc_only,
                         "false_accepts_with_checks": with_checks}

    by_kind = {}
    for kind in ("bytes", "payload", *FIELDS):
        passed = 0
        n = args.lucky if kind == "bytes" else max(args.lucky // 10, 1)
        for _ in range(n):
            # a window of three frames before and after: the held-back rule needs the next
            i = rng.randrange(3, len(frames) - 3)
            lucky = fix_crc(damage(frames[i], rng, kind))
            if lucky == frames[i]:
                continue
            intact = tuple(frames[i - 3:i] + frames[i + 1:i + 4])
            window = b"".join(frames[i - 3:i]) + lucky + b"".join(frames[i + 1:i + 4])
            got, _ = decode_all(window, plausibility=True)
            from maxloop.host.telemetry import encode
            passed += any(encode(f) not in intact for f in got)
        by_kind[kind] = {"lucky_frames": n, "yielded": passed, "pass_rate": passed / n}
    out["given_crc_passed"] = by_kind
    p_crc = crc_only / args.trials if args.trials else None
    out["false_accept_rate_crc_only"] = p_crc
    if p_crc is not None:
        out["false_accept_rate_with_checks"] = p_crc * by_kind["bytes"]["pass_rate"]
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
