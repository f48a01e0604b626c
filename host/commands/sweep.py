"""`maxloop sweep`: does the robot still walk, and how, as a parameter changes?

Walks the closed loop (real firmware, the plant) once per value of each `--set` parameter
(several `--set`: every combination), in parallel, with a progress bar; prints one row per
walk beside the reference and writes `runs/sweep-<timestamp>/` with sweep.csv, sweep.json and
sweep.png (docs/sweep.md).

  maxloop sweep --set body.com_forward_m=-0.002:0.003:6
  maxloop sweep --set foot.forward_offset_m=0.005,0.01,0.015 --set firmware.debounce_ms=1,5
  maxloop sweep --set floor.step_m=-0.01,-0.005,0.002,0.005
  maxloop sweep --set floor.random_m=0.0015 --set floor.seed=0:9:10   (ten random floors)
  maxloop sweep --set floor.step_m=0.002 --set floor.start_m=3:3.28:5  (five gait phases)
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from maxloop.core.errors import UserError, os_error
from maxloop.host.study_options import (add_walk_length_options, add_walk_options, spread_off,
                                        walk_length, walk_options)
from maxloop.host.fwrev import add_firmware_options
from maxloop.host.outdir import make_out_dir, new_run_dir
from maxloop.host.output import add_format_options, add_json_option, print_fitted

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
                        "floor.step_m / floor.slope_rad / floor.random_m, modified by floor.seed "
                        "and floor.start_m) and its values: "
                        "V1,V2,... or START:STOP:COUNT; repeat for a grid")
    add_walk_length_options(p, each=True)
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed of every walk (default 0)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file the values are changed in (default sim/config/max.toml)")
    p.add_argument("--launch", choices=("push", "standing"), default="push",
                   help="initial state of every walk: push (default) or standing")
    p.add_argument("--floor", default="level", metavar="SPEC", help="as for maxloop sim")
    add_walk_options(p, target=True, spread=True)
    p.add_argument("--max-walks", type=int, default=DEFAULT_MAX_WALKS, metavar="N",
                   help=f"refuse a grid of more walks than this (default {DEFAULT_MAX_WALKS})")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/sweep-<timestamp>)")
    p.add_argument("--no-plots", action="store_true", help="skip sweep.png")
    p.add_argument("--allow-fall", action="store_true",
                   help="a walk that falls does not fail the sweep (exit 0 unless a --require fails)")
    p.add_argument("--allow-stop", action="store_true",
                   help="a walk that stops (no heel strike for the stall timeout) does not fail "
                        "the sweep (docs/gate.md)")
    p.add_argument("--require", action="append", default=[], metavar="EXPR",
                   help="NAME OP NUMBER every walk must meet, NAME a sweep.csv column "
                        "(e.g. 'speed_m_s>=0.3'); repeatable; exit 1 when a walk fails one")
    add_json_option(p, "sweep.json (with the gate of every walk)")
    add_format_options(p)
    add_firmware_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from maxloop.sim.plant.floor import Floor
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.loop.spread import doc_without
    from maxloop.sim.plant.params import params_from_mapping
    from maxloop.sim.studies.sweep import FIGURES, Sweep, parse_axis, write_sweep
    from maxloop.host.fwrev import choose_firmware
    from maxloop.host.gate import parse_requirements
    from maxloop.host.study_options import check_require_names
    from maxloop.host.output import result_console, status_console, verdict_console

    faults = walk_options(args)
    axes = [parse_axis(s) for s in args.settings]
    requirements = parse_requirements(args.require)
    check_require_names(requirements, [a.name for a in axes] + list(FIGURES), "a sweep row (sweep.csv)")
    walks = math.prod(len(a.values) for a in axes)
    if walks > args.max_walks:
        raise UserError(f"the grid has {walks} walks, more than --max-walks {args.max_walks}",
                        "give fewer values, or raise --max-walks")
    source = args.params or DEFAULT_PARAMS_PATH
    doc = doc_without(read_toml(source), spread_off(args))   # every walk: the flags' spread
    params = params_from_mapping(doc, str(source))       # the unchanged file must load too
    seconds, steps = walk_length(args, params.gait.step_frequency_hz)
    floor = Floor.parse(args.floor)
    console, status, verdict = result_console(args), status_console(args=args), verdict_console()
    choice = choose_firmware(args, log=status.print)
    if args.target == "pic":
        from maxloop.firmware.pic import check_available
        check_available()                 # the image and the shim, before any walk
    from maxloop.sim.studies.executor import Identity
    identity = Identity.of(source, library=choice.library)   # every worker must see these files

    sweep = Sweep(doc, str(source), axes, seconds=seconds, max_steps=steps, seed=args.seed,
                  launch=args.launch, floor=floor,
                  firmware_lib=str(choice.library) if args.target == "host" else None,
                  # a bad value fails before anything is written
                  faults=faults,
                  target=args.target)
    sweep.settings["spread_off"] = list(spread_off(args))
    if args.out is not None:
        make_out_dir(args.out)        # before the walks: an unwritable place fails now, not after
    out_dir = args.out or new_run_dir(RUNS_DIR, "sweep-")    # never another sweep's
    args.run_dir = out_dir           # what a machine failure keeps (host/cli.py)
    with Progress(TextColumn("[bold]sweeping[/bold]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("walks"), TimeElapsedColumn(), console=status) as bar:
        task = bar.add_task("sweep", total=walks)
        result = sweep.run(args.jobs, progress=lambda done, total: bar.update(task, completed=done),
                           scheduler=args.scheduler, identity=identity)
    print_fitted(console, args, *sweep_table(result, params), keys=len(result.axes))
    gates = gate_rows(result.rows, requirements, args.allow_fall, args.allow_stop)
    try:
        written = write_sweep(out_dir, result)
        written += write_sweep_extras(args, out_dir, source, choice, gates)
        if not args.no_plots and result.rows:
            from maxloop.sim.studies.plots import plot_sweep
            written.append(plot_sweep(out_dir / "sweep.png", result, params))
    except OSError as err:
        raise os_error(err, f"cannot write the sweep to {out_dir}: {err}",
                        "give a writable --out directory") from None
    status.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written))
    failed = [g for g in gates if not g["passed"]]
    for g in failed:
        verdict.print(f"[red]gate failed at {g['point']}: {g['failed']}[/red]")
    from maxloop.host.output import emit_json
    emit_json(args, json.loads((out_dir / "sweep.json").read_text()))
    if not result.complete:
        verdict.print(f"[yellow]interrupted: {len(result.rows)} of {result.points} walks done "
                     "(written above)[/yellow]")
        return 130
    verdict.print(f"gate: {len(gates) - len(failed)} of {len(gates)} walks passed"
                 + ("" if failed else " (passed)"))
    return 1 if failed else 0


def gate_rows(rows, requirements, allow_fall: bool, allow_stop: bool = False) -> list[dict]:
    """The gate of every walk (host/gate.py): its point, passed, and what failed."""
    from maxloop.host.gate import describe, gate_summary
    from maxloop.sim.studies.sweep import FIGURES
    out = []
    for row in rows:
        gate = gate_summary(row, requirements, allow_fall, "a sweep row (sweep.csv)", allow_stop)
        point = {k: v for k, v in row.items() if k not in FIGURES}
        out.append({"point": point, "passed": gate.passed,
                    "failed": "" if gate.passed else describe(gate).removeprefix("gate: FAILED: "),
                    "checks": gate.as_dict()["checks"]})
    return out


def write_sweep_extras(args, out_dir: Path, source, choice, gates: list[dict]) -> list[Path]:
    """The gate and the provenance into sweep.json, params.toml beside it (docs/sweep.md)."""
    from maxloop.host.provenance import copy_params, firmware_section, provenance
    from maxloop.host.run_files import add_to_json
    prov = provenance(getattr(args, "argv", None), firmware=firmware_section(choice.library, choice.origin),
                      params_path=Path(source))
    add_to_json(out_dir / "sweep.json", {
        "gate": {"passed": all(g["passed"] for g in gates), "allow_fall": args.allow_fall,
                 "allow_stop": args.allow_stop,
                 "require": list(args.require), "walks": gates},
        "provenance": prov})
    return [copy_params(Path(source), out_dir)]


def sweep_table(result: Any, params: Any) -> tuple[str, list, list]:
    """One row per walk, a figure outside the issue's tolerance of the reference in red:
    (title, headers, rows) for host/output.py print_fitted, which splits the columns into
    parts that fit the terminal."""
    from maxloop.sim.loop.report import reference_of

    refs = {key: reference_of(params, key) for key, _, _ in COLUMNS}
    energy_ref = params.raw.get("energy", {})          # [energy] of the reference: CO2 per step
    title = (f"{len(result.rows)} walks of {result.settings['seconds']:g} s "
             f"(figures over the steady steps)")
    headers = [(axis.name, "right") for axis in result.axes]
    headers += [(heading, "right") for _, heading, _ in COLUMNS] + [("fell / stopped", "left")]
    ref_row = ["reference"] + [""] * (len(result.axes) - 1)
    for key, _, digits in COLUMNS:
        ref = refs[key][0] if refs[key] else energy_ref.get(key)
        ref_row.append("" if ref is None else f"{ref:.{digits}f}")
    rows: list = [(ref_row + [""], "dim")]
    for row in result.rows:
        cells = [f"{row[a.name]:g}" for a in result.axes]
        cells += [_cell(row[key], key, digits, refs[key]) for key, _, digits in COLUMNS]
        if row["fell"]:
            cells.append(f"[red]{row['fall_kind']} at {row['fall_time_s']:.1f} s[/red]")
        elif row["stopped_time_s"] is not None:
            cells.append(f"[yellow]stopped at {row['stopped_time_s']:.1f} s[/yellow]")
        else:
            cells.append("no")
        rows.append((cells, None))
    return title, headers, rows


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
