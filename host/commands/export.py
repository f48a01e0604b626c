"""`maxloop export RUN --mcap`: a run for the robotics tools people already use.

    maxloop export runs/20261215-120000 --mcap             # writes RUN/run.mcap
    maxloop export runs/20261215-120000 --mcap --out walk.mcap

The MCAP file holds the truth at every physics step (1 kHz), the decoded telemetry (50 Hz),
the valve and heel-strike events and the run's summary, as JSON channels that Foxglove and
PlotJuggler open, and the robot as a Foxglove 3D scene (30 Hz), all on the wall clock of the
run (docs/export.md). Needs the optional `mcap` package (maxloop[mcap]) and for the scene
foxglove-sdk (maxloop[foxglove]).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from maxloop.core.errors import UserError
from maxloop.host.output import add_json_option


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("export", help="export a run as MCAP (Foxglove, PlotJuggler)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, metavar="RUN", help="a run directory of maxloop sim")
    p.add_argument("--mcap", action="store_true", help="write an MCAP file (the one format so far)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="the file to write (default RUN/run.mcap)")
    add_json_option(p, "what was written: the file and the message count per topic")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from maxloop.host.export_mcap import export_mcap
    from maxloop.host.output import emit_json, result_console

    if not args.mcap:
        raise UserError("no export format given", "add --mcap")
    out = args.out or args.run / "run.mcap"
    counts = export_mcap(args.run, out)
    console = result_console(args)
    console.print(f"wrote {out}: " + ", ".join(f"{n} {topic}" for topic, n in counts.items()))
    if not counts.get("/scene"):
        console.print("no 3D scene (/scene, /tf): install foxglove-sdk, "
                      ".venv/bin/pip install 'maxloop[foxglove]'")
    emit_json(args, {"file": str(out), "messages": counts})
    return 0
