#!/usr/bin/env python3
"""The fault table of docs/faults.md: each fault of sim/loop/faults.py injected once into the
default walker's steady gait (at 5 s of a 25 s walk, seed 0, without the robot's spread:
docs/sim.md), with what the firmware did.

    .venv/bin/python tools/fault_table.py            # prints the markdown table

Each row: the fault, whether the firmware noticed (a fault code or the FAULT state) and how
fast, the valve byte it ended with (0 = the safe state), and how the walk ended.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.sim.loop.config import load_loop_config  # noqa: E402
from maxloop.sim.loop.spread import SOURCES  # noqa: E402
from maxloop.sim.loop.cosim import Cosim  # noqa: E402
from maxloop.sim.loop.faults import parse_fault  # noqa: E402
from maxloop.sim.loop.report import build_summary  # noqa: E402
from maxloop.sim.plant.params import load_params  # noqa: E402

FAULTS = (
    "switch-stuck-open:foot=outer", "switch-stuck-closed:foot=outer", "switch-chatter:foot=inner,hz=100",
    "switch-bounce:foot=inner,ms=30", "encoder-dead:encoder=hip", "encoder-noise:encoder=hip,p=0.05",
    "gyro-stuck", "gyro-bias:rad_s=0.5", "gyro-saturate", "valve-stuck-open:valve=front",
    "valve-stuck-shut:valve=front", "valve-stuck-open:valve=latch_outer", "valve-stuck-shut:valve=latch_inner",
    "chain-wear:rad_per_step=0.002", "supply-drift:mpa_per_s=-0.02", "canister-empty", "uart-corrupt:p=0.001",
    "uart-cut", "brownout", "push:j=3", "push:j=-3",
)
SECONDS = 25.0


def row(spec: str) -> str:
    params, loop = load_params(), load_loop_config().without_spread(SOURCES)   # the deterministic walker
    cosim = Cosim(params, loop, seed=0, faults=(parse_fault(spec),))
    result = cosim.run(max_time_s=SECONDS)
    summary = build_summary(result)
    f = summary["faults"][0]
    detected = f"yes, {f['time_to_detect_s']:.2f} s ({f['fault_code']})" if f["detected"] else "no"
    safe = "yes (all valves off)" if f["safe_state_end"] else f"no (valves 0x{f['valves_end']:x})"
    after = sum(1 for s in result.gait.steps if s.start_s >= f["at_s"])
    ended = (f"falls ({summary['fall_kind']}, {summary['fall_time_s'] - f['at_s']:.1f} s after)"
             if summary["fell"] else
             f"stops ({summary['stopped_time_s'] - f['at_s']:.1f} s after)" if summary["stopped_time_s"]
             else f"walks on ({after} steps after)")
    return f"| `{spec}` | {detected} | {f['firmware_state_end']} | {safe} | {ended} |"


def main() -> int:
    print("| fault (at 5 s) | detected, after | firmware state at the end | safe state at the end | walk |")
    print("|---|---|---|---|---|")
    for spec in FAULTS:
        print(row(spec), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
