#!/usr/bin/env python3
"""The spread table of docs/sim.md ("The robot's spread"): the default walker's end states just
before heel strike, over seeds, with each source of the robot's spread alone, all, and none,
beside Table V's prototype column (sim/studies/spread.py).

    .venv/bin/python tools/spread_table.py [--seeds 20] [--seconds 30] [--jobs 2] [--params FILE]
    .venv/bin/python tools/spread_table.py --floor-levels 0.0003,0.00075,0.001,0.0015
    .venv/bin/python tools/spread_table.py --measured [--seeds 6 --seconds 40 --jobs 1]

Prints the markdown table; the walks run on the studies' executor (--jobs processes). With
--floor-levels: one row per floor roughness (m), every source on, the file's other levels.
With --measured: three lines per set, the end states read from the plant's truth, the same
steps' end states read from the walk's telemetry as the robot measures them (hip encoder,
its rate differenced over the last 20 ms frame interval, gyro, the frame before the foot
switch closes: host/end_states.py) and the per-step difference telemetry minus truth
(host/spread_measured.py).
"""
from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml  # noqa: E402
from maxloop.core.errors import UserError  # noqa: E402
from maxloop.sim.loop.config import loop_config_from_dict  # noqa: E402
from maxloop.sim.loop.spread import SOURCES  # noqa: E402
from maxloop.host.spread_measured import READINGS, TABLE_FIGURES, walk_truth_and_measured  # noqa: E402
from maxloop.sim.studies.spread import markdown, spread_table, walk_end_states  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=20, help="seeds 0..N-1 per set (default 20)")
    p.add_argument("--seconds", type=float, default=30.0, help="simulated time per walk (default 30 s)")
    p.add_argument("--jobs", type=int, default=2, help="walks at once (default 2)")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH, help="parameter file")
    p.add_argument("--floor-levels", default=None, metavar="M,M,...",
                   help="instead: all sources on, the floor's roughness at each of these levels (m)")
    p.add_argument("--measured", action="store_true",
                   help="beside the truth, the end states read from the telemetry and their difference")
    args = p.parse_args(argv)
    if args.seeds < 2 or not args.seconds > 0 or args.jobs < 1:
        p.error("give --seeds 2 or more, --seconds above 0, --jobs 1 or more")
    doc = read_toml(args.params)
    skip = loop_config_from_dict(doc, str(args.params)).gait.steady_skip_steps

    how = dict(walk=walk_truth_and_measured, figures=TABLE_FIGURES) if args.measured \
        else dict(walk=walk_end_states)

    def progress(done: int, total: int) -> None:
        print(f"\r{done}/{total} walks", end="", file=sys.stderr, flush=True)

    if args.floor_levels is None:
        rows = spread_table(doc, str(args.params), range(args.seeds), args.seconds, args.jobs, progress,
                            **how)
    else:
        rows = []
        for text in args.floor_levels.split(","):
            level = float(text)
            changed = copy.deepcopy(doc)
            changed["spread"]["floor_roughness_m"] = level
            loop_config_from_dict(changed, f"{args.params} with floor_roughness_m = {level:g}")  # in range
            (row,) = spread_table(changed, str(args.params), range(args.seeds), args.seconds, args.jobs,
                                  progress, sets=(("all", SOURCES),), **how)
            rows.append({**row, "set": f"all, floor +-{level * 1e3:g} mm"})
    print(file=sys.stderr)
    print(markdown(rows, doc, args.seeds, args.seconds, skip, READINGS if args.measured else ()))
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except UserError as err:                 # a bad parameter file or level: one message
        print(f"spread_table: {err.cause}\n  fix: {err.fix}", file=sys.stderr)
        raise SystemExit(2) from None
