"""The spread table's walks read twice: the plant's truth and the robot's telemetry.

`walk_truth_and_measured` runs a walk of sim/studies/spread.py's table and gives, beside the
truth's end states of the steps after the launch (`interleg_rad`, ...), the same steps' end
states as the telemetry shows them (host/end_states.py: `measured.interleg_rad`, ...) and their
difference, telemetry minus truth (`chain.interleg_rad`, ...): what the measurement chain
(encoder counts, the 50 Hz frames, the gyro's ADC, noise and averaging, the switch and its
debounce) adds to each step. A truth step is paired with the first telemetry strike of the
same foot within PAIR_WINDOW_S after its touch-down; a step without one is left out of the
telemetry's figures (counted in `unpaired`).

    tools/spread_table.py --measured    # the table with both readings
"""
from __future__ import annotations

from typing import Any

import numpy as np

from maxloop.host.end_states import FIGURES, measured_end_states
from maxloop.host.replay import traces_from_frames
from maxloop.host.sim_truth import SimTruth
from maxloop.host.telemetry import decode_all
from maxloop.host.units import units_from_dict
from maxloop.sim.studies.spread import SpreadWalk, run_spread_walk, truth_end_states

# the firmware accepts a strike `debounce_ms` (5) after the contact and the next frame shows
# it up to 20 ms later; a bounced switch can take longer. Less than any step.
PAIR_WINDOW_S = 0.1
READINGS = (("truth", ""), ("telemetry", "measured."), ("telemetry - truth", "chain."))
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
    for f in FIGURES:
        truth = np.asarray(out[f], dtype=float)
        got = getattr(ends, f)
        out[f"measured.{f}"] = [float(got[j]) for i, j in enumerate(paired) if j >= 0]
        out[f"chain.{f}"] = [float(got[j] - truth[i]) for i, j in enumerate(paired) if j >= 0]
    out["unpaired"] = int(sum(j < 0 for j in paired))
    return out


def pair_steps(touchdown_s, foot, strike_s: np.ndarray, striking_foot) -> list[int]:
    """For each truth step (its ending touch-down time and swinging foot), the index of the
    telemetry end state of the same strike, or -1."""
    out = []
    for t, f in zip(touchdown_s, foot):
        near = [j for j in np.flatnonzero((strike_s >= t) & (strike_s < t + PAIR_WINDOW_S))
                if striking_foot[j] == f]
        out.append(int(near[0]) if near else -1)
    return out
