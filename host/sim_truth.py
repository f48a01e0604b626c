"""The plant's ground truth of a simulation run, beside its decoded telemetry.

A directory is a simulation run if it holds `truth/` (columns of docs/sim.md, one row per
physics step; or the `truth.npz` of an older run) and `run.json` (the run's metadata, with `encoder_zero_rad` and `gyro`). The
truth is compared with every decoded frame at the frame's own sampling instant:

- joint angles: the frame of control tick T against the truth row with tick_ms = T (the end
  of the physics step in which the firmware ran tick T); the error in encoder counts;
- body rate: the frame carries the mean ADC code of control ticks T - n + 1 .. T
  (n = gyro_avg_samples, docs/telemetry.md), so it is compared with the mean of the truth's
  body rate over the same ticks;
- frame loss: every 20th tick of the run must have its frame.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maxloop.core.errors import UserError
from maxloop.host.plots import Truth
from maxloop.host.replay import Traces
from maxloop.host.telemetry import TELEMETRY_PERIOD_MS
from maxloop.host.units import Units
from maxloop.sim.loop.trace import find_truth
from maxloop.sim.loop.trace import load_truth as read_truth_columns

RUN_META_NAME = "run.json"
JOINTS = ("hip", "inner_knee", "outer_knee")
# truth column of each encoder's joint (two outer-knee encoders, one 2-D joint)
ENCODER_TRUTH = ("interleg_rad", "inner_knee_rad", "outer_knee_rad", "outer_knee_rad")


@dataclass(frozen=True)
class SimTruth:
    columns: dict[str, np.ndarray]
    meta: dict

    @property
    def partial(self) -> bool:
        """The run was cut (killed, a full disk, Ctrl-C) before it completed run.json: the
        trace and telemetry reach as far as they were streamed. (Runs made before run.json
        said `complete` are taken as complete.)"""
        return self.meta.get("complete") is False

    @property
    def reset_counts(self) -> tuple[int, int, int, int]:
        """The ideal count of each encoder's joint at the firmware's reset."""
        zero = self.meta["encoder_zero_rad"]
        k = self.meta["encoder_counts_per_rev"] / (2.0 * math.pi)
        c = [int(round(zero[j] * k)) for j in JOINTS]
        return (c[0], c[1], c[2], c[2])

    @property
    def angles_at_reset_rad(self) -> tuple[float, float, float, float]:
        """Angle of each encoder's joint at reset: the middle of the count it then showed."""
        k = self.meta["encoder_counts_per_rev"] / (2.0 * math.pi)
        return tuple((c + 0.5) / k for c in self.reset_counts)  # type: ignore[return-value]

    @property
    def co2_drawn_mg(self) -> float | None:
        col = self.columns.get("co2_drawn_mg")
        return float(col[-1]) if col is not None and len(col) else None

    def units(self, base: Units) -> Units:
        """`base` with the zero counts of this run (the firmware counts from 0 at reset)."""
        return base.zeroed_at(self.angles_at_reset_rad)

    def for_plot(self) -> Truth:
        c = self.columns
        return Truth(time_s=c["tick_ms"] / 1000.0,
                     joints_rad={"hip": c["interleg_rad"], "inner_knee": c["inner_knee_rad"],
                                 "outer_knee": c["outer_knee_rad"]},
                     body_rate_rad_s=c["body_rate_rad_s"])

    def compare(self, tr: Traces, units: Units) -> dict:
        """Decoded frames against the plant: angle and rate errors, frames missing."""
        c = self.columns
        row_of_tick = {int(t): i for i, t in enumerate(c["tick_ms"])}
        rows = np.array([row_of_tick.get(int(t), -1) for t in tr.tick_ms])
        ok = rows >= 0
        r = rows[ok]
        angle_err_counts = np.empty((int(ok.sum()), 4))
        for e in range(4):
            dec = np.asarray(units.encoders[e].angle_rad(tr.counts[ok, e]))
            angle_err_counts[:, e] = (dec - c[ENCODER_TRUTH[e]][r]) / units.encoders[e].rad_per_count
        n_avg = int(self.meta.get("firmware_params", {}).get("gyro_avg_samples", 1))
        rate = c["body_rate_rad_s"]
        csum = np.concatenate([[0.0], np.cumsum(rate)])
        lo = np.maximum(r - n_avg + 1, 0)
        window_mean = (csum[r + 1] - csum[lo]) / (r + 1 - lo)
        rate_err = np.asarray(units.gyro.rate_rad_s(tr.gyro_x16[ok])) - window_mean
        g = self.meta.get("gyro", {})
        sigma = g.get("noise_v_rms", 0.0) / units.gyro.sensitivity_v_per_rad_s
        last_tick = int(c["tick_ms"][-1])
        period = TELEMETRY_PERIOD_MS
        expected = max(last_tick // period, 0)
        # counted, not listed: a damaged trace's last tick can be any number
        received = {int(t) for t in tr.tick_ms if t % period == 0 and period <= t <= last_tick}
        # the last frame may still be on the wire when the run stops (6.4 ms of 20)
        last_due = expected * period
        in_flight = 1 if expected and last_due > last_tick - period and last_due not in received else 0
        missing = expected - len(received)
        a = np.abs(angle_err_counts)
        return {
            "frames_compared": int(ok.sum()),
            "frames_without_truth_row": int((~ok).sum()),
            "frames_expected": expected,
            "frames_missing": missing - in_flight,
            "frames_in_flight_at_end": in_flight,
            "angle_error_max_counts": float(a.max()) if a.size else 0.0,
            "angle_error_max_counts_per_encoder": [float(v) for v in a.max(axis=0)] if a.size else [],
            "angle_error_mean_counts": float(angle_err_counts.mean()) if a.size else 0.0,
            "angle_error_max_rad": float(max((a[:, e].max() * units.encoders[e].rad_per_count
                                              for e in range(4)), default=0.0)) if a.size else 0.0,
            "rate_error_max_rad_s": float(np.abs(rate_err).max()) if rate_err.size else 0.0,
            "rate_error_mean_rad_s": float(rate_err.mean()) if rate_err.size else 0.0,
            "rate_error_rms_rad_s": float(np.sqrt(np.mean(rate_err ** 2))) if rate_err.size else 0.0,
            "rate_tolerance_rad_s": units.gyro.rad_s_per_code + 3.0 * sigma,
            "gyro_avg_samples": n_avg,
        }


def load_truth(directory: Path) -> SimTruth | None:
    """The run's truth, or None if the directory is not a simulation run."""
    directory = Path(directory)
    path, meta_path = find_truth(directory), directory / RUN_META_NAME
    if path is None:
        return None
    if not meta_path.is_file():
        raise UserError(f"{directory} has {path.name} but no {RUN_META_NAME}",
                        "replay a `maxloop sim` run directory (run.json is written as the walk starts)")
    columns = read_truth_columns(path)
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as err:
        raise UserError(f"cannot read the run's metadata {meta_path}: {err}",
                        "replay a complete `maxloop sim` run directory") from None
    needed = {"tick_ms", "interleg_rad", "inner_knee_rad", "outer_knee_rad", "body_rate_rad_s"}
    if needed - set(columns):
        raise UserError(f"{path} lacks {sorted(needed - set(columns))}",
                        "replay a run written by this version of `maxloop sim`")
    meta_needed = {"encoder_zero_rad", "encoder_counts_per_rev"}
    if not isinstance(meta, dict) or meta_needed - set(meta):
        what = f"lacks {sorted(meta_needed - set(meta))}" if isinstance(meta, dict) \
            else "is not a JSON object"
        raise UserError(f"{meta_path} {what}",
                        "replay a run written by this version of `maxloop sim`")
    check_meta(meta, meta_path)
    return SimTruth(columns=columns, meta=meta)


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_meta(meta: dict, path: Path) -> None:
    """The run.json fields the replay computes with have the type and range `maxloop sim`
    writes (docs/sim.md): a hand-edited or damaged file is one clear error, not a traceback."""
    fix = "replay a run directory as `maxloop sim` wrote it (docs/sim.md, run.json)"
    cpr = meta["encoder_counts_per_rev"]
    if isinstance(cpr, bool) or not isinstance(cpr, int) or cpr < 4:
        raise UserError(f"{path}: encoder_counts_per_rev = {cpr!r} is not a count per revolution (>= 4)", fix)
    zero = meta["encoder_zero_rad"]
    if not isinstance(zero, dict) or any(not _number(zero.get(j)) for j in JOINTS):
        raise UserError(f"{path}: encoder_zero_rad = {zero!r} is not an angle (rad) per joint "
                        f"({', '.join(JOINTS)})", fix)
    for key, fields in (("gyro", ("noise_v_rms",)), ("firmware_params", ("gyro_avg_samples",))):
        section = meta.get(key, {})
        if not isinstance(section, dict) or any(f in section and not _number(section[f]) for f in fields):
            raise UserError(f"{path}: {key} = {section!r} is not the table maxloop sim writes", fix)
    avg = meta.get("firmware_params", {}).get("gyro_avg_samples", 1)
    if not 1 <= avg <= 256:
        raise UserError(f"{path}: firmware_params.gyro_avg_samples = {avg!r} is not a sample count", fix)
