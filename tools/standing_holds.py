"""Random operator holds of the standing launch: how many walk 20 s (docs/plant.md, "What does not
reach its target").

Draws --holds holds uniformly (seeded): stance angle -0.08..0.02 rad, swing angle -0.05..0.25 rad,
stance and swing leg rates each 0.1..0.6 rad/s, outer knee 0.05..0.6 rad, FRONT 0.3..0.6 MPa,
and walks each 20 s from the standing launch with the robot's spread of seed 0 (as `maxloop sim
--launch standing`). A hold walks when it neither falls nor stops. Prints the file's own hold
(walks, steps) and the count.

Run: .venv/bin/python tools/standing_holds.py [--params FILE] [--holds N] [--seed S] [--jobs N]
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml  # noqa: E402
from maxloop.sim.studies.sweep import cosim_at  # noqa: E402

# launch_standing key -> (low, high) of the uniform draw
RANGES = {"stance_leg_angle_rad": (-0.08, 0.02), "swing_leg_angle_rad": (-0.05, 0.25),
          "stance_leg_rate_rad_s": (0.1, 0.6), "swing_leg_rate_rad_s": (0.1, 0.6),
          "swing_knee_flexion_rad": (0.05, 0.6), "p_front_mpa": (0.3, 0.6)}
WALK_S = 20.0


def walk(job: tuple[dict, str, dict]) -> tuple[bool, int]:
    doc, source, point = job
    result = cosim_at(doc, source, point, seed=0, launch="standing").run(max_time_s=WALK_S)
    return (not result.gait.fell and result.gait.summary().get("stopped_time_s") is None,
            len(result.gait.steps))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH)
    ap.add_argument("--holds", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0, help="of the draws")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    doc, source = read_toml(args.params), str(args.params)
    own, steps = walk((doc, source, {}))
    print(f"the file's hold: {'walks' if own else 'does not walk'} ({steps} steps in {WALK_S:g} s)")
    rng = np.random.default_rng(args.seed)
    jobs = [(doc, source, {f"launch_standing.{k}": float(rng.uniform(lo, hi)) for k, (lo, hi) in RANGES.items()})
            for _ in range(args.holds)]
    with ProcessPoolExecutor(max(1, args.jobs)) as ex:
        walked = sum(ok for ok, _ in ex.map(walk, jobs, chunksize=10))
    print(f"{walked} of {args.holds} random holds walk {WALK_S:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
