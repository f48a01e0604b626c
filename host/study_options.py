"""The options every study that walks many times shares (sweep, stability, basin, survival):
where the walks run, what is injected into them, which firmware build walks, and (sweep,
survival, and `maxloop sim` too) which sources of the robot's spread are off."""
from __future__ import annotations

import argparse

from maxloop.core.errors import UserError


def add_spread_options(p: argparse.ArgumentParser) -> None:
    """--no-spread and --spread-off SOURCES (sim/loop/spread.py, docs/sim.md "The robot's spread")."""
    from maxloop.sim.loop.spread import SOURCES
    p.add_argument("--spread-off", action="append", default=[], metavar="SOURCES",
                   help="turn these sources of the robot's spread off: a comma-separated list of "
                        + ", ".join(SOURCES) + " (or all; repeatable; levels in [spread])")
    p.add_argument("--no-spread", action="store_true",
                   help="no robot's spread at all (the same as --spread-off all): a seed then "
                        "changes only the sensor noise, and the walk is the deterministic walker's")


def spread_off(args: argparse.Namespace) -> tuple[str, ...]:
    """The sources the command line turns off, in SOURCES order; a bad name is a UserError."""
    from maxloop.sim.loop.spread import SOURCES, parse_sources
    if getattr(args, "no_spread", False):
        return SOURCES
    off = {s for text in getattr(args, "spread_off", []) for s in parse_sources(text)}
    return tuple(s for s in SOURCES if s in off)


def add_walk_options(p: argparse.ArgumentParser, *, target: bool = False, spread: bool = False,
                     inject: bool = True) -> None:
    """--inject (unless inject=False), --scheduler, --jobs (and --target host|pic where the
    study offers it, the spread's options where its walks have the robot's spread)."""
    if inject:
        p.add_argument("--inject", action="append", default=[], metavar="SPEC",
                       help="inject a fault into every walk, KIND[:KEY=VALUE,...] (repeatable; docs/faults.md)")
    add_scheduler_options(p)
    if target:
        p.add_argument("--target", choices=("host", "pic"), default="host",
                       help="the firmware build every walk runs on: the host library (default) or "
                            "the PIC image in gpsim, one per worker process (make firmware pil)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="walks run at once (default: one per CPU core)")
    if spread:
        add_spread_options(p)


def add_scheduler_options(p: argparse.ArgumentParser) -> None:
    """--scheduler, --worker-timeout and the TLS files: where a study's work runs, one set for
    every study that offers Dask (the walking studies and `pointmass basin`)."""
    p.add_argument("--scheduler", default=None, metavar="local|tcp://HOST:PORT",
                   help="run the walks on Dask: a LocalCluster on this machine, or a running "
                        "scheduler, tcp:// or tls:// (the cluster extra; docs/basin.md \"Where the walks run\")")
    add_cluster_options(p)


def scheduler_options(args: argparse.Namespace) -> None:
    """Check --scheduler, --worker-timeout and the TLS files before any work (UserError)."""
    from maxloop.sim.studies.executor import check_scheduler
    check_scheduler(args.scheduler)
    cluster_options(args)


def add_cluster_options(p: argparse.ArgumentParser) -> None:
    """--worker-timeout and the TLS files of a --scheduler tls://... (docs/basin.md)."""
    from maxloop.sim.studies.executor import DEFAULT_WORKER_TIMEOUT_S
    p.add_argument("--worker-timeout", type=float, default=DEFAULT_WORKER_TIMEOUT_S, metavar="S",
                   help="with --scheduler: give up (exit 3) when the scheduler has no worker for S "
                        f"seconds, at the start or after losing them all (default {DEFAULT_WORKER_TIMEOUT_S:g})")
    for flag, what in (("--tls-ca-file", "the CA certificate"), ("--tls-cert", "this client's certificate"),
                       ("--tls-key", "this client's private key")):
        p.add_argument(flag, default=None, metavar="FILE",
                       help=f"with --scheduler tls://...: {what} (PEM; default: Dask's configuration)")


def cluster_options(args: argparse.Namespace) -> None:
    """Check --worker-timeout and hand it and the TLS files to the executor."""
    import math
    from maxloop.sim.studies.executor import ClusterOptions, set_cluster_options
    timeout = args.worker_timeout
    if not (math.isfinite(timeout) and 0 < timeout <= 24 * 3600):
        raise UserError(f"--worker-timeout {timeout:g} is not a time to wait",
                        "give seconds above 0, at most a day")
    set_cluster_options(ClusterOptions(timeout, args.tls_ca_file, args.tls_cert, args.tls_key))


def walk_options(args: argparse.Namespace) -> tuple:
    """Check them before any walk; returns the injected faults (sim/loop/faults.py FaultSpec)."""
    from maxloop.sim.loop.faults import parse_fault

    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs {args.jobs} is not a number of processes", "give --jobs 1 or more")
    scheduler_options(args)
    spread_off(args)                 # a bad source name fails before any walk
    return tuple(parse_fault(f) for f in getattr(args, "inject", ()))


# ---- one walk length for every command that walks (docs/options.md) --------------------------
DEFAULT_WALK_SECONDS = 60.0      # the walk `make sim` reports: the README's figures are of it
MAX_WALK_STEPS = 100_000         # ~28 h of walking; a canister lasts ~2150 steps
MAX_WALK_SECONDS = 24 * 3600.0
LAUNCH_ROOM_S = 10.0             # --steps alone: the launch, then each step at half the study's rate


def add_walk_length_options(p: argparse.ArgumentParser, each: bool = False,
                            inf: bool = False) -> None:
    """--seconds S and --steps N, one meaning everywhere: a walk stops after S seconds of
    simulated time or after N complete steps, whichever comes first; neither given: the
    default walk of DEFAULT_WALK_SECONDS. `each`: the command walks many times (every walk
    has that length); `inf`: --seconds inf is allowed (a walk until Ctrl-C)."""
    who = "each walk: " if each else ""
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help=f"{who}simulated time limit (default {DEFAULT_WALK_SECONDS:g} s, or enough "
                        "for --steps" + ("; inf: until Ctrl-C, with --realtime" if inf else "") + ")")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help=f"{who}stop after N complete steps (default: walk for --seconds)")


def walk_length(args: argparse.Namespace, step_frequency_hz: float, *, min_s: float = 0.0,
                allow_inf: bool = False) -> tuple[float, int | None]:
    """(simulated time limit, step limit) of the options, checked before any walk."""
    import math

    steps, seconds = getattr(args, "steps", None), getattr(args, "seconds", None)
    if steps is not None and not 1 <= steps <= MAX_WALK_STEPS:
        raise UserError(f"--steps {steps} is not a number of steps a walk can take",
                        f"give --steps from 1 to {MAX_WALK_STEPS}")
    if seconds is not None:
        if math.isinf(seconds) and seconds > 0 and allow_inf:
            return seconds, steps
        if not (math.isfinite(seconds) and 0 < seconds <= MAX_WALK_SECONDS):
            raise UserError(f"--seconds {seconds} is not a duration",
                            f"give --seconds above 0, at most {MAX_WALK_SECONDS:g}"
                            + (" (or inf with --realtime)" if allow_inf else ""))
        if seconds < min_s:
            raise UserError(f"--seconds {seconds:g} is too short for this study",
                            f"give --seconds {min_s:g} or more (default {DEFAULT_WALK_SECONDS:g})")
        return seconds, steps
    if steps is not None:
        return max(min_s, LAUNCH_ROOM_S + 2.0 * steps / step_frequency_hz), steps
    return DEFAULT_WALK_SECONDS, None


def check_require_names(requirements: list, names: list[str], what: str) -> None:
    """Refuse a --require on a name that is not among `names`, naming the nearest ones (a
    UserError, exit 2), before anything walks."""
    import difflib

    for req in requirements:
        if req.name not in names:
            near = difflib.get_close_matches(req.name, names, n=3, cutoff=0.5)
            near += [n for n in names if n not in near and req.name.split(".")[-1] in n][:3 - len(near)]
            raise UserError(f"--require {req.text}: {req.name!r} is not a key of {what}",
                            (f"did you mean {' or '.join(near)}? " if near else "")
                            + f"the names: {', '.join(names[:40])}"
                            + (f" and {len(names) - 40} more" if len(names) > 40 else ""))


def add_require_option(p: argparse.ArgumentParser, names: tuple[str, ...], what: str) -> None:
    """--require NAME OP NUMBER on a study's figures (`names`; host/gate.py's syntax)."""
    p.add_argument("--require", action="append", default=[], metavar="EXPR",
                   help=f"NAME OP NUMBER {what} must meet, NAME one of " + ", ".join(names)
                        + "; repeatable; exit 1 when one fails")


def study_gate(figures: dict, requirements: list, what: str) -> dict:
    """A study's gate on its figures: passed, what failed, the checks (docs/gate.md)."""
    from maxloop.host.gate import check_requirement
    checks = [check_requirement(figures, r, what) for r in requirements]
    failed = [f"{c.what} ({c.why})" for c in checks if not c.passed]
    return {"passed": not failed, "failed": failed, "checks": [c.as_dict() for c in checks],
            "figures": figures}


def study_verdict(gate: dict) -> str:
    """A study's verdict line (basin, survival, fit): printed as its closing line, and alone
    under --quiet; what was checked when it passed, what failed and why when not."""
    if not gate["passed"]:
        return "[red]gate: FAILED: " + "; ".join(gate["failed"]) + "[/red]"
    if not gate["checks"]:
        return "gate: passed (no --require given: nothing checked)"
    return "gate: passed (" + ", ".join(c["check"] for c in gate["checks"]) + ")"
