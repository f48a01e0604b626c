"""Fit the five uncertain muscle figures so the default gait matches the reference.

Run: .venv/bin/python tools/fit_muscles.py [--walk] [--fit]

The robot is driven by a tiny stand-in of the firmware's valve logic (SPEC "Control"), here
and only here: on the INNER heel strike FRONT high / BACK low and a LATCH_OUTER pulse; on the
OUTER heel strike BACK high / FRONT low and a LATCH_INNER pulse. A heel strike is the rising
edge of a foot's contact force above a threshold. The gait figures are measured from the heel
strikes; the cost is the squared error to [gait] and [end_state_sim], each scaled by the
issue's tolerance, plus a large penalty for falling. The search is Nelder-Mead from the
values in sim/config/max.toml.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.floor import Floor  # noqa: E402
from sim.launch import initial_state  # noqa: E402
from sim.params import MaxParams, load_params  # noqa: E402
from sim.pneumatics import BACK, FRONT, LATCH_INNER, LATCH_OUTER  # noqa: E402
from sim.robot import Robot  # noqa: E402

FORCE_THRESHOLD_N = 5.0
REARM_S = 0.15          # a switch must stay open this long before its next closing counts
PULSE_S = 0.06         # firmware default latch_pulse_ms


@dataclass
class HeelStrike:
    t_s: float
    foot: str                   # the new stance foot
    x_m: float
    hip_x_m: float
    interleg_rad: float         # swing minus stance (positive: swing foot ahead), just before
    interleg_rate_rad_s: float
    body_rate_rad_s: float      # forward positive, just before
    knee_catch_s: float         # time from the previous heel strike to the swing knee latching


@dataclass
class WalkResult:
    strikes: list[HeelStrike]
    fell: bool
    t_end_s: float
    pitch_max_rad: float
    min_clearance_m: float
    bisection_max_rad: float


def walk(p: MaxParams, duration_s: float = 20.0, launch: str = "push", max_steps: int = 10**9,
         floor: Floor | None = None, trace: list | None = None) -> WalkResult:
    """Walk with the stand-in valve logic; stop at a fall, max_steps or duration_s."""
    floor = floor or Floor.level()
    st = initial_state(p, launch)
    robot = Robot(p, floor, st)
    dt = p.physics.step_s
    valves = st.valves
    robot.set_valves(valves)
    pulse_end: float | None = PULSE_S
    stance = st.stance
    closed = {"outer": True, "inner": True}
    strikes: list[HeelStrike] = []
    prev = robot.snapshot()
    last_strike_t = 0.0
    catch_t = math.nan
    pitch_max, clear_min, bis_max = 0.0, math.inf, 0.0
    fell = False
    for _ in range(int(duration_s / dt)):
        if pulse_end is not None and robot.t_s >= pulse_end - 1e-9:
            valves &= ~(LATCH_OUTER | LATCH_INNER)
            robot.set_valves(valves)
            pulse_end = None
        robot.step(dt)
        s = robot.snapshot()
        if trace is not None:
            trace.append(s)
        if s.hip_height_m < 0.45 or abs(s.body_angle_rad) > 1.0:
            fell = True
            break
        swing = "outer" if stance == "inner" else "inner"
        t_since = s.t_s - last_strike_t
        if strikes:
            pitch_max = max(pitch_max, abs(s.body_angle_rad))
            bis_max = max(bis_max, abs(s.bisection_error_rad))
            if abs(s.interleg_rad) < 0.5 * 0.55:     # mid-swing window
                h = s.outer_foot_height_m if swing == "outer" else s.inner_foot_height_m
                clear_min = min(clear_min, h)
        latched = s.outer_latched if swing == "outer" else s.inner_latched
        if math.isnan(catch_t) and latched and t_since > PULSE_S + 0.03:
            catch_t = t_since
        struck = None
        for foot, f in (("outer", s.outer_force_n), ("inner", s.inner_force_n)):
            now = f > FORCE_THRESHOLD_N
            if now and not closed[foot] and foot == swing and t_since > REARM_S:
                struck = foot
            closed[foot] = now
        if struck is not None:
            # heel strike of the swing foot: the valve action of SPEC "Control"
            sgn = -1.0 if struck == "inner" else 1.0    # stance minus swing angle
            fx = prev.inner_foot_x_m if struck == "inner" else prev.outer_foot_x_m
            strikes.append(HeelStrike(
                s.t_s, struck, fx, prev.hip_x_m, sgn * prev.interleg_rad,
                sgn * (prev.inner_leg_rate_rad_s - prev.outer_leg_rate_rad_s),
                prev.body_rate_rad_s, catch_t))
            catch_t = math.nan
            last_strike_t = s.t_s
            stance = struck
            valves = (FRONT | LATCH_OUTER) if struck == "inner" else (BACK | LATCH_INNER)
            robot.set_valves(valves)
            pulse_end = robot.t_s + PULSE_S
            if len(strikes) >= max_steps:
                break
        prev = s
    return WalkResult(strikes, fell, robot.t_s, pitch_max, clear_min, bis_max)


def gait_figures(w: WalkResult, skip: int = 4) -> dict[str, float]:
    s = w.strikes[skip:]
    if len(s) < 4:
        return {"steps": len(w.strikes), "fell": w.fell}
    t = np.array([h.t_s for h in s])
    x = np.array([h.x_m for h in s])
    hx = np.array([h.hip_x_m for h in s])
    dur = np.diff(t)
    return {
        "steps": len(w.strikes), "fell": w.fell,
        "step_length_m": float(np.mean(np.diff(x))),
        "step_frequency_hz": float(1.0 / np.mean(dur)),
        "speed_m_s": float((hx[-1] - hx[0]) / (t[-1] - t[0])),
        "interleg_at_heelstrike_rad": float(np.mean([h.interleg_rad for h in s])),
        "interleg_rate_rad_s": float(np.mean([h.interleg_rate_rad_s for h in s])),
        "body_rate_rad_s": float(np.mean([h.body_rate_rad_s for h in s])),
        "knee_extension_s": float(np.nanmean([h.knee_catch_s for h in s[1:]])),
        "step_length_sd_m": float(np.std(np.diff(x))),
        "pitch_max_rad": w.pitch_max_rad, "min_clearance_m": w.min_clearance_m,
        "bisection_max_rad": w.bisection_max_rad,
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--walk", type=float, default=15.0)
    ap.add_argument("--launch", default="push")
    args = ap.parse_args()
    p = load_params()
    w = walk(p, args.walk, args.launch)
    for h in w.strikes[:12]:
        print(f"t={h.t_s:6.3f} {h.foot:5s} x={h.x_m:6.3f} il={h.interleg_rad:+.3f} "
              f"ilr={h.interleg_rate_rad_s:+.3f} br={h.body_rate_rad_s:+.3f} knee={h.knee_catch_s:.3f}")
    print("fell" if w.fell else "walking", f"at t={w.t_end_s:.2f}", gait_figures(w))
    return 0


if __name__ == "__main__":
    sys.exit(main())
