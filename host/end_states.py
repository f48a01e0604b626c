"""End states just before heel strike as the robot measures them: from its telemetry alone.

The study's prototype column of Table V (interleg angle, interleg rate, body rate just before
heel strike, mean and s.d. over steps) was read from the robot's own sensors: the hip encoder,
its rate by differencing, the body gyro, "just before heel strike" found from the foot switch.
This module reads a log the same way, so a simulated walk's figures can be set beside the
plant's truth (sim/loop/gait.py: the last physics sample before the touch-down) and the
measurement chain's share of the scatter seen (tools/spread_table.py --measured), and a
recording read as Table V's was (tools/end_states.py DIR):

- A **heel strike** is the firmware changing its stance state (host/step_figures.py
  `heel_strikes`: the first frame in the new state; the debounced switch of the new stance
  foot has closed). Its **end-state frame** is the last frame before it in which the striking
  foot's switch reads open as logged (the `inputs` byte's raw bit, docs/telemetry.md): the
  debounce (`debounce_ms`, 5) lets a frame fall after the contact but before the firmware
  accepts it, and that frame is already past the impact.
- **Interleg angle**: the hip encoder in that frame, in rad (host/units.py), signed like the
  plant's (stance minus swing thigh: the hip encoder reads inner minus outer thigh, so the
  sign is + when the outer foot strikes).
- **Interleg rate**: the backward difference of that angle over the frame before it,
  (angle[e] - angle[e-1]) / 20 ms: the mean rate over the last frame interval, centred 10 ms
  before the end-state frame. One count (2 pi / 2000 = 3.14 mrad) over 20 ms is 0.157 rad/s,
  so the difference of two quantised readings is off by up to that (about 0.064 rad/s s.d.,
  triangular).
- **Body rate**: the gyro field of that frame (the mean of the last `gyro_avg_samples` ADC
  codes, 16 ms).

A strike whose end-state frame or the frame before it is missing (a gap in the frames, a
reset, the switch never open since the last strike) gives no end state and is counted as
dropped.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maxloop.core.errors import UserError
from maxloop.host.replay import Traces, angles_and_rate, load_recording
from maxloop.host.sim_truth import load_truth
from maxloop.host.step_figures import STATE_OUTER_STANCE, heel_strikes
from maxloop.host.telemetry import IN_INNER_RAW, IN_OUTER_RAW, TELEMETRY_PERIOD_MS
from maxloop.host.units import Units, load_units

FIGURES = ("interleg_rad", "interleg_rate_rad_s", "body_rate_rad_s")


@dataclass(frozen=True)
class MeasuredEndStates:
    """One entry per heel strike with an end state (arrays of equal length)."""

    strike_s: np.ndarray            # time of the first frame in the new stance state
    frame_s: np.ndarray             # time of the end-state frame
    striking_foot: tuple[str, ...]  # "outer" | "inner": the foot that struck (the new stance foot)
    interleg_rad: np.ndarray
    interleg_rate_rad_s: np.ndarray
    body_rate_rad_s: np.ndarray
    dropped: int                    # strikes without an end state (module text)

    def __len__(self) -> int:
        return len(self.strike_s)


def measured_end_states(tr: Traces, units: Units) -> MeasuredEndStates:
    """The end state before every heel strike of the decoded frames (module text)."""
    angles, rate = angles_and_rate(tr, units)
    hip = angles[:, 0] if len(tr) else np.empty(0)
    t_ms = tr.tick_ms
    out: dict[str, list] = {k: [] for k in ("strike_s", "frame_s", "foot", *FIGURES)}
    dropped = 0
    for b in heel_strikes(tr):
        outer_strikes = int(tr.state[b]) == STATE_OUTER_STANCE
        raw_bit = IN_OUTER_RAW if outer_strikes else IN_INNER_RAW
        e = int(b) - 1
        while e >= 0 and tr.inputs[e] & raw_bit and tr.state[e] != tr.state[b]:
            e -= 1                     # the switch already closed: the frame is past the contact
        if e < 1 or tr.state[e] == tr.state[b] or tr.state[e - 1] != tr.state[e] \
                or np.any(np.diff(t_ms[e - 1:b + 1]) != TELEMETRY_PERIOD_MS):
            dropped += 1
            continue
        sign = 1.0 if outer_strikes else -1.0
        dt_s = (t_ms[e] - t_ms[e - 1]) / 1000.0
        out["strike_s"].append(t_ms[b] / 1000.0)
        out["frame_s"].append(t_ms[e] / 1000.0)
        out["foot"].append("outer" if outer_strikes else "inner")
        out["interleg_rad"].append(sign * hip[e])
        out["interleg_rate_rad_s"].append(sign * (hip[e] - hip[e - 1]) / dt_s)
        out["body_rate_rad_s"].append(rate[e])
    arr = {k: np.asarray(v, dtype=float) for k, v in out.items() if k != "foot"}
    return MeasuredEndStates(strike_s=arr["strike_s"], frame_s=arr["frame_s"],
                             striking_foot=tuple(out["foot"]), interleg_rad=arr["interleg_rad"],
                             interleg_rate_rad_s=arr["interleg_rate_rad_s"],
                             body_rate_rad_s=arr["body_rate_rad_s"], dropped=dropped)


def read_end_states(directory: Path | str, params: Path | str | None = None) -> MeasuredEndStates:
    """The end states of a recording (`maxloop log --out`) or a simulation run (`maxloop sim`'s
    runs/<time>/): units from `params` (default the run's own params.toml if it has one, else
    the default file), a run's encoder zeros from its run.json. A directory without good
    frames, or frames without a heel strike that has an end state, is one UserError."""
    directory = Path(directory)
    if params is None and (directory / "params.toml").is_file():
        params = directory / "params.toml"
    tr, _ = load_recording(directory)
    units = load_units(params)
    truth = load_truth(directory)
    if truth is not None:
        units = truth.units(units)
    ends = measured_end_states(tr, units)
    if not len(ends):
        raise UserError(f"{directory}: {len(tr)} telemetry frames but no heel strike with an end "
                        f"state ({ends.dropped} strikes dropped for gaps in the frames)",
                        "give the log of a walk of at least two steps")
    return ends
