"""Helpers for the firmware tests: control-tick tracing, a launch, quadrature pin bytes, a
telemetry decoder written from docs/telemetry.md alone (independent of host/telemetry.py),
and the sanitizers' runtime for the ASan/UBSan builds."""
from __future__ import annotations

import os
import re
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from maxloop.firmware.firmware import Firmware, State

FAST_PER_CONTROL = 10

# docs/telemetry.md, "Byte layout"
SYNC = b"\xa5\x5a"
FRAME_BYTES = 37
PAYLOAD_LEN = 32
_PAYLOAD = struct.Struct("<BBBBI4hHBBBBH4B4BB")  # offsets 2..34: LEN .. flags


def control_ticks(fw: Firmware, n: int) -> list[tuple[int, int, int]]:
    """Run n control ticks; (valves, state, fault) after each."""
    out = []
    for _ in range(n):
        fw.run(FAST_PER_CONTROL)
        out.append((fw.valves, int(fw.state), int(fw.fault)))
    return out


def run_until(fw: Firmware, predicate, limit_ticks: int) -> int:
    """Run control ticks until predicate(fw) holds; returns how many ran."""
    for k in range(1, limit_ticks + 1):
        fw.run(FAST_PER_CONTROL)
        if predicate(fw):
            return k
    raise AssertionError(f"condition not reached in {limit_ticks} control ticks")


def launch(fw: Firmware, stance: str = "inner") -> None:
    """Stand on the stance foot, press START until the controller walks, release START."""
    fw.set_inputs(outer=stance == "outer", inner=stance == "inner", start=True)
    run_until(fw, lambda f: f.state in (State.INNER_STANCE, State.OUTER_STANCE), 100)
    fw.set_inputs(start=False)


STANCE_STATE = {"inner": State.INNER_STANCE, "outer": State.OUTER_STANCE}


def launch_walking(fw: Firmware, stance: str = "inner") -> None:
    """A launch and the first strike after it, so that `stance` is a timed stance as every
    one after the launch's (docs/firmware.md "Strikes": the launch stance is not checked).
    Launched on the other foot, the `stance` foot strikes at once (the first strike needs
    no stance time or hip swing) while the other lifts: the firmware ends as after
    launch(fw, stance), the stance timer and hip reference started on this tick, with one
    step counted and the launch's valves switched on too."""
    other = "outer" if stance == "inner" else "inner"
    launch(fw, other)
    fw.set_inputs(**{stance: True, other: False})
    run_until(fw, lambda f: f.state == STANCE_STATE[stance], 100)
    assert fw.step_count == 1


# docs/firmware.md "Strikes": a step needs the hip encoder to have swung strike_hip_counts
# (default 80) the step's way since the last accepted strike: up before an OUTER strike,
# down before an INNER one. The tests' strikes swing it by this much.
HIP_SWING_COUNTS = 100
HIP_DIRECTION = {"outer": +1, "inner": -1}


def swing_hip(fw: Firmware, counts: int, ticks: int = 50) -> None:
    """Turn the hip encoder (encoder 0) by `counts` (signed), evenly over `ticks` control
    ticks, the other encoders held; at most one edge per fast tick."""
    n = FAST_PER_CONTROL * ticks
    c = fw.encoder_counts
    k = np.arange(1, n + 1)
    per_tick = np.column_stack([c[0] + (counts * k) // n] + [np.full(n, x) for x in c[1:]])
    fw.run_pins(quadrature_pins(per_tick))


def step_swing(fw: Firmware, foot: str, ticks: int = 50) -> None:
    """The hip swing that makes `foot`'s next strike plausible (HIP_SWING_COUNTS its way)."""
    swing_hip(fw, HIP_DIRECTION[foot] * HIP_SWING_COUNTS, ticks)


def quadrature_pins(counts: np.ndarray) -> np.ndarray:
    """Pin bytes for per-tick counts of shape (ticks, 4): encoder i on bits 2i (A), 2i+1 (B);
    count c shows A = ((c+1)>>1)&1, B = (c>>1)&1 (docs/firmware.md, "Encoders")."""
    c = counts.astype(np.int64)
    a = ((c + 1) >> 1) & 1
    b = (c >> 1) & 1
    pins = np.zeros(c.shape[0], dtype=np.int64)
    for i in range(4):
        pins |= (a[:, i] | (b[:, i] << 1)) << (2 * i)
    return pins.astype(np.uint8)


def crc16_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


@dataclass(frozen=True)
class Frame:
    format: int
    version: int
    seq: int
    tick_ms: int
    encoder_counts: tuple[int, ...]
    gyro_x16: int
    inputs: int
    valves: int
    state: int
    fault: int
    step_count: int
    encoder_errors: tuple[int, ...]
    valve_switch_ons: tuple[int, ...]
    flags: int


def decode_frames(stream: bytes) -> tuple[list[Frame], int]:
    """All valid frames in a byte stream, and the number of bytes skipped as garbage."""
    frames, skipped, i = [], 0, 0
    while True:
        j = stream.find(SYNC, i)
        if j < 0 or j + FRAME_BYTES > len(stream):
            return frames, skipped + (len(stream) - i if j < 0 else j - i)
        body = stream[j + 2 : j + 35]
        crc = stream[j + 35] | (stream[j + 36] << 8)
        if body[0] != PAYLOAD_LEN or crc16_ccitt_false(body) != crc:
            skipped += j + 1 - i
            i = j + 1
            continue
        v = _PAYLOAD.unpack(body)
        frames.append(Frame(v[1], v[2], v[3], v[4], tuple(v[5:9]), v[9], v[10], v[11], v[12],
                            v[13], v[14], tuple(v[15:19]), tuple(v[19:23]), v[23]))
        skipped += j - i
        i = j + FRAME_BYTES


def exercise(fw: Firmware, seed: int, control_ticks_total: int) -> dict[str, int]:
    """Drive every entry point of the library with seeded random inputs (for the sanitizer
    run): switches, START, encoder pins (also beyond the rated speed), ADC codes, good and
    bad parameter blocks, resets, a held UART. Returns counts of what happened."""
    rng = np.random.default_rng(seed)
    seen = {"frames": 0, "faults": 0, "steps": 0, "refused": 0, "encoder_errors": 0}
    # random switches and pins make few plausible strikes: the checks at their loosest, so
    # the driving walks (the checks themselves: test_fw_strikes.py, the model test)
    fw.set_params(min_stance_ms=50, strike_hip_counts=0, chatter_edges=50)
    done = 0
    while done < control_ticks_total:
        action = rng.integers(0, 20)
        if action == 0:
            fw.reset(eeprom_blank=bool(rng.integers(0, 2)))
        elif action == 1:
            try:
                fw.set_params(latch_pulse_ms=int(rng.integers(0, 600)),
                              debounce_ms=int(rng.integers(0, 60)),
                              gyro_avg_samples=int(rng.integers(0, 20)))
            except ValueError:
                seen["refused"] += 1
        elif action == 2:
            fw.hold_uart(bool(rng.integers(0, 2)))
        n = int(rng.integers(1, 400))
        pins = rng.integers(0, 256, size=10 * n, dtype=np.uint8)
        if rng.integers(0, 2):
            pins[:] = pins[0]  # mostly still encoders: the common case
        fw.run_pins(pins, outer=bool(rng.integers(0, 2)), inner=bool(rng.integers(0, 2)),
                    start=bool(rng.random() < 0.2), gyro_adc=int(rng.integers(0, 1024)))
        done += n
        o = fw.outputs()
        seen["faults"] += int(o.fault != 0)
        seen["steps"] = max(seen["steps"], o.step_count)
        seen["encoder_errors"] += sum(o.encoder_errors)
        seen["frames"] += len(decode_frames(fw.read_uart())[0])
    return seen


# docs/firmware.md, "Parameters": one table row per parameter, read here so that a parameter
# added to firmware/src/params_list.h needs its doc line and nothing else.
_DOC_ROW = re.compile(r"^\| `(?P<name>\w+)` \| (?P<type>u8|u16) \| (?P<default>\d+) \| "
                      r"(?P<low>\d+)\.\.(?P<high>\d+)(?P<pow2>, a power of two)? \| "
                      r"(?P<unit>\w+) \|", re.M)


def documented_params() -> dict[str, dict]:
    """name -> {size_bytes, default, low, high, power_of_two, unit} from docs/firmware.md."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "firmware.md").read_text()
    section = text[text.index("\n## Parameters"):]
    section = section[:section.index("\n## ", 1)]
    return {m["name"]: {"size_bytes": 1 if m["type"] == "u8" else 2, "default": int(m["default"]),
                        "low": int(m["low"]), "high": int(m["high"]),
                        "power_of_two": m["pow2"] is not None, "unit": m["unit"]}
            for m in _DOC_ROW.finditer(section)}


def sanitizer_runtime() -> str:
    """LD_PRELOAD for a process that loads an ASan/UBSan build (the firmware's, the native loop's)."""
    libs = []
    for name in ("libasan.so", "libubsan.so"):
        path = subprocess.run(["gcc", f"-print-file-name={name}"], capture_output=True,
                              text=True, check=True).stdout.strip()
        if not os.path.isabs(path):
            pytest.fail(f"gcc has no {name}: the sanitized build cannot be exercised")
        libs.append(os.path.realpath(path))
    return ":".join(libs)
