"""The two firmware builds side by side: one launch walked by the host library and by the PIC
image in gpsim (`maxloop sim --target both`), compared event by event.

- Valve events: every change of the firmware's valve byte (truth column `fw_valves`), paired
  in order; a pair must carry the same valve byte, and its time difference is PIC minus host.
- Steps and the gait figures of summary.json.
- Telemetry: both UART streams decoded by `host.telemetry` (CRC, sequence), frames paired by
  `tick_ms` within each run of the firmware (a reset, e.g. a brown-out, starts `tick_ms`
  again: the k-th run of one build is paired with the k-th of the other), each field's
  largest difference.

Why they may differ, and by how much (docs/pic.md, "Processor in the loop"): the host build
samples the encoder pins and runs its control tick at the end of each 1 ms step, the PIC at
Timer2's interrupts inside it (the control tick reads the encoders 0.9 ms earlier in the
period); the PIC's telemetry leaves at 56818 baud, not 57600; a control tick that overran its
period would put a valve change one period late. The valve logic itself sees the same switch
and timer inputs at the same control ticks, so its events agree to the millisecond.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from maxloop.host.telemetry import Decoder, Frame
from maxloop.sim.loop.cosim import RunResult

# Summary figures compared (key, unit).
GAIT_KEYS: tuple[tuple[str, str], ...] = (
    ("steps", ""), ("step_length_m", "m"), ("step_frequency_hz", "Hz"), ("speed_m_s", "m/s"),
    ("min_clearance_m", "m"), ("body_pitch_max_rad", "rad"), ("interleg_at_heelstrike_rad", "rad"),
    ("knee_extension_s", "s"), ("co2_per_step_mg", "mg"),
)
FRAME_FIELDS = ("encoder_counts", "gyro_x16", "inputs", "valves", "state", "fault", "step_count",
                "encoder_errors", "valve_counts", "flags")


@dataclass(frozen=True)
class ValveEvent:
    t_s: float
    valves: int


def valve_events(truth: dict[str, np.ndarray]) -> list[ValveEvent]:
    """Every change of the firmware's valve output, at the end of the step that made it."""
    v = np.asarray(truth["fw_valves"], dtype=np.int64)     # a truth/ trace's column reads whole
    t = np.asarray(truth["t_s"])
    idx = np.nonzero(np.diff(np.concatenate(([0], v))))[0]
    return [ValveEvent(float(t[i]), int(v[i])) for i in idx]


def pair_events(host: list[ValveEvent], pic: list[ValveEvent]) -> list[tuple[ValveEvent | None, ValveEvent | None]]:
    n = max(len(host), len(pic))
    return [(host[i] if i < len(host) else None, pic[i] if i < len(pic) else None) for i in range(n)]


def decode(uart: bytes) -> tuple[list[Frame], Decoder]:
    dec = Decoder()
    frames = dec.feed(uart) + dec.finish()      # the decoder holds one frame back until the end
    return frames, dec


def firmware_runs(frames: list[Frame]) -> list[list[Frame]]:
    """The frames split where `tick_ms` does not grow: one list per run of the firmware
    (between resets)."""
    runs: list[list[Frame]] = []
    for f in frames:
        if not runs or f.tick_ms <= runs[-1][-1].tick_ms:
            runs.append([])
        runs[-1].append(f)
    return runs


def pair_frames(host: list[Frame], pic: list[Frame]) -> list[tuple[Frame, Frame]]:
    """Frames of the same tick of the same run of the firmware, host's first."""
    pairs = []
    for h_run, p_run in zip(firmware_runs(host), firmware_runs(pic)):
        by_tick = {f.tick_ms: f for f in h_run}
        pairs += [(by_tick[f.tick_ms], f) for f in p_run if f.tick_ms in by_tick]
    return pairs


def _diff(a: Any, b: Any) -> float:
    if isinstance(a, tuple):
        return max((abs(x - y) for x, y in zip(a, b)), default=0)
    return abs(a - b)


def compare(host: RunResult, pic: RunResult, host_summary: dict, pic_summary: dict) -> dict[str, Any]:
    """The comparison as a JSON-ready dict (`compare.json`)."""
    pairs = pair_events(valve_events(host.truth), valve_events(pic.truth))
    dts = [round((p.t_s - h.t_s) * 1e3, 3) for h, p in pairs if h and p and h.valves == p.valves]
    mismatched = sum(1 for h, p in pairs if not (h and p and h.valves == p.valves))
    hf, hd = decode(host.uart)
    pf, pd = decode(pic.uart)
    common = pair_frames(hf, pf)
    fields = {}
    for name in FRAME_FIELDS:
        diffs = [_diff(getattr(a, name), getattr(b, name)) for a, b in common]
        fields[name] = {"frames_differing": sum(1 for d in diffs if d),
                        "largest_difference": max(diffs, default=0)}
    gait = {}
    for key, unit in GAIT_KEYS:
        a, b = host_summary.get(key), pic_summary.get(key)
        rel = (b - a) / a if isinstance(a, (int, float)) and isinstance(b, (int, float)) and a else None
        gait[key] = {"host": a, "pic": b, "unit": unit, "relative_difference": rel}
    return {
        "valve_events": {
            "host": sum(1 for h, _ in pairs if h), "pic": sum(1 for _, p in pairs if p),
            "paired": len(dts), "unpaired_or_different": mismatched,
            "largest_abs_difference_ms": max((abs(d) for d in dts), default=None),
            "mean_difference_ms": float(np.mean(dts)) if dts else None,
            "pairs": [{"host_t_s": h.t_s if h else None, "pic_t_s": p.t_s if p else None,
                       "host_valves": h.valves if h else None, "pic_valves": p.valves if p else None}
                      for h, p in pairs],
        },
        "gait": gait,
        "telemetry": {
            "host": {"frames": hd.stats.frames, "crc_failures": hd.stats.crc_failures,
                     "frames_lost": hd.stats.frames_lost, "bytes_skipped": hd.stats.bytes_skipped},
            "pic": {"frames": pd.stats.frames, "crc_failures": pd.stats.crc_failures,
                    "frames_lost": pd.stats.frames_lost, "bytes_skipped": pd.stats.bytes_skipped},
            "frames_paired_by_tick": len(common),
            "firmware_runs": {"host": len(firmware_runs(hf)), "pic": len(firmware_runs(pf))},
            "fields": fields,
        },
    }
