"""The options every study that walks many times shares (sweep, stability, basin, survival):
where the walks run, what is injected into them, which firmware build walks."""
from __future__ import annotations

import argparse

from core.errors import UserError


def add_walk_options(p: argparse.ArgumentParser, *, target: bool = False, inject: bool = True) -> None:
    """--inject (unless inject=False), --scheduler, --jobs (and --target host|pic where the
    study offers it)."""
    if inject:
        p.add_argument("--inject", action="append", default=[], metavar="SPEC",
                       help="inject a fault into every walk, KIND[:KEY=VALUE,...] (repeatable; docs/faults.md)")
    p.add_argument("--scheduler", default=None, metavar="local|tcp://HOST:PORT",
                   help="run the walks on Dask: a LocalCluster on this machine, or a running "
                        "scheduler (the cluster extra; docs/basin.md \"Where the walks run\")")
    if target:
        p.add_argument("--target", choices=("host", "pic"), default="host",
                       help="the firmware build every walk runs on: the host library (default) or "
                            "the PIC image in gpsim, one per worker process (make firmware pil)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="walks run at once (default: one per CPU core)")


def walk_options(args: argparse.Namespace) -> tuple:
    """Check them before any walk; returns the injected faults (sim/loop/faults.py FaultSpec)."""
    from sim.loop.faults import parse_fault
    from sim.studies.executor import check_scheduler

    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs {args.jobs} is not a number of processes", "give --jobs 1 or more")
    check_scheduler(args.scheduler)
    return tuple(parse_fault(f) for f in getattr(args, "inject", ()))
