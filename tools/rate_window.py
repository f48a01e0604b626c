#!/usr/bin/env python3
"""The interleg-rate window of docs/plant.md ("Item 2"): starts at the deterministic walker's
fixed point on the end-state section with only the interleg rate changed (-2.0..0 rad/s in
steps of 0.25), holding the body rate, the stance leg's rate or the swing leg's rate
(sim/studies/rate_window.py), and each start's outcome.

    .venv/bin/python tools/rate_window.py [--params FILE] [--hold body,stance,swing]

Prints the markdown table (one column per hold) and, per hold, how many starts walk.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml  # noqa: E402
from maxloop.core.errors import UserError  # noqa: E402
from maxloop.sim.studies.basin import fixed_point  # noqa: E402
from maxloop.sim.studies.rate_window import HOLDS, ISSUE_RATES_RAD_S, rate_window  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH, help="parameter file")
    p.add_argument("--hold", default=",".join(HOLDS), help="which states to hold, comma-separated")
    args = p.parse_args(argv)
    holds = args.hold.split(",")
    for h in holds:
        if h not in HOLDS:
            raise UserError(f"--hold {h}: no such state", f"give --hold from {','.join(HOLDS)}")
    doc = read_toml(args.params)
    fixed = fixed_point(doc, str(args.params))
    print(f"fixed point: interleg {fixed.interleg_rad:.4f} rad, interleg rate "
          f"{fixed.interleg_rate_rad_s:.4f}, body rate {fixed.body_rate_rad_s:.4f}, stance rate "
          f"{fixed.stance_rate_rad_s:.4f} rad/s\n")
    table = {h: rate_window(doc, str(args.params), fixed, h) for h in holds}
    print("| interleg rate rad/s | " + " | ".join(f"{h} rate held: start (stance, swing rad/s), outcome" for h in holds) + " |")
    print("|---|" + "---|" * len(holds))
    for i, rate in enumerate(ISSUE_RATES_RAD_S):
        cells = [f"{r['stance_rate_rad_s']:.2f}, {r['swing_rate_rad_s']:.2f}: {r['outcome']}"
                 for r in (table[h][i] for h in holds)]
        print(f"| {rate:+.2f} | " + " | ".join(cells) + " |")
    print("| walks | " + " | ".join(f"{sum(r['outcome'] == 'walks' for r in table[h])} of "
                                    f"{len(ISSUE_RATES_RAD_S)}" for h in holds) + " |")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except UserError as err:                 # a bad parameter file or hold: one message
        print(f"rate_window: {err.cause}\n  fix: {err.fix}", file=sys.stderr)
        raise SystemExit(2) from None
