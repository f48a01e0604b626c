"""`maxloop sweep`: does the robot still walk, and how, as a parameter changes?

Walks the closed loop (real firmware, the plant) once per value of each `--set` parameter
(several `--set`: every combination), in parallel, with a progress bar; prints one row per
walk beside the reference and writes `runs/sweep-<timestamp>/` with sweep.csv, sweep.json and
sweep.png (docs/sweep.md).

  maxloop sweep --set body.com_forward_m=-0.002:0.003:6
  maxloop sweep --set foot.forward_offset_m=0.005,0.01,0.015 --set firmware.debounce_ms=1,5
  maxloop sweep --set floor.step_m=-0.01,-0.005,0.002,0.005
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from core.errors import UserError
from host.outdir import make_out_dir

DEFAULT_SECONDS = 30.0
DEFAULT_MAX_WALKS = 200
RUNS_DIR = Path("runs")
# (summary key, column heading, digits)
COLUMNS = (("steps", "steps", 0), ("step_length_m", "step m", 3),
           ("step_frequency_hz", "freq Hz", 3), ("speed_m_s", "speed m/s", 3),
           ("interleg_at_heelstrike_rad", "interleg rad", 3),
           ("end_state.body_rate_rad_s", "body rate rad/s", 2),
           ("body_pitch_max_rad", "|pitch| rad", 3), ("min_clearance_m", "clear mm", 1),
           ("knee_extension_s", "knee s", 3), ("co2_per_step_mg", "CO2 mg/step", 0))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sweep", help="walk once per parameter value and compare the gaits",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--set", dest="settings", action="append", required=True, metavar="NAME=VALUES",
                   help="a parameter (SECTION.KEY of the parameter file, firmware.NAME, or a floor "
                        "floor.step_m / floor.slope_rad / floor.random_m) and its values: "
                        "V1,V2,... or START:STOP:COUNT; repeat for a grid")
    p.add_argument("--seconds", type=float, default=DEFAULT_SECONDS, metavar="S",
                   help=f"simulated time of each walk (default {DEFAULT_SECONDS:g} s)")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed of every walk (default 0)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file the values are changed in (default sim/config/max.toml)")
    p.add_argument("--launch", choices=("push", "standing"), default="push")
    p.add_argument("--floor", default="level", metavar="SPEC", help="as for maxloop sim")
    p.add_argument("--target", choices=("host", "pic"), default="host",
                   help="the firmware build every walk runs on: the host library (default) or "
                        "the PIC image in gpsim, one per worker process (make firmware pil)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="walks run at once (default: one per CPU core)")
    p.add_argument("--max-walks", type=int, default=DEFAULT_MAX_WALKS, metavar="N",
                   help=f"refuse a grid of more walks than this (default {DEFAULT_MAX_WALKS})")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/sweep-<timestamp>)")
    p.add_argument("--no-plots", action="store_true", help="skip sweep.png")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from host.commands.sim import parse_floor
    from core.config import DEFAULT_PARAMS_PATH, read_toml
    from sim.plant.params import params_from_mapping
    from sim.studies.sweep import Sweep, parse_axis, write_sweep

    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UserError(f"--seconds {args.seconds} is not a duration", "give a positive --seconds")
    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs {args.jobs} is not a number of processes", "give --jobs 1 or more")
    axes = [parse_axis(s) for s in args.settings]
    walks = math.prod(len(a.values) for a in axes)
    if walks > args.max_walks:
        raise UserError(f"the grid has {walks} walks, more than --max-walks {args.max_walks}",
                        "give fewer values, or raise --max-walks")
    source = args.params or DEFAULT_PARAMS_PATH
    doc = read_toml(source)
    params = params_from_mapping(doc, str(source))       # the unchanged file must load too
    floor = parse_floor(args.floor)
    out_dir = args.out or RUNS_DIR / time.strftime("sweep-%Y%m%d-%H%M%S")

    if args.target == "pic":
        from binding.pic import check_available
        check_available()
    sweep = Sweep(doc, str(source), axes, seconds=args.seconds, seed=args.seed,
                  launch=args.launch, floor=floor,
                  target=args.target)   # a bad value fails before anything is written
    make_out_dir(out_dir)             # before the walks: an unwritable place fails now, not after
    console = Console()
    if not console.is_terminal:       # a log file or a pipe: room for every column
        console = Console(width=160)
    with Progress(TextColumn("[bold]sweeping[/bold]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("walks"), TimeElapsedColumn(), console=console) as bar:
        task = bar.add_task("sweep", total=walks)
        result = sweep.run(args.jobs, progress=lambda done, total: bar.update(task, completed=done))
    console.print(sweep_table(result, params))
    try:
        written = write_sweep(out_dir, result)
        if not args.no_plots and result.rows:
            from sim.studies.plots import plot_sweep
            written.append(plot_sweep(out_dir / "sweep.png", result, params))
    except OSError as err:
        raise UserError(f"cannot write the sweep to {out_dir}: {err}",
                        "give a writable --out directory") from None
    console.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written))
    if not result.complete:
        console.print(f"[yellow]interrupted: {len(result.rows)} of {result.points} walks done "
                      "(written above)[/yellow]")
        return 130
    return 0


def sweep_table(result: Any, params: Any) -> Table:
    """One row per walk; a figure outside the issue's tolerance of the reference in red."""
    from sim.loop.report import reference_of

    refs = {key: reference_of(params, key) for key, _, _ in COLUMNS}
    energy_ref = params.raw.get("energy", {})          # [energy] of the reference: CO2 per step
    table = Table(title=f"{len(result.rows)} walks of {result.settings['seconds']:g} s "
                        f"(figures over the steady steps)")
    for axis in result.axes:
        table.add_column(axis.name, justify="right")
    for _, heading, _ in COLUMNS:
        table.add_column(heading, justify="right")
    table.add_column("fell / stopped")
    ref_row = ["reference"] + [""] * (len(result.axes) - 1)
    for key, _, digits in COLUMNS:
        ref = refs[key][0] if refs[key] else energy_ref.get(key)
        ref_row.append("" if ref is None else f"{ref:.{digits}f}")
    table.add_row(*ref_row, "", style="dim")
    for row in result.rows:
        cells = [f"{row[a.name]:g}" for a in result.axes]
        cells += [_cell(row[key], key, digits, refs[key]) for key, _, digits in COLUMNS]
        if row["fell"]:
            cells.append(f"[red]{row['fall_kind']} at {row['fall_time_s']:.1f} s[/red]")
        elif row["stopped_time_s"] is not None:
            cells.append(f"[yellow]stopped at {row['stopped_time_s']:.1f} s[/yellow]")
        else:
            cells.append("no")
        table.add_row(*cells)
    return table


def _cell(value: Any, key: str, digits: int, ref: tuple[float, float] | None) -> str:
    """A figure; red when it lies outside `ref` = (reference, tolerance)."""
    if value is None:
        return "-"
    if key == "min_clearance_m":
        return f"{1e3 * value:.{digits}f}"
    text = f"{value:.{digits}f}"
    if ref is not None and abs(value - ref[0]) > ref[1]:
        return f"[red]{text}[/red]"
    return text
