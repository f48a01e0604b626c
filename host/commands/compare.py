"""`maxloop compare`: what changed between two runs, or two firmware builds?

    maxloop compare RUN_A RUN_B                                # two runs/<time>/ of maxloop sim
    maxloop compare --firmware-rev HEAD~1 --firmware-rev HEAD  # walk both builds, then compare
    maxloop compare --firmware-lib old.so --firmware-lib new.so --steps 30

Prints the two summaries side by side with B - A against the gait tolerances, the
step-by-step differences (steps.csv), the valve events paired, and what differs in how the
runs were made (firmware parameters, library). With two firmware builds it first walks each
(same seed, parameters, floor; `--no-plots`) into OUT/a and OUT/b. Exit 0 when every
toleranced figure is within its tolerance and both or neither fell, 1 otherwise, 2 on a user
error, 130 when interrupted (docs/compare.md).
"""
from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Any


from maxloop.core.errors import UserError
from maxloop.host.study_options import add_spread_options, add_walk_length_options
from maxloop.host.output import add_format_options, add_json_option

RUNS_DIR = Path("runs")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("compare", help="compare two runs or two firmware builds",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="*", type=Path, metavar="RUN",
                   help="two run directories of maxloop sim (A, then B); or none with two firmwares")
    # one list for both options, so that A and B are in the order given
    p.add_argument("--firmware-rev", dest="firmwares", action="append", default=[], metavar="REV",
                   type=lambda v: ("--firmware-rev", v),
                   help="a git revision whose firmware to build and walk; give two (A, then B)")
    p.add_argument("--firmware-lib", dest="firmwares", action="append", default=[], metavar="PATH",
                   type=lambda v: ("--firmware-lib", v),
                   help="a host firmware library to walk; give two, or one and one --firmware-rev")
    p.add_argument("--repo", type=Path, default=None, metavar="DIR",
                   help="the git repository of --firmware-rev (default: this maxloop checkout)")
    add_walk_length_options(p, each=True)
    p.add_argument("--target", choices=("host", "pic"), default="host",
                   help="each walk: the firmware build that walks, the host library (default) or "
                        "the PIC image in gpsim (--firmware-lib A/B only: a PIC image is one build)")
    p.add_argument("--inject", action="append", default=[], metavar="SPEC",
                   help="each walk: inject a fault, as for maxloop sim (repeatable; docs/faults.md)")
    p.add_argument("--require", action="append", default=[], metavar="EXPR",
                   help="each walk: NAME OP NUMBER on its summary.json, as for maxloop sim; "
                        "exit 1 when A or B fails one")
    p.add_argument("--seed", type=int, default=0,
                   help="each walk: seed of the sensor noise and the robot's spread (default 0)")
    add_spread_options(p)
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="each walk: parameter file (default sim/config/max.toml)")
    p.add_argument("--launch", choices=("push", "standing"), default="push",
                   help="each walk: initial state (default push)")
    p.add_argument("--floor", default="level", metavar="SPEC", help="each walk: floor, as for maxloop sim")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the two walks go, as DIR/a and DIR/b (default runs/compare-<timestamp>)")
    add_json_option(p, "the comparison")
    add_format_options(p)
    p.add_argument("--detail", action="store_true",
                   help="also print the step-by-step tables (steps.csv pairs, valve events)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from maxloop.host.compare import compare_runs
    from maxloop.host.output import emit_json, print_fitted, result_console, status_console, verdict_console

    console, status, verdict = result_console(args), status_console(args=args), verdict_console()
    firmwares = list(args.firmwares)       # (option, value), A first
    if args.runs and firmwares:
        raise UserError("give either two run directories or two firmwares, not both",
                        "maxloop compare RUN_A RUN_B, or maxloop compare --firmware-rev A --firmware-rev B")
    if args.runs and (args.inject or args.require or args.steps is not None or args.seconds is not None
                      or args.target != "host"):
        raise UserError("--inject, --require, --steps, --seconds and --target go with the walks of "
                        "two firmwares", "compare RUN_A RUN_B as they were walked, or give two firmwares")
    if args.runs:
        if len(args.runs) != 2:
            raise UserError(f"{len(args.runs)} run directories given", "give exactly two: RUN_A RUN_B")
        a_dir, b_dir = args.runs
    elif len(firmwares) == 2:
        a_dir, b_dir = walk_both(args, firmwares, status)
    else:
        raise UserError(f"{len(firmwares)} firmwares and no run directories given",
                        "give RUN_A RUN_B, or two of --firmware-rev / --firmware-lib")
    comparison = compare_runs(a_dir, b_dir)
    for title, headers, rows, keys, key_width in tables(comparison, args.detail):
        print_fitted(console, args, title, headers, rows, keys, key_width=key_width)
    if not args.detail:
        for line in summary_lines(comparison):
            console.print(line, markup=False, highlight=False)
    if comparison.passed:
        verdict.print("compare: within the tolerances (passed)")
    else:
        verdict.print("[red]compare: outside the tolerance: "
                     + ", ".join(f.key for f in comparison.outside) + "[/red]")
    emit_json(args, comparison.as_dict())
    walks_failed = max(getattr(args, "walk_codes", [0]))
    return 0 if comparison.passed and not walks_failed else 1


def walk_both(args: argparse.Namespace, firmwares: list[tuple[str, str]], status) -> tuple[Path, Path]:
    """Walk the two firmwares with the same settings into OUT/a and OUT/b."""
    from maxloop.host.outdir import make_out_dir, new_run_dir
    from maxloop.host.commands import sim

    parser = argparse.ArgumentParser(prog="maxloop")
    sim.register(parser.add_subparsers(dest="command", required=True))

    if args.out is not None:
        make_out_dir(args.out)
    out = args.out or new_run_dir(RUNS_DIR, "compare-")
    dirs, codes = [], []
    for name, (option, value) in zip(("a", "b"), firmwares):
        argv = ["sim", "--seed", str(args.seed), "--launch", args.launch, "--floor", args.floor,
                "--out", str(out / name), "--no-plots", "--allow-fall", "--quiet", option, value]
        if args.steps is not None:
            argv += ["--steps", str(args.steps)]
        if args.seconds is not None:
            argv += ["--seconds", str(args.seconds)]
        argv += ["--target", args.target] + [a for f in args.inject for a in ("--inject", f)]
        argv += [a for r in args.require for a in ("--require", r)]
        if args.params is not None:
            argv += ["--params", str(args.params)]
        argv += (["--no-spread"] if args.no_spread else []) + [
            a for text in args.spread_off for a in ("--spread-off", text)]
        if args.repo is not None and option == "--firmware-rev":
            argv += ["--repo", str(args.repo)]
        sim_args = parser.parse_args(argv)
        sim_args.argv = getattr(args, "argv", None)
        status.print(f"walking {name.upper()}: {option} {value}")
        with contextlib.redirect_stdout(sys.stderr):     # the walk's table is status here
            codes.append(sim.run(sim_args))
        dirs.append(out / name)
    args.walk_codes = codes             # a walk's gate (--require) counts in the exit code
    return dirs[0], dirs[1]


def _v(value: Any, digits: int = 4) -> str:
    """A value in `digits` significant figures (yes/no for a bool, - for none)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


Fitted = tuple  # (title, headers, rows, keys, key_width): host/output.py print_fitted's arguments


def tables(c, detail: bool = False) -> list[Fitted]:
    """The summary (the run figures, what differs in how the runs were made, one line each
    for the steps and the valve events) and, with `detail`, the step-by-step tables."""
    rows = []
    for f in c.figures:
        verdict = {True: " [green]ok[/green]", False: " [red]OUTSIDE[/red]", None: ""}[f.within]
        tolerance = (_v(f.tolerance) if f.tolerance is not None or not verdict else "") + verdict
        rows.append(([f.label, _v(f.a), _v(f.b), _v(f.diff), tolerance.strip()], None))
    out: list[Fitted] = [(f"A = {c.a}   B = {c.b}",
                          [("figure", "left"), ("A", "right"), ("B", "right"), ("B - A", "right"),
                           ("tolerance", "right")], rows, 1, 24)]
    if c.settings:
        out.append(("how the runs were made: what differs",
                    [("setting", "left"), ("A", "left"), ("B", "left")],
                    [([key, _v(va), _v(vb)], None) for key, (va, vb) in c.settings.items()], 1, None))
    if not detail:
        return out
    out.append((f"steps.csv, step k of A against step k of B: {c.steps['paired']} pairs "
                f"({c.steps['steps_a']} steps in A, {c.steps['steps_b']} in B)",
                [("column", "left"), ("largest |B - A|", "right"), ("mean B - A", "right"),
                 ("tolerance", "right"), ("first step beyond", "right")],
                [([col, _v(e["max_abs_diff"]), _v(e["mean_diff"]), _v(e.get("tolerance")),
                   _v(e.get("first_step_beyond"))], None)
                 for col, e in c.steps.get("columns", {}).items()], 1, None))
    out.append(("valve events (the truth trace), k-th of A paired with k-th of B",
                [("valve", "left"), ("edge", "left"), ("events A", "right"), ("events B", "right"),
                 ("largest |shift| s", "right"), ("mean shift s", "right")],
                [([v["valve"], v["edge"], str(v["events_a"]), str(v["events_b"]),
                   _v(v["max_abs_shift_s"]), _v(v["mean_shift_s"])], None) for v in c.valves], 2, None))
    return out


def summary_lines(c) -> list[str]:
    """The step-by-step comparison in two lines (the tables behind --detail)."""
    cols = c.steps.get("columns", {})
    beyond = [col for col, e in cols.items() if e.get("first_step_beyond") is not None]
    shifts = [v["max_abs_shift_s"] for v in c.valves if v["max_abs_shift_s"] is not None]
    counts = sum(v["events_a"] != v["events_b"] for v in c.valves)
    return [f"steps: {c.steps['paired']} pairs ({c.steps['steps_a']} in A, {c.steps['steps_b']} in B); "
            + (f"beyond the tolerance: {', '.join(beyond)}" if beyond else
               f"no column of {len(cols)} beyond its tolerance"),
            f"valve events: {len(c.valves)} valve edges compared, {counts} with other counts; "
            + (f"largest shift {max(shifts):.4f} s" if shifts else "no shift")
            + " (--detail: the step-by-step tables)"]
