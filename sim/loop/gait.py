"""Gait metrics from the ground-truth trace: steps, their figures, scuffs and falls.

Input: the truth columns of docs/sim.md (`sim.loop.trace`), one row per physics step. Absolute
angles share one sense of rotation, positive forward: clockwise for a walker walking towards
+x. Body pitch is 0 upright and positive leaning forward; a thigh angle is 0 hanging straight
down and positive rotated forward (clockwise, which puts its knee and foot behind the hip). Knee angles
are flexion, positive bent.

- A **heel strike** is a touch-down (normal force rising above `contact_force_n`) of the
  swing foot at least `min_step_length_m` ahead of the stance foot; it becomes the stance
  foot. A stance foot bouncing back onto the floor is no step. When the weight passes to the
  swing foot without a heel strike (it alone touches the floor for `stance_switch_s`), it
  becomes the stance foot silently.
- A **scuff** is the swing foot touching the floor in mid-swing (while |interleg| is below
  `clearance_window_fraction` of its value at the step's start), or touching down less than
  `min_step_length_m` ahead of the stance foot.
- A **step** runs from one heel strike to the next. Its interleg angle is the angle from the
  stance thigh to the swing thigh, positive with the swing leg ahead (stance minus swing
  thigh angle); its end state is the sample just before the
  heel strike that ends it; its clearance the lowest swing-foot height in mid-swing; its knee
  extension time runs from the heel strike that starts it (swing start) until the swing knee,
  having flexed beyond `knee_flexed_rad`, is back below `knee_extended_rad`.
- A **fall** is the hip lower than `fall_hip_height_m` above the floor. It is classified by
  what came before it in the failing step (since the last heel strike, and at least the last
  `scuff_window_s`): a scuff -> "foot_scuff"; else a loaded stance knee bent beyond
  `knee_collapse_rad` -> "knee_collapse"; else "forward" if the hip is ahead of the stance
  foot, "backward" if behind.
- The walker has **stopped** if no heel strike comes for `stall_timeout_s`.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable, Mapping

import numpy as np

from maxloop.sim.loop.config import GaitMetricParams

FALL_KINDS = ("forward", "backward", "knee_collapse", "foot_scuff")
FEET = ("outer", "inner")


@dataclass(frozen=True)
class HeelStrike:
    index: int        # trace row of the first sample in contact
    t_s: float
    foot: str         # "outer" | "inner": the new stance foot
    x_m: float        # where it landed


@dataclass(frozen=True)
class Scuff:
    t_s: float
    foot: str
    kind: str         # "mid_swing_contact" | "short_touchdown"


@dataclass(frozen=True)
class Fall:
    t_s: float
    kind: str         # one of FALL_KINDS


@dataclass(frozen=True)
class StepMetrics:
    start_s: float
    duration_s: float
    swing_foot: str
    length_m: float
    speed_m_s: float
    min_clearance_m: float
    body_pitch_min_rad: float
    body_pitch_max_rad: float
    end_interleg_rad: float               # just before heel strike: the interleg at heel strike
    end_interleg_rate_rad_s: float
    end_body_rate_rad_s: float
    knee_extension_s: float               # nan when the swing knee did not flex and re-extend
    bisection_error_max_rad: float

    @property
    def interleg_at_heelstrike_rad(self) -> float:
        """The study's "interleg angle at heel strike" is the end-state interleg angle."""
        return self.end_interleg_rad


@dataclass(frozen=True)
class GaitResult:
    heel_strikes: tuple[HeelStrike, ...]
    steps: tuple[StepMetrics, ...]
    scuffs: tuple[Scuff, ...]
    fall: Fall | None
    stopped_s: float | None                # time the walker was found stopped, if it did
    duration_s: float
    steady_skip_steps: int

    @property
    def fell(self) -> bool:
        return self.fall is not None

    @property
    def steady(self) -> tuple[StepMetrics, ...]:
        """The steps after the launch transient (all of them if there are too few)."""
        skip = self.steady_skip_steps if len(self.steps) > self.steady_skip_steps else 0
        return self.steps[skip:]

    def summary(self) -> dict:
        """The gait section of summary.json (keys documented in docs/sim.md)."""
        st = self.steady

        def mean(values: list[float]) -> float | None:
            vals = [v for v in values if not math.isnan(v)]
            return float(np.mean(vals)) if vals else None

        durations = [s.duration_s for s in st]
        return {
            "steps": len(self.steps),
            "fell": self.fell,
            "fall_kind": self.fall.kind if self.fall else None,
            "fall_time_s": self.fall.t_s if self.fall else None,
            "stopped_time_s": self.stopped_s,
            "scuffs": len(self.scuffs),
            "steady_steps": len(st),
            "step_length_m": mean([s.length_m for s in st]),
            "step_frequency_hz": 1.0 / float(np.mean(durations)) if st else None,
            "speed_m_s": mean([s.speed_m_s for s in st]),
            "min_clearance_m": min((s.min_clearance_m for s in st), default=None),
            "body_pitch_max_rad": max((max(abs(s.body_pitch_min_rad), abs(s.body_pitch_max_rad))
                                       for s in st), default=None),
            "interleg_at_heelstrike_rad": mean([s.interleg_at_heelstrike_rad for s in st]),
            "end_state": {
                "interleg_rad": mean([s.end_interleg_rad for s in st]),
                "interleg_rate_rad_s": mean([s.end_interleg_rate_rad_s for s in st]),
                "body_rate_rad_s": mean([s.end_body_rate_rad_s for s in st]),
            },
            "knee_extension_s": mean([s.knee_extension_s for s in st]),
            "bisection_error_max_rad": max((s.bisection_error_max_rad for s in st), default=None),
            "duration_s": self.duration_s,
        }

    def steps_as_dicts(self) -> list[dict]:
        return [asdict(s) for s in self.steps]


class StepTracker:
    """Heel strikes and falls, one sample at a time: the loop's online view of the gait.

    `update` costs a few comparisons, so the co-simulation calls it every physics step to know
    when to stop; `analyse` replays the same tracker over the whole trace.
    """

    def __init__(self, params: GaitMetricParams) -> None:
        self.p = params
        self.stance: int | None = None          # 0 outer, 1 inner
        self.in_contact = [False, False]
        self.heel_strikes: list[HeelStrike] = []
        self.touchdown_scuffs: list[Scuff] = []
        self.fall_index: int | None = None
        self.stopped_s: float | None = None
        self._last_event_s = 0.0
        self._alone_since_s: float | None = None

    def update(self, i: int, t_s: float, force_outer_n: float, force_inner_n: float,
               hip_height_m: float, foot_x: Callable[[], tuple[float, float]]) -> None:
        """One sample: time, normal forces, hip height; `foot_x()` gives the feet's (outer,
        inner) forward positions and is called only at a touch-down."""
        p = self.p
        now = (force_outer_n > p.contact_force_n, force_inner_n > p.contact_force_n)
        fresh = self.stance is None
        if fresh and (now[0] or now[1]):
            # at the start: the foot bearing more of the weight stands; a foot already on
            # the floor there has not struck it
            self.stance = 0 if force_outer_n >= force_inner_n else 1
        for f in (0, 1):
            # only the swing foot can strike: a stance foot that bounces or rocks back onto
            # the floor has not taken a step
            if now[f] and not self.in_contact[f] and not fresh and f != self.stance:
                x_outer_m, x_inner_m = foot_x()
                x_f, x_g = (x_outer_m, x_inner_m) if f == 0 else (x_inner_m, x_outer_m)
                if x_f - x_g >= p.min_step_length_m:
                    self.heel_strikes.append(HeelStrike(i, t_s, FEET[f], x_f))
                    self.stance = f
                    self._last_event_s = t_s
                    self._alone_since_s = None
                else:
                    self.touchdown_scuffs.append(Scuff(t_s, FEET[f], "short_touchdown"))
        # the weight passed to the other foot without a heel strike (after a scuff, or a
        # wrong guess at the start): it is the stance foot once it has stood alone a while
        if self.stance is not None and now[1 - self.stance] and not now[self.stance]:
            if self._alone_since_s is None:
                self._alone_since_s = t_s
            elif t_s - self._alone_since_s >= p.stance_switch_s:
                self.stance = 1 - self.stance
                self._alone_since_s = None
        else:
            self._alone_since_s = None
        self.in_contact[0], self.in_contact[1] = now
        if self.fall_index is None and hip_height_m < p.fall_hip_height_m:
            self.fall_index = i
        if (self.stopped_s is None and self.fall_index is None
                and t_s - self._last_event_s > p.stall_timeout_s):
            self.stopped_s = t_s

    @property
    def steps(self) -> int:
        """Completed steps (heel strike to heel strike)."""
        return max(0, len(self.heel_strikes) - 1)

    def watch(self) -> tuple[bool, bool, bool, float]:
        """When the next `update` can do more than note the same contacts again, for a loop
        that calls it only then (sim/native/loop.c): (every sample, a fall is still to be
        found, a stall is still to be found, the last event's time). Besides those, a sample
        matters when a foot's contact (force above `contact_force_n`) differs from
        `in_contact`, and, with a stall to be found, when it is `stall_timeout_s` past the
        last event. Every other sample leaves the tracker as it is: its stance changes only
        at a contact change, and while one foot stands alone it is watched every sample."""
        searching = self.fall_index is None
        return (self._alone_since_s is not None, searching,
                searching and self.stopped_s is None, self._last_event_s)


def analyse(truth: Mapping[str, np.ndarray], params: GaitMetricParams,
            tracker: StepTracker | None = None) -> GaitResult:
    """All gait figures of a run from its truth trace (columns of docs/sim.md).

    `tracker`: a StepTracker that has already been fed every row of this trace (the loop's
    online one); without it the trace is replayed through a new one."""
    t = truth["t_s"]
    n = len(t)
    force = (truth["outer_force_n"], truth["inner_force_n"])
    foot_x = (truth["outer_foot_x_m"], truth["inner_foot_x_m"])
    foot_h = (truth["outer_foot_height_m"], truth["inner_foot_height_m"])
    leg = (truth["outer_leg_angle_rad"], truth["inner_leg_angle_rad"])
    leg_rate = (truth["outer_leg_rate_rad_s"], truth["inner_leg_rate_rad_s"])
    knee = (truth["outer_knee_rad"], truth["inner_knee_rad"])
    hip_x, hip_h = truth["hip_x_m"], truth["hip_height_m"]
    pitch, body_rate = truth["body_angle_rad"], truth["body_rate_rad_s"]
    bis = truth["bisection_error_rad"]

    if tracker is None:
        tracker = StepTracker(params)
        fo, fi, xo, xi = (np.asarray(a).tolist() for a in (force[0], force[1], foot_x[0], foot_x[1]))
        hh, tl = np.asarray(hip_h).tolist(), np.asarray(t).tolist()
        for i in range(n):
            tracker.update(i, tl[i], fo[i], fi[i], hh[i], lambda i=i: (xo[i], xi[i]))
    fall_i = tracker.fall_index
    end_i = fall_i if fall_i is not None else n
    strikes = [h for h in tracker.heel_strikes if h.index < end_i]

    steps: list[StepMetrics] = []
    scuffs: list[Scuff] = [s for s in tracker.touchdown_scuffs
                           if fall_i is None or s.t_s <= t[fall_i]]
    for a, b in zip(strikes, strikes[1:]):
        st = FEET.index(a.foot)
        sw = 1 - st
        i0, i1 = a.index, b.index
        end = i1 - 1                      # the last sample before the heel strike
        phi = leg[st][i0:i1] - leg[sw][i0:i1]
        window = np.abs(phi) < params.clearance_window_fraction * abs(phi[0])
        if window.any():
            clearance = float(foot_h[sw][i0:i1][window].min())
            touching = (force[sw][i0:i1] > params.contact_force_n) & window
            already = any(t[i0] <= s.t_s < t[i1] and s.foot == FEET[sw] for s in scuffs)
            if touching.any() and not already:
                j = i0 + int(np.argmax(touching))
                scuffs.append(Scuff(float(t[j]), FEET[sw], "mid_swing_contact"))
        else:
            clearance = math.nan
        k = knee[sw][i0:i1]
        flexed = np.flatnonzero(k > params.knee_flexed_rad)
        ext_s = math.nan
        if flexed.size:
            after = np.flatnonzero(k[flexed[0]:] < params.knee_extended_rad)
            if after.size:
                ext_s = float(t[i0 + flexed[0] + after[0]] - t[i0])
        duration = float(t[i1] - t[i0])
        steps.append(StepMetrics(
            start_s=float(t[i0]), duration_s=duration, swing_foot=FEET[sw],
            length_m=b.x_m - a.x_m,
            speed_m_s=float(hip_x[i1] - hip_x[i0]) / duration,
            min_clearance_m=clearance,
            body_pitch_min_rad=float(pitch[i0:i1].min()),
            body_pitch_max_rad=float(pitch[i0:i1].max()),
            end_interleg_rad=float(leg[st][end] - leg[sw][end]),
            end_interleg_rate_rad_s=float(leg_rate[st][end] - leg_rate[sw][end]),
            end_body_rate_rad_s=float(body_rate[end]),
            knee_extension_s=ext_s,
            bisection_error_max_rad=float(np.abs(bis[i0:i1]).max()),
        ))
    scuffs.sort(key=lambda s: s.t_s)

    fall = None
    if fall_i is not None:
        fall = Fall(float(t[fall_i]), _classify_fall(truth, params, fall_i, tracker, scuffs))
    return GaitResult(
        heel_strikes=tuple(strikes), steps=tuple(steps), scuffs=tuple(scuffs), fall=fall,
        stopped_s=tracker.stopped_s, duration_s=float(t[-1] - t[0]) if n else 0.0,
        steady_skip_steps=params.steady_skip_steps,
    )


def _classify_fall(truth: Mapping[str, np.ndarray], params: GaitMetricParams, fall_i: int,
                   tracker: StepTracker, scuffs: list[Scuff]) -> str:
    t = truth["t_s"]
    t_fall = float(t[fall_i])
    strikes = [h for h in tracker.heel_strikes if h.index <= fall_i]
    # the failing step (since the last heel strike), or scuff_window_s if that is longer
    since = min(t_fall - params.scuff_window_s, strikes[-1].t_s if strikes else float(t[0]))
    if any(since <= s.t_s <= t_fall for s in scuffs):
        return "foot_scuff"
    i_from = int(np.searchsorted(np.asarray(t[:fall_i + 1]), since))
    # the stance foot at the fall: the last heel strike's foot (or the loaded foot at start)
    stance = FEET.index(strikes[-1].foot) if strikes else (
        0 if truth["outer_force_n"][0] >= truth["inner_force_n"][0] else 1)
    knee = truth[f"{FEET[stance]}_knee_rad"][i_from:fall_i + 1]
    loaded = truth[f"{FEET[stance]}_force_n"][i_from:fall_i + 1] > params.contact_force_n
    if (knee[loaded] > params.knee_collapse_rad).any():
        return "knee_collapse"
    foot_x = truth[f"{FEET[stance]}_foot_x_m"][fall_i]
    return "forward" if truth["hip_x_m"][fall_i] >= foot_x else "backward"
