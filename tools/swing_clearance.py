"""Where in the swing the swing foot is closest to the floor: one steady swing, row by row.

Walks the closed loop (the firmware library with the plant) on level floor and prints one
swing of the outer foot after `--after` seconds every 25 ms: the foot's height above the floor
(the arc's lowest point), the knee flexion, the thigh and shank angles (forward positive:
a positive shank angle has the foot behind the knee), the interleg angle, and which part of
the arc is lowest: its front end (the toe, while the shank is turned back beyond the arc's
half angle) or a point inside the arc. Then, over every steady swing, the least height in each
of the three phases: knee flexing (lift-off to the knee's largest flexion), knee extending
(from there to the knee locked), and knee locked (to touch-down). docs/plant.md, "The foot".

The walk has the robot's spread of the parameter file unless `--no-spread` (docs/plant.md's
figures are without it).

Run: .venv/bin/python tools/swing_clearance.py [--params FILE] [--set SECTION.KEY=VALUE ...] [--no-spread]
"""
from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml  # noqa: E402
from maxloop.core.errors import UserError  # noqa: E402
from maxloop.sim.loop.spread import without_spread  # noqa: E402
from maxloop.sim.plant.floor import Floor  # noqa: E402
from maxloop.sim.studies.sweep import cosim_at, parse_axis  # noqa: E402

CONTACT_N = 1.0          # a foot is on the floor above this normal force
LOCKED_RAD = 0.002       # the knee counts as locked below this flexion
EDGE_S = 0.03            # lift-off and touch-down themselves are left out of the phase minima


def swings(t: np.ndarray, force: np.ndarray, after_s: float) -> list[tuple[int, int]]:
    """(lift-off, touch-down) sample indices of each swing that starts after `after_s`."""
    on = force > CONTACT_N
    edges = np.flatnonzero(np.diff(on.astype(int)))
    out = []
    for a, b in itertools.pairwise(edges):
        if on[a] and not on[a + 1] and t[a] > after_s and t[b] - t[a] > 0.3:
            out.append((a + 1, b + 1))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--no-spread", action="store_true", help="walk without the robot's spread")
    ap.add_argument("--after", type=float, default=8.0, help="print the first swing after this time")
    args = ap.parse_args()
    try:
        point = {}
        for setting in args.set:
            axis = parse_axis(setting)
            point[axis.name] = axis.values[0]
        doc = read_toml(args.params)
        if args.no_spread:
            doc = without_spread(doc)
        run = cosim_at(doc, str(args.params), point, seed=0, floor=Floor.level()).run(max_time_s=args.seconds)
    except UserError as err:
        print(f"swing_clearance: {err}", file=sys.stderr)
        return 2
    tr, half = run.truth, doc["foot_arc"]["half_angle_rad"]
    t = tr["t_s"]
    found = [(f, s) for f in ("outer", "inner")
             for s in swings(t, tr[f"{f}_force_n"], min(args.after, args.seconds / 2))]
    if run.gait.fall is not None or not found:
        print(f"no steady swing to show: {run.gait.fall or 'no swing found'}")
        return 1
    a, b = next(s for f, s in found if f == "outer")
    print(f"one swing of the outer foot from t = {t[a]:.3f} s ({t[b] - t[a]:.3f} s long)")
    print("   t s  height mm  knee rad  thigh rad  shank rad  interleg rad  lowest")
    for i in range(a, b, 25):
        thigh, knee = tr["outer_leg_angle_rad"][i], tr["outer_knee_rad"][i]
        shank = thigh + knee
        where = "toe (front end)" if shank > half else ("heel (rear end)" if shank < -half else "inside")
        print(f"{t[i] - t[a]:6.3f} {tr['outer_foot_height_m'][i] * 1e3:9.2f} {knee:9.3f} {thigh:10.3f} "
              f"{shank:10.3f} {tr['interleg_rad'][i]:13.3f}  {where}")
    phases: dict[str, list[float]] = {"knee flexing": [], "knee extending": [], "knee locked": []}
    where_min: list[tuple[float, float, float]] = []
    for foot, (a, b) in found:
        h, k = tr[f"{foot}_foot_height_m"][a:b], tr[f"{foot}_knee_rad"][a:b]
        ts = t[a:b] - t[a]
        inner = (ts > EDGE_S) & (ts < ts[-1] - EDGE_S)
        peak = int(np.argmax(k))
        locked_after = np.flatnonzero((k < LOCKED_RAD) & (np.arange(len(k)) > peak))
        lock = int(locked_after[0]) if locked_after.size else len(k)
        idx = np.arange(len(k))
        for name, sel in (("knee flexing", idx < peak), ("knee extending", (idx >= peak) & (idx < lock)),
                          ("knee locked", idx >= lock)):
            m = sel & inner
            if m.any():
                phases[name].append(float(h[m].min()))
        j = int(np.flatnonzero(inner)[np.argmin(h[inner])])
        where_min.append((ts[j] / ts[-1], float(k[j]), ts[lock] - ts[j] if lock < len(k) else np.nan))
    print(f"\nover {len(found)} swings after {min(args.after, args.seconds / 2):g} s, least height per phase:")
    for name, values in phases.items():
        if values:
            print(f"  {name:15s} {min(values) * 1e3:5.2f} mm (mean of the swings' least {np.mean(values) * 1e3:5.2f} mm)")
    frac, knee, before = np.mean(where_min, axis=0)
    print(f"the least height comes at {frac:.2f} of the swing, knee flexed {knee:.2f} rad, "
          f"{before * 1e3:.0f} ms before the knee locks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
