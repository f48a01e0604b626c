"""`maxloop sensitivity`: the study's Section VII-C, per value of a parameter: the gait and the
survival of steps and rough floors, counted over seeds and gait phases.

Per value of --set (several --set make a grid): a level walk without the robot's spread (speed,
step frequency, clearance, end states, losses per step; its cycle), then the disturbed walks
of `maxloop survival` from that cycle (a step down, a step up and a rough floor by default, at
--phases phases x --seeds seeds, with the robot's spread). Prints one row per value and writes
sensitivity.csv and sensitivity.json. Every walk is stored as it finishes: the same command run
again resumes. docs/plant.md, "Sensitivity".
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from maxloop.core.errors import UserError, os_error
from maxloop.host.fwrev import add_firmware_options, choose_firmware
from maxloop.host.outdir import make_out_dir
from maxloop.host.output import (add_format_options, add_json_option, emit_json, print_fitted,
                                 result_console, status_console)
from maxloop.host.study_options import (add_require_option, add_walk_options, check_require_names,
                                        spread_off, study_gate, study_verdict, walk_options)
from maxloop.host.study_run import STORE_NAME, executor_line, interrupted_line, resumable_dir


# What --require may name, per disturbance KIND (docs/gate.md): over every value, the smallest
# "largest size survived at every phase and seed" and the lowest survival probability.
REQUIRE_FIGURES = ("largest_survived", "probability_min")
MAX_WALKS = 20_000       # refused before anything walks (about an hour of one core)


def register(subparsers: argparse._SubParsersAction) -> None:
    from maxloop.sim.studies.sensitivity import DEFAULT_SIZES
    from maxloop.sim.studies.survival import DISTURBANCES

    p = subparsers.add_parser("sensitivity", help="per parameter value: the gait and its survival of steps "
                                                  "and rough floors over seeds and phases",
                              description=__doc__, allow_abbrev=False)
    p.add_argument("--set", dest="settings", action="append", default=[], metavar="NAME=VALUES",
                   help="a number of the parameter file and its values, as maxloop sweep takes them "
                        "(e.g. foot.radius_m=0.2,0.25,0.3; repeat for a grid)")
    p.add_argument("--disturbance", default=",".join(DEFAULT_SIZES), metavar="KIND[,KIND...]",
                   help="disturbances (default step_down,step_up,random; push too)")
    p.add_argument("--sizes", action="append", default=[], metavar="KIND=V1,V2,...",
                   help="sizes of one disturbance, SI units (default step_down=0.004, step_up=0.002, "
                        "random=0.0015)")
    p.add_argument("--phases", type=int, default=4, metavar="N", help="gait phases across one step (default 4)")
    p.add_argument("--seeds", type=int, default=2, metavar="N",
                   help="seeds 0..N-1: start scatter, floor heights, the spread (default 2)")
    p.add_argument("--steps-after", dest="steps_after", type=int, default=15, metavar="N",
                   help="steps after the disturbance that count as surviving (default 15)")
    p.add_argument("--level-seconds", dest="level_seconds", type=float, default=20.0, metavar="S",
                   help="the level walk of each value (default 20 s; not --seconds: the disturbed "
                        "walks' length is their outcome, --steps-after)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default sim/config/max.toml)")
    add_walk_options(p, spread=True, inject=False)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/sensitivity-<digest of the settings>: "
                        "the same command resumes there)")
    add_firmware_options(p)
    add_json_option(p, "the sensitivity document (sensitivity.json)")
    add_require_option(p, tuple(f"{k}.{f}" for k in DISTURBANCES for f in REQUIRE_FIGURES),
                       "the worst value's survival")
    add_format_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from maxloop.sim.studies.sensitivity import SIZES_OF
    from maxloop.sim.studies.survival import disturbance_sizes
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.loop.spread import doc_without
    from maxloop.sim.studies.executor import Executor, Identity, ResultStore
    from maxloop.sim.studies.sensitivity import (LevelSpec, check_axes, disturbed_specs,
                                                 level_gait, table)
    from maxloop.sim.studies.survival import walk_disturbed
    from maxloop.sim.studies.sweep import apply_point, parse_axis

    if not args.settings:
        raise UserError("sensitivity needs a parameter to vary", "give --set NAME=VALUES, e.g. "
                        "--set foot.radius_m=0.2,0.25,0.3")
    sizes = disturbance_sizes(args.disturbance, args.sizes, SIZES_OF)
    walk_options(args)
    from maxloop.host.gate import parse_requirements
    requirements = parse_requirements(args.require)
    check_require_names(requirements, [f"{k}.{f}" for k in sizes for f in REQUIRE_FIGURES],
                        "the worst value's survival")
    if args.phases < 1 or args.seeds < 1 or not 1 <= args.steps_after <= 500 or not 5.0 <= args.level_seconds <= 600.0:
        raise UserError(f"--phases {args.phases} --seeds {args.seeds} --steps-after {args.steps_after} "
                        f"--level-seconds {args.level_seconds:g}: phases, seeds and steps need 1 or more (steps at "
                        "most 500), the level walk 5..600 s",
                        "e.g. --phases 4 --seeds 2 --steps-after 15 --level-seconds 20")
    source = args.params or DEFAULT_PARAMS_PATH
    doc = doc_without(read_toml(source), spread_off(args))
    axes = [parse_axis(s) for s in args.settings]
    points = check_axes(doc, str(source), axes)
    walks = len(points) * sum(len(v) for v in sizes.values()) * args.phases * args.seeds
    if walks > MAX_WALKS:
        raise UserError(f"{walks} disturbed walks ({len(points)} values x sizes x {args.phases} phases x "
                        f"{args.seeds} seeds): more than {MAX_WALKS}", "give fewer values, sizes, phases or seeds")
    choice = choose_firmware(args, log=status_console(args=args).print)
    lib = str(choice.library)
    identity = Identity.of(source, library=choice.library)   # every worker must see these files
    seeds = list(range(args.seeds))
    settings = {"study": "sensitivity", "params": str(source), "params_sha256": identity.params_sha256,
                "library_sha256": identity.library_sha256,
                "axes": [{"name": a.name, "values": list(a.values)} for a in axes],
                "sizes": {k: list(v) for k, v in sizes.items()}, "phases": args.phases,
                "seeds": args.seeds, "steps_after": args.steps_after, "level_seconds": args.level_seconds,
                "spread_off": list(spread_off(args))}
    out_dir = resumable_dir(args.out, "sensitivity", settings)
    args.run_dir = out_dir
    make_out_dir(out_dir)
    console, status = result_console(args), status_console(args=args)
    store = ResultStore(out_dir / STORE_NAME, settings)
    resumed = len(store.results)
    level_keyed = [(f"level|{i}", LevelSpec(apply_point(doc, p)[0], str(source), args.level_seconds, lib))
                   for i, p in enumerate(points)]
    with Executor(args.jobs, args.scheduler, identity) as ex, \
            Progress(TextColumn("[bold]{task.description}[/bold]"), BarColumn(), MofNCompleteColumn(),
                     TimeElapsedColumn(), console=status) as bar:
        status.print(executor_line(ex, resumed, out_dir))
        try:
            task = bar.add_task("level walks and cycles", total=len(level_keyed))
            found = ex.stream(level_gait, level_keyed, store, lambda n, t: bar.update(task, completed=n))
            levels = [found[k] for k, _ in level_keyed]
            keyed = disturbed_specs(doc, str(source), points, levels, sizes, args.phases, seeds,
                                    args.steps_after, firmware_lib=lib)
            task = bar.add_task("disturbed walks", total=len(keyed))
            results = ex.stream(walk_disturbed, keyed, store, lambda n, t: bar.update(task, completed=n))
        except KeyboardInterrupt:
            store.close()
            status.print(interrupted_line(len(store.results), out_dir))
            return 130
    store.close()
    rows = table(points, levels, results, sizes, args.phases, seeds, args.steps_after)
    _print(console, args, axes, rows)
    document = {"settings": settings, "rows": rows}
    try:
        written = _write(out_dir, document, rows)
    except OSError as err:
        raise os_error(err, f"cannot write to {out_dir}: {err}", "give a writable --out directory") from None
    document["gate"] = gate = study_gate(gate_figures(rows), requirements, "the worst value's survival")
    try:
        (out_dir / "sensitivity.json").write_text(json.dumps(document, indent=1) + "\n")
    except OSError as err:
        raise os_error(err, f"cannot write to {out_dir}: {err}", "give a writable --out directory") from None
    status.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written))
    emit_json(args, document)
    from maxloop.host.output import verdict_console
    verdict_console().print(study_verdict(gate))       # printed under --quiet too
    return 0 if gate["passed"] else 1


def gate_figures(rows) -> dict:
    """Per disturbance, over every value: the smallest largest-survived size (None if a value
    survived not even the smallest size) and the lowest survival probability."""
    out: dict = {}
    for r in rows:
        for c in r["curves"]:
            f = out.setdefault(c["kind"], {"largest_survived": float("inf"), "probability_min": 1.0})
            best = c["largest_survived_at_every_phase"]
            if f["largest_survived"] is not None:
                f["largest_survived"] = None if best is None else min(f["largest_survived"], best)
            f["probability_min"] = min([f["probability_min"]] + [p["probability"] for p in c["points"]])
    return out


def _fmt(value, scale: float = 1.0, digits: int = 3) -> str:
    from maxloop.sim.studies.sensitivity import finite
    return f"{value * scale:.{digits}f}" if finite(value) else "-"


def _print(console, args, axes, rows) -> None:
    from maxloop.sim.studies.sensitivity import size_label

    headers = [(a.name, "right") for a in axes] + [
        (h, "right") for h in ("speed m/s", "step Hz", "step m", "clearance mm", "interleg rate rad/s",
                               "body rate rad/s", "heel strike J", "knee stop J", "knee friction J",
                               "chains J")]
    first = rows[0]["curves"] if rows else []
    headers += [(f"{size_label(c['kind'], p['size'])}", "right") for c in first for p in c["points"]]
    headers += [(f"{c['label']}: largest at every phase ({c['display_unit']})", "right")
                for c in first if len(c["points"]) > 1]
    headers += [("falls of the disturbed walks", "left")]
    table_rows = []
    for r in rows:
        lv = r["level"]
        cells = [f"{r['point'][a.name]:g}" for a in axes]
        if lv["fell"] or lv["why_no_cycle"]:
            why = (f"fell ({lv['fall_kind']}) at {lv['fall_time_s']:.1f} s" if lv["fell"]
                   else "no cycle: " + str(lv["why_no_cycle"]))
            cells += [why] + ["-"] * 9
        else:
            cells += [_fmt(lv["speed_m_s"]), _fmt(lv["step_frequency_hz"]), _fmt(lv["step_length_m"]),
                      _fmt(lv["min_clearance_m"], 1e3, 1), _fmt(lv["end_state.interleg_rate_rad_s"]),
                      _fmt(lv["end_state.body_rate_rad_s"]), _fmt(lv["heel_strike_loss_per_step_j"]),
                      _fmt(lv["knee_stop_loss_per_step_j"]), _fmt(lv["knee_friction_loss_per_step_j"]),
                      _fmt(lv["chain_damping_loss_per_step_j"])]
        cells += [f"{p['survived']}/{p['walks']}" for c in r["curves"] for p in c["points"]]
        for c in r["curves"]:
            if len(c["points"]) > 1:
                best = c["largest_survived_at_every_phase"]
                cells.append("none" if best is None else f"{best * c['display_scale']:g}")
        cells.append("- (no cycle: none walked)" if r["cycle"] is None
                     else ", ".join(f"{n} {kind}" for kind, n in r["falls"].items()) or "none")
        table_rows.append((cells, None))
    steps_after = rows[0]["curves"][0]["steps_after"] if rows and rows[0]["curves"] else 0
    print_fitted(console, args, f"sensitivity: level gait (no spread) and walks surviving {steps_after} "
                                f"steps after the disturbance (phases x seeds)", headers, table_rows,
                 keys=len(axes))


def _write(out_dir: Path, document, rows) -> list[Path]:
    from maxloop.sim.studies.sensitivity import csv_rows

    flat = csv_rows(rows)
    columns: list[str] = []
    for row in flat:
        columns += [k for k in row if k not in columns]
    csv_path = out_dir / "sensitivity.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for row in flat:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    json_path = out_dir / "sensitivity.json"
    json_path.write_text(json.dumps(document, indent=1) + "\n")
    return [csv_path, json_path]
