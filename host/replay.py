"""Read a recording (or a simulation run) back: decoded traces, a summary, plots.

Works on any directory with a `telemetry.bin`: one written by `maxloop log`, or a simulation
run `runs/<timestamp>/` written by `maxloop sim`; in the latter the plant's ground truth
(docs/sim.md) is overlaid on the plots.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maxloop.core.errors import UserError
from maxloop.host.recorder import CSV_NAME, META_NAME, RAW_NAME
from maxloop.host.telemetry import (ENCODER_NAMES, F_PARAM_REFUSED, F_PARAMS_DEFAULTED, F_UART_OVERFLOW,
                            FAULT_NAMES, IN_INNER, IN_OUTER, STATE_NAMES, TELEMETRY_PERIOD_MS,
                            VALVE_NAMES, DecoderStats, Frame, decode_all)
from maxloop.host.units import Units


@dataclass(frozen=True)
class Traces:
    """Decoded frames as arrays, one entry per good frame."""

    seq: np.ndarray               # uint8 as int
    tick_ms: np.ndarray           # int64
    counts: np.ndarray            # (n, 4) int
    gyro_x16: np.ndarray
    inputs: np.ndarray
    valves: np.ndarray
    state: np.ndarray
    fault: np.ndarray
    step_count: np.ndarray
    encoder_errors: np.ndarray    # (n, 4)
    valve_counts: np.ndarray      # (n, 4), wrapping at 256
    flags: np.ndarray
    versions: tuple[str, ...]

    @property
    def time_s(self) -> np.ndarray:
        return self.tick_ms / 1000.0

    def __len__(self) -> int:
        return len(self.tick_ms)


def traces_from_frames(frames: list[Frame]) -> Traces:
    def col(name: str) -> np.ndarray:
        return np.array([getattr(f, name) for f in frames], dtype=np.int64)

    def col4(name: str) -> np.ndarray:
        return np.array([getattr(f, name) for f in frames], dtype=np.int64).reshape(-1, 4)

    versions: list[str] = []
    for f in frames:
        if f.version_str not in versions:
            versions.append(f.version_str)
    return Traces(
        seq=col("seq"), tick_ms=col("tick_ms"), counts=col4("encoder_counts"),
        gyro_x16=col("gyro_x16"), inputs=col("inputs"), valves=col("valves"),
        state=col("state"), fault=col("fault"), step_count=col("step_count"),
        encoder_errors=col4("encoder_errors"), valve_counts=col4("valve_counts"),
        flags=col("flags"), versions=tuple(versions),
    )


def load_recording(directory: Path) -> tuple[Traces, DecoderStats]:
    raw = Path(directory) / RAW_NAME
    if not raw.is_file():
        raise UserError(f"{directory} has no {RAW_NAME}",
                        "give a directory written by `maxloop log` or `maxloop sim`")
    frames, stats = decode_all(raw.read_bytes())
    if not frames:
        raise UserError(f"{raw} holds {stats.bytes_in} bytes but not one good telemetry frame",
                        "check the baud rate of the recording and that the device sends "
                        "maxloop telemetry (docs/telemetry.md)")
    return traces_from_frames(frames), stats


def rising_edges(bits: np.ndarray) -> np.ndarray:
    """Indices where a 0/1 trace goes from 0 to 1."""
    b = bits.astype(bool)
    return np.flatnonzero(~b[:-1] & b[1:]) + 1


def unwrap_u8(counter: np.ndarray) -> np.ndarray:
    """A wrapping 8-bit counter as a running total (assumes < 256 counts between frames)."""
    d = np.diff(counter, prepend=counter[:1]) & 0xFF
    return counter[0] + np.cumsum(d)


def summarize(tr: Traces, stats: DecoderStats, meta: dict | None = None) -> dict:
    """The replay summary: a dict a program can read (replay.json) and a person (a table)."""
    t = tr.time_s
    outer = (tr.inputs & IN_OUTER) != 0
    inner = (tr.inputs & IN_INNER) != 0
    strikes_outer = rising_edges(outer)
    strikes_inner = rising_edges(inner)
    strikes = np.sort(np.concatenate([strikes_outer, strikes_inner]))
    step_hz = None
    if len(strikes) >= 2:
        span = t[strikes[-1]] - t[strikes[0]]
        step_hz = (len(strikes) - 1) / span if span > 0 else None
    dtick = np.diff(tr.tick_ms)
    # frame loss from time: a gap of k periods means k - 1 frames missing
    period = TELEMETRY_PERIOD_MS
    tick_lost = int(np.sum(np.maximum(np.rint(dtick / period).astype(np.int64) - 1, 0)))
    resets = int(np.sum(dtick < 0))
    expected = len(tr) + tick_lost
    switch_ons = [int(unwrap_u8(tr.valve_counts[:, k])[-1] - tr.valve_counts[0, k])
                  for k in range(4)]
    states = sorted(set(tr.state.tolist()))
    faults = sorted(set(tr.fault.tolist()) - {0})
    flags_seen = int(np.bitwise_or.reduce(tr.flags))
    return {
        "frames": len(tr),
        "duration_s": round(float(t[-1] - t[0]), 3),
        "first_tick_ms": int(tr.tick_ms[0]),
        "last_tick_ms": int(tr.tick_ms[-1]),
        "firmware_versions": list(tr.versions),
        "decoder": stats.as_dict(),
        "frames_lost_by_sequence": stats.frames_lost,
        "frames_lost_by_time": tick_lost,
        "frame_loss_fraction": round(tick_lost / expected, 6) if expected else 0.0,
        "firmware_resets": resets,
        "heel_strikes": {"outer": len(strikes_outer), "inner": len(strikes_inner),
                         "total": len(strikes)},
        "step_frequency_hz": step_hz,
        "firmware_step_count": {"first": int(tr.step_count[0]), "last": int(tr.step_count[-1])},
        "encoder_errors": {n: int(tr.encoder_errors[-1, k]) for k, n in enumerate(ENCODER_NAMES)},
        "valve_switch_ons": dict(zip(VALVE_NAMES, switch_ons)),
        "states_seen": [STATE_NAMES.get(s, f"code {s}") for s in states],
        "faults_seen": [FAULT_NAMES.get(f, f"code {f}") for f in faults],
        "final_state": STATE_NAMES.get(int(tr.state[-1]), f"code {int(tr.state[-1])}"),
        "flags_seen": {"param_refused": bool(flags_seen & F_PARAM_REFUSED),
                       "params_defaulted": bool(flags_seen & F_PARAMS_DEFAULTED),
                       "uart_overflow": bool(flags_seen & F_UART_OVERFLOW)},
        "recording": meta,
    }


def read_meta(directory: Path) -> dict | None:
    path = Path(directory) / META_NAME
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"{path} is not valid JSON text: {err}",
                        "the recording's bytes are in telemetry.bin; move the bad log.json aside "
                        "and replay again") from None


def recording_section(directory: Path, meta: dict | None, tr: Traces,
                      stats: DecoderStats) -> dict | None:
    """The `recording` part of the summary: the log.json, checked against the data.

    A recording whose logger was killed (SIGKILL, a crash, a power loss) leaves a log.json
    written up to 2 s before the end: `complete` false, file sizes, row count and decoder
    statistics short of the data. Then everything the data can tell is rebuilt from the data
    (the files' sizes, the CSV's whole rows, the decoder's statistics, the firmware versions,
    the duration from the frames' ticks), the old values are kept under `log_json`, and
    `stale` names what was out of date. What only the logger knew (port, baud, start time,
    the parameter file) is kept as it was."""
    if meta is None:
        return None
    if not isinstance(meta, dict):
        raise UserError(f"{Path(directory) / META_NAME} is not a JSON object",
                        "the recording's bytes are in telemetry.bin; move the bad log.json "
                        "aside and replay again")
    raw = Path(directory) / RAW_NAME
    csv = Path(directory) / CSV_NAME
    files = dict(meta["files"]) if isinstance(meta.get("files"), dict) else {}
    actual: dict[str, object] = {"raw_bytes": raw.stat().st_size if raw.is_file() else 0}
    if csv.is_file():
        data = csv.read_bytes()
        whole = data[:data.rfind(b"\n") + 1]          # a row cut by the kill is not a row
        actual["csv_bytes"] = len(whole)
        actual["csv_rows"] = max(whole.count(b"\n") - 1, 0)
    stale = [k for k, v in actual.items() if files.get(k) != v]
    decoded = stats.as_dict()
    if meta.get("stats") != decoded:
        stale.append("stats")
    if meta.get("complete") is True and not stale:
        return meta
    out = dict(meta)
    out["log_json"] = {k: meta.get(k) for k in ("complete", "end_reason", "duration_s",
                                                "files", "stats")}
    out["files"] = {**files, **actual}
    out["stats"] = decoded
    out["firmware_version"] = tr.versions[0] if tr.versions else None
    out["firmware_versions_seen"] = list(tr.versions)
    if meta.get("complete") is not True:
        out["complete"] = False
        out["end_reason"] = ("the logger did not finish (killed or crashed): "
                             "log.json rebuilt from the data")
        out["duration_s"] = round(float(tr.time_s[-1] - tr.time_s[0]), 3) if len(tr) else 0.0
        stale.append("complete")
    out["stale"] = sorted(set(stale))
    return out


def angles_and_rate(tr: Traces, units: Units) -> tuple[np.ndarray, np.ndarray]:
    """(n, 4) joint angles in rad and (n,) body rate in rad/s."""
    angles = np.column_stack(units.angles_rad([tr.counts[:, k] for k in range(4)]))
    return angles, np.asarray(units.gyro.rate_rad_s(tr.gyro_x16))
