#!/usr/bin/env python3
"""A log's end states just before heel strike, read as the robot measures them (Table V's
prototype column): hip encoder, its rate differenced over the last 20 ms frame interval, gyro,
in the last frame before the foot switch closes (host/end_states.py, docs/telemetry.md).

    .venv/bin/python tools/end_states.py DIR [--params FILE] [--skip-steps N]

DIR is a recording (`maxloop log --out`) or a simulation run (runs/<time>/ of `maxloop sim`).
Prints a markdown table: per striking foot and both, the strikes read and the mean ± s.d. of
the three figures after the first N strikes (default the file's `[gait_metrics]
steady_skip_steps`, the launch), beside Table V's prototype column. The units (encoder
resolution and zeros, gyro) come from FILE (default: the run's params.toml, else the default
parameter file), a run's encoder zeros from its run.json.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml  # noqa: E402
from maxloop.core.errors import UserError  # noqa: E402
from maxloop.host.end_states import FIGURES, read_end_states  # noqa: E402
from maxloop.sim.studies.spread import prototype_cells  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("directory", type=Path, help="a recording or a maxloop sim run directory")
    p.add_argument("--params", type=Path, default=None, help="parameter file for the units")
    p.add_argument("--skip-steps", type=int, default=None, help="strikes left out at the start")
    args = p.parse_args(argv)
    if args.skip_steps is not None and args.skip_steps < 0:
        p.error("give --skip-steps 0 or more")
    params = args.params
    if params is None:
        own = args.directory / "params.toml"
        params = own if own.is_file() else DEFAULT_PARAMS_PATH
    doc = read_toml(params)
    skip = args.skip_steps if args.skip_steps is not None else int(doc["gait_metrics"]["steady_skip_steps"])
    ends = read_end_states(args.directory, params)
    if len(ends) <= skip + 1:
        raise UserError(f"{args.directory}: {len(ends)} heel strikes read, {skip} left out as the launch",
                        "give a longer log, or a smaller --skip-steps")
    feet = np.array(ends.striking_foot)[skip:]
    print(f"End states just before heel strike read from {args.directory}'s telemetry, mean ± s.d. "
          f"over the strikes after the first {skip} ({ends.dropped} dropped for gaps):\n")
    print("| striking foot | strikes | interleg angle (rad) | interleg rate (rad/s) | body rate (rad/s) |")
    print("|---|---|---|---|---|")
    for name, sel in (("outer", feet == "outer"), ("inner", feet == "inner"), ("both", feet == feet)):
        cells = []
        for f in FIGURES:
            v = getattr(ends, f)[skip:][sel]
            cells.append(f"{v.mean():.3f} ± {v.std(ddof=1):.3f}" if v.size > 1 else "-")
        print(f"| {name} | {int(sel.sum())} | " + " | ".join(cells) + " |")
    if doc.get("end_state_prototype"):
        print(f"| **prototype (Table V)** | | {prototype_cells(doc['end_state_prototype'])} |")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except UserError as err:                 # a bad log or parameter file: one message
        print(f"end_states: {err.cause}\n  fix: {err.fix}", file=sys.stderr)
        raise SystemExit(2) from None
