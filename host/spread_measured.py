"""The spread table's walks read twice: the plant's truth and the robot's telemetry.

`walk_truth_and_measured` runs a walk of sim/studies/spread.py's table and gives, beside the
truth's end states of the steps after the launch (`interleg_rad`, ...), the same steps' end
states as the telemetry shows them (host/end_states.py: `measured.interleg_rad`, ...) and their
difference, telemetry minus truth (`chain.interleg_rad`, ...): what the measurement chain
(encoder counts, the 50 Hz frames, the gyro's ADC, noise and averaging, the switch and its
debounce) adds to each step. The difference is split in two at the end-state frame's
instants (the truth at tick T for the frame of tick T, docs/sim.md's columns):

- `quantisation.*`: telemetry minus the truth at those instants: the angle against the truth
  at the frame, the rate against the truth's own difference over the same 20 ms, the body
  rate against the truth's mean over the frame's `gyro_avg_samples` ticks (counts, ADC codes,
  gyro noise);
- `timing.*`: the truth at those instants minus the truth's end state: how much the state
  changes between the frame (and its 20 ms difference, its 16 ms gyro average) and the
  touch-down, up to a frame later. A truth step is paired with the first telemetry strike of the
same foot within PAIR_WINDOW_S after its touch-down; a step without one is left out of the
telemetry's figures (counted in `unpaired`).

    tools/spread_table.py --measured    # the table with both readings
"""
from __future__ import annotations

from typing import Any

import numpy as np

from maxloop.host.end_states import FIGURES, MeasuredEndStates, measured_end_states
from maxloop.host.replay import traces_from_frames
from maxloop.host.sim_truth import SimTruth
from maxloop.host.telemetry import TELEMETRY_PERIOD_MS, decode_all
from maxloop.host.units import units_from_dict
from maxloop.sim.studies.spread import SpreadWalk, run_spread_walk, truth_end_states

# the firmware accepts a strike `debounce_ms` (5) after the contact and the next frame shows
# it up to 20 ms later; a bounced switch can take longer. Less than any step.
PAIR_WINDOW_S = 0.1
READINGS = (("truth", ""), ("telemetry", "measured."), ("telemetry - truth", "chain."),
            ("of it quantisation", "quantisation."), ("of it timing", "timing."))
TABLE_FIGURES = tuple(p + f for _, p in READINGS for f in FIGURES)


def walk_truth_and_measured(spec: SpreadWalk) -> dict[str, Any]:
    """The walk's truth end states (as sim/studies/spread.py `walk_end_states`), the telemetry's
    of the same steps and their differences (module text)."""
    cosim, result = run_spread_walk(spec)
    out: dict[str, Any] = {"sources": spec.sources, "seed": spec.seed,
                           **truth_end_states(cosim, result)}
    frames, _ = decode_all(result.uart)
    units = SimTruth({}, result.meta).units(units_from_dict(dict(spec.doc), spec.source))
    ends = measured_end_states(traces_from_frames(frames), units)
    steps = result.gait.steps[cosim.loop.gait.steady_skip_steps:]
    paired = pair_steps([s.start_s + s.duration_s for s in steps],
                        [s.swing_foot for s in steps], ends.strike_s, ends.striking_foot)
    at_frames = truth_at_frames(result.truth, ends, int(result.meta["firmware_params"]["gyro_avg_samples"]))
    for f in FIGURES:
        truth = np.asarray(out[f], dtype=float)
        got, at = getattr(ends, f), at_frames[f]
        pairs = [(i, j) for i, j in enumerate(paired) if j >= 0]
        out[f"measured.{f}"] = [float(got[j]) for i, j in pairs]
        out[f"chain.{f}"] = [float(got[j] - truth[i]) for i, j in pairs]
        out[f"quantisation.{f}"] = [float(got[j] - at[j]) for i, j in pairs]
        out[f"timing.{f}"] = [float(at[j] - truth[i]) for i, j in pairs]
    out["unpaired"] = int(sum(j < 0 for j in paired))
    return out


def truth_at_frames(truth: dict[str, np.ndarray], ends: MeasuredEndStates,
                    gyro_avg_samples: int) -> dict[str, np.ndarray]:
    """The truth's end-state figures at each end state's frame instants (module text)."""
    row = {int(t): i for i, t in enumerate(truth["tick_ms"])}
    out: dict[str, list[float]] = {f: [] for f in FIGURES}
    for frame_s, foot in zip(ends.frame_s, ends.striking_foot):
        sign = 1.0 if foot == "outer" else -1.0      # as host/end_states.py signs the hip angle
        tick = int(round(frame_s * 1000))
        e, e1 = row[tick], row[tick - TELEMETRY_PERIOD_MS]
        phi = truth["interleg_rad"]
        out["interleg_rad"].append(sign * float(phi[e]))
        out["interleg_rate_rad_s"].append(sign * float(phi[e] - phi[e1]) / (TELEMETRY_PERIOD_MS / 1000.0))
        out["body_rate_rad_s"].append(float(np.mean(truth["body_rate_rad_s"][e - gyro_avg_samples + 1:e + 1])))
    return {f: np.asarray(v, dtype=float) for f, v in out.items()}


def pair_steps(touchdown_s, foot, strike_s: np.ndarray, striking_foot) -> list[int]:
    """For each truth step (its ending touch-down time and swinging foot), the index of the
    telemetry end state of the same strike, or -1."""
    out = []
    for t, f in zip(touchdown_s, foot):
        near = [j for j in np.flatnonzero((strike_s >= t) & (strike_s < t + PAIR_WINDOW_S))
                if striking_foot[j] == f]
        out.append(int(near[0]) if near else -1)
    return out
