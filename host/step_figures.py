"""Per-step gait figures read from telemetry alone: what a fit compares (docs/fit.md).

The same code reads a robot's recording and a simulated walk's telemetry, so the two are
measured alike. From the decoded frames (host/replay.py `Traces`) in physical units
(host/units.py):

- A **heel strike** is the firmware changing its stance state (INNER_STANCE <-> OUTER_STANCE,
  docs/telemetry.md): the foot of the new state has struck. It is seen at the first frame in
  the new state, so its time is known to one frame (20 ms); every figure below takes its
  times from frames the same way, so the offset is common to the log and the model.
- A **step** runs from one heel strike to the next. A step with a frame gap (lost frames,
  more than MAX_FRAME_GAP_MS between two frames) or a firmware reset inside it is dropped.
  The first `skip_steps` steps (the launch) are left out.
- Its figures: `period_s` (strike to strike); `interleg_at_heelstrike_rad`, the hip encoder's
  angle in the last frame before the strike that ends it, signed positive with the swing leg
  ahead; `body_rate_at_heelstrike_rad_s`, the gyro in that frame; `knee_extension_s`, from
  the step's start until the swing knee (inner knee encoder, or the mean of the two outer
  knee encoders), having flexed beyond `knee_flexed_rad`, is back below `knee_extended_rad`
  (the crossing interpolated between frames; the thresholds are [gait_metrics]'s, as for the
  plant's truth in sim/loop/gait.py).
- Its traces, on PHASE_POINTS phases 0, 1/N, ... of the step (time from its strike over its
  period, interpolated between frames): `interleg` (signed as above), `swing_knee` and
  `body_rate`.

A figure's summary is taken over the steps on each stance leg apart (`period_s.inner`,
`interleg.outer`, ...: the one inner and the two outer legs differ, and their steps alternate):
its mean and its standard error, the per-step standard
deviation over sqrt(steps), with the telemetry's quantisation (a frame for a time, a count for
an angle, a code for the gyro; uniform, q / sqrt(12)) added in quadrature to the deviation, so
a walk that repeats itself exactly still has the resolution of its record as its spread.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from maxloop.firmware.firmware import State
from maxloop.host.replay import Traces
from maxloop.host.telemetry import TELEMETRY_PERIOD_MS
from maxloop.host.units import Units

STATE_INNER_STANCE, STATE_OUTER_STANCE = int(State.INNER_STANCE), int(State.OUTER_STANCE)
MAX_FRAME_GAP_MS = 3 * TELEMETRY_PERIOD_MS    # a longer silence inside a step drops the step
PHASE_POINTS = 20
SCALARS = ("period_s", "interleg_at_heelstrike_rad", "knee_extension_s",
           "body_rate_at_heelstrike_rad_s")
TRACES = ("interleg", "swing_knee", "body_rate")
STANCES = ("inner", "outer")
UNITS = {"period_s": "s", "interleg_at_heelstrike_rad": "rad", "knee_extension_s": "s",
         "body_rate_at_heelstrike_rad_s": "rad/s", "interleg": "rad", "swing_knee": "rad",
         "body_rate": "rad/s"}


@dataclass(frozen=True)
class StepFigures:
    """The figures of every step kept (one entry per step), the traces (steps x PHASE_POINTS)."""

    start_s: np.ndarray
    stance: tuple[str, ...]                 # "inner" | "outer": the leg the step stands on
    scalars: dict[str, np.ndarray]          # SCALARS -> per step (nan: knee did not re-extend)
    traces: dict[str, np.ndarray]           # TRACES -> (steps, PHASE_POINTS)
    resolution: dict[str, float]            # figure -> quantisation step of its record
    skipped_steps: int                      # launch steps left out
    dropped_steps: int                      # steps with a frame gap or a reset inside
    phase: np.ndarray = field(default_factory=lambda: np.arange(PHASE_POINTS) / PHASE_POINTS)

    @property
    def steps(self) -> int:
        return len(self.start_s)

    def summary(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """`figure.stance` -> (mean, standard error) over the steps on that stance leg (the
        inner and the outer legs differ, so their steps are not one population); a scalar
        figure gives arrays of shape (), a trace one value per phase. The standard error is
        nan with fewer than two steps."""
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        on = np.array(self.stance)
        for leg in STANCES:
            sel = on == leg
            for name, values in list(self.scalars.items()) + list(self.traces.items()):
                out[f"{name}.{leg}"] = mean_and_error(values[sel], self.resolution[name])
        return out

    def steps_on(self, leg: str) -> int:
        return sum(s == leg for s in self.stance)

    def as_dict(self) -> dict:
        """Per-step figures for fit.json (lists; nan as None)."""
        def clean(a: np.ndarray) -> list:
            return [None if not math.isfinite(v) else float(v) for v in np.ravel(a)]
        return {
            "steps": self.steps, "skipped_steps": self.skipped_steps,
            "dropped_steps": self.dropped_steps,
            "start_s": clean(self.start_s), "stance": list(self.stance),
            **{k: clean(v) for k, v in self.scalars.items()},
        }


def mean_and_error(values: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean over steps (axis 0, nan left out) and its standard error with the quantisation
    floor (module text)."""
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.nansum(np.where(ok, v, 0.0), axis=0) / np.maximum(n, 1), np.nan)
        dev = np.where(ok, v - mean, 0.0)
        var = np.where(n > 1, (dev ** 2).sum(axis=0) / np.maximum(n - 1, 1), np.nan)
        err = np.sqrt(var + resolution ** 2 / 12.0) / np.sqrt(n)
    return mean, np.where(n > 1, err, np.nan)


def heel_strikes(tr: Traces) -> np.ndarray:
    """Frame indices where the firmware changed its stance state (the first frame in the
    new state)."""
    s = tr.state
    walking = (s == STATE_INNER_STANCE) | (s == STATE_OUTER_STANCE)
    change = walking[1:] & walking[:-1] & (s[1:] != s[:-1])
    return np.flatnonzero(change) + 1


def step_figures(tr: Traces, units: Units, knee_flexed_rad: float, knee_extended_rad: float,
                 skip_steps: int, max_steps: int | None = None) -> StepFigures:
    """The figures of the steps after the first `skip_steps` (at most `max_steps` of them)."""
    t = tr.time_s
    angles = np.column_stack(units.angles_rad([tr.counts[:, k] for k in range(4)]))
    rate = np.asarray(units.gyro.rate_rad_s(tr.gyro_x16), dtype=float)
    hip = angles[:, 0]
    inner_knee = angles[:, 1]
    outer_knee = 0.5 * (angles[:, 2] + angles[:, 3])
    strikes = heel_strikes(tr)
    dtick = np.diff(tr.tick_ms)
    kept: list[tuple[int, int]] = []
    dropped = 0
    for a, b in zip(strikes[:-1], strikes[1:]):
        gaps = dtick[a:b]
        if (gaps <= 0).any() or (gaps > MAX_FRAME_GAP_MS).any():
            dropped += 1
            continue
        kept.append((int(a), int(b)))
    skipped = min(skip_steps, len(kept))
    kept = kept[skipped:]
    if max_steps is not None:
        kept = kept[:max_steps]
    scal: dict[str, list[float]] = {k: [] for k in SCALARS}
    trc: dict[str, list[np.ndarray]] = {k: [] for k in TRACES}
    starts: list[float] = []
    stance: list[str] = []
    phase = np.arange(PHASE_POINTS) / PHASE_POINTS
    for a, b in kept:
        inner = tr.state[a] == STATE_INNER_STANCE
        sign = 1.0 if inner else -1.0              # hip angle with the swing leg ahead
        swing_knee = outer_knee if inner else inner_knee
        period = float(t[b] - t[a])
        starts.append(float(t[a]))
        stance.append("inner" if inner else "outer")
        scal["period_s"].append(period)
        scal["interleg_at_heelstrike_rad"].append(sign * float(hip[b - 1]))
        scal["body_rate_at_heelstrike_rad_s"].append(float(rate[b - 1]))
        scal["knee_extension_s"].append(
            _extension_s(t[a:b + 1], swing_knee[a:b + 1], knee_flexed_rad, knee_extended_rad))
        ph = (t[a:b + 1] - t[a]) / period
        trc["interleg"].append(np.interp(phase, ph, sign * hip[a:b + 1]))
        trc["swing_knee"].append(np.interp(phase, ph, swing_knee[a:b + 1]))
        trc["body_rate"].append(np.interp(phase, ph, rate[a:b + 1]))
    count_rad = max(e.rad_per_count for e in units.encoders)
    frame_s = TELEMETRY_PERIOD_MS / 1000.0
    resolution = {"period_s": frame_s, "interleg_at_heelstrike_rad": count_rad,
                  "knee_extension_s": frame_s, "body_rate_at_heelstrike_rad_s":
                  units.gyro.rad_s_per_code, "interleg": count_rad, "swing_knee": count_rad,
                  "body_rate": units.gyro.rad_s_per_code}
    return StepFigures(
        start_s=np.array(starts),
        stance=tuple(stance),
        scalars={k: np.array(v, dtype=float) for k, v in scal.items()},
        traces={k: (np.array(v) if v else np.empty((0, PHASE_POINTS))) for k, v in trc.items()},
        resolution=resolution, skipped_steps=skipped, dropped_steps=dropped, phase=phase)


def _extension_s(t: np.ndarray, knee: np.ndarray, flexed: float, extended: float) -> float:
    """Time from t[0] until the knee, once beyond `flexed`, is back below `extended` (the
    crossing interpolated between the two frames around it); nan if it never is."""
    over = np.flatnonzero(knee > flexed)
    if not over.size:
        return math.nan
    after = np.flatnonzero(knee[over[0]:] < extended)
    if not after.size:
        return math.nan
    j = over[0] + after[0]                     # first frame below; j - 1 was above
    k0, k1 = knee[j - 1], knee[j]
    frac = (k0 - extended) / (k0 - k1) if k0 != k1 else 1.0
    return float(t[j - 1] + frac * (t[j] - t[j - 1]) - t[0])
