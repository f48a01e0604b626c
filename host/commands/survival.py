"""`maxloop survival`: the probability of walking 20 more steps after a disturbance.

Starts every walk on the cycle (the fixed point of the end-state section, scattered by its
seed), lets a step down, a step up, a random floor or a push on the body arrive after three
steps at --phases gait phases across one step, and counts the walks that take --steps more
steps. Prints and plots the survival probability against the disturbance's size with its
Wilson 90 % interval, and the largest size survived at every phase and seed. Every walk is
stored as it finishes: the same command run again resumes. docs/basin.md.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from maxloop.core.errors import UserError, os_error
from maxloop.host.study_run import STORE_NAME, executor_line, interrupted_line, resumable_dir
from maxloop.host.study_options import (add_require_option, add_walk_options, check_require_names,
                                        spread_off, study_gate, walk_options)
from maxloop.host.output import (add_format_options, add_json_option, emit_json, print_fitted,
                                 result_console, status_console)
from maxloop.host.fwrev import add_firmware_options
from maxloop.host.outdir import make_out_dir


# What --require may name, per disturbance KIND (docs/gate.md): the largest size survived at
# every phase and seed, and the lowest survival probability over the sizes tried.
REQUIRE_FIGURES = ("largest_survived", "probability_min")


def register(subparsers: argparse._SubParsersAction) -> None:
    from maxloop.sim.studies.survival import DISTURBANCES

    # allow_abbrev off: `--steps` must not pass for --steps-after (it stops a walk elsewhere)
    p = subparsers.add_parser("survival", help="survival probability under steps, rough floors and pushes",
                              description=__doc__, allow_abbrev=False)
    p.add_argument("--disturbance", default=",".join(DISTURBANCES), metavar="KIND[,KIND...]",
                   help=f"which disturbances (default all: {', '.join(DISTURBANCES)})")
    p.add_argument("--sizes", action="append", default=[], metavar="KIND=V1,V2,...",
                   help="sizes of one disturbance, SI units (m; N s for push), e.g. step_down=0,0.005,0.01")
    p.add_argument("--phases", type=int, default=5, metavar="N", help="gait phases across one step (default 5)")
    p.add_argument("--seeds", type=int, default=3, metavar="N",
                   help="seeds 0..N-1: start scatter, floor heights, sensor noise (default 3)")
    p.add_argument("--steps-after", dest="steps_after", type=int, default=20, metavar="N",
                   help="steps after the disturbance that count as surviving (default 20; not "
                        "--steps, which stops a walk everywhere else)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default sim/config/max.toml)")
    add_walk_options(p, spread=True)
    p.add_argument("--target", choices=("host", "pic", "both"), default="host",
                   help="firmware build the disturbed walks run on: the host library, the PIC "
                        "image in gpsim (docs/pic.md, one per worker process), or both: every "
                        "walk on each, survived against survived (pic_agreement.json)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/survival-<digest of the settings>: "
                        "the same command resumes there)")
    p.add_argument("--no-plots", action="store_true", help="skip survival.png")
    add_firmware_options(p)
    add_json_option(p, "the survival document (survival.json)")
    add_require_option(p, tuple(f"{k}.{f}" for k in DISTURBANCES for f in REQUIRE_FIGURES),
                       "the survival curves")
    add_format_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from maxloop.sim.studies.survival import disturbance_sizes
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.plant.params import params_from_mapping
    from maxloop.sim.loop.spread import doc_without
    from maxloop.sim.studies.basin import fixed_point
    from maxloop.sim.studies.executor import Executor, Identity, ResultStore
    from maxloop.sim.studies.survival import curves, cycle_of, survival_specs, walk_disturbed

    sizes = disturbance_sizes(args.disturbance, args.sizes)
    faults = walk_options(args)
    from maxloop.host.gate import parse_requirements
    from maxloop.sim.studies.survival import DISTURBANCES
    requirements = parse_requirements(args.require)
    kinds = [k for k in DISTURBANCES if k in args.disturbance.split(",")]     # those walked
    check_require_names(requirements, [f"{k}.{f}" for k in kinds for f in REQUIRE_FIGURES],
                        "the survival curves")
    if args.phases < 1 or args.seeds < 1 or not 1 <= args.steps_after <= 500:
        raise UserError(f"--phases {args.phases} --seeds {args.seeds} --steps-after {args.steps_after}: each needs 1 or more "
                        "(steps at most 500)", "e.g. --phases 5 --seeds 3 --steps-after 20")
    source = args.params or DEFAULT_PARAMS_PATH
    doc = doc_without(read_toml(source), spread_off(args))   # the disturbed walks: the flags' spread
    params_from_mapping(doc, str(source))
    from maxloop.host.fwrev import choose_firmware
    choice = choose_firmware(args, log=status_console(args=args).print)
    lib = str(choice.library)
    identity = Identity.of(source, library=choice.library)   # every worker must see these files
    seeds = list(range(args.seeds))
    console, status = result_console(args), status_console(args=args)
    with status.status("finding the cycle (fixed point, step length and time)"):
        fixed = fixed_point(doc, str(source), firmware_lib=lib)
        cycle = cycle_of(doc, str(source), fixed, firmware_lib=lib)
    settings = {"study": "survival", "params": str(source), "params_sha256": identity.params_sha256,
                "library_sha256": identity.library_sha256, "sizes": {k: list(v) for k, v in sizes.items()},
                "phases": args.phases, "seeds": args.seeds, "steps_after": args.steps_after,
                "faults": [f.text for f in faults], "spread_off": list(spread_off(args))}
    if args.target != "host":           # (the host's settings, and so its directory, as before)
        from maxloop.firmware.pic import check_available
        check_available()               # the image and the shim, before any walk
        settings["target"] = args.target
    out_dir = resumable_dir(args.out, "survival", settings)
    args.run_dir = out_dir           # what a machine failure keeps (host/cli.py)
    make_out_dir(out_dir)
    cycle_doc = {"fixed_point": fixed.as_dict(), "first_strike_x_m": cycle.first_strike_x_m,
                 "step_length_m": cycle.step_length_m, "step_s": cycle.step_s}
    store = ResultStore(out_dir / STORE_NAME, {**settings, "cycle": cycle_doc})
    resumed = len(store.results)
    keyed = survival_specs(doc, str(source), cycle, sizes, args.phases, seeds, args.steps_after, faults,
                           target="pic" if args.target == "pic" else "host", firmware_lib=lib)
    if args.target == "both":            # the same walks on the PIC, keys "pic:" + the host's
        keyed += [("pic:" + key, dataclasses.replace(spec, target="pic")) for key, spec in keyed]
    wall0 = time.perf_counter()
    with Executor(args.jobs, args.scheduler, identity) as ex, \
            Progress(TextColumn("[bold]disturbed walks[/bold]"), BarColumn(), MofNCompleteColumn(),
                     TimeElapsedColumn(), console=status) as bar:
        status.print(executor_line(ex, resumed, out_dir))
        task = bar.add_task("walks", total=len(keyed))
        try:
            results = ex.stream(walk_disturbed, keyed, store,
                                lambda n, total: bar.update(task, completed=n))
        except KeyboardInterrupt:
            store.close()
            status.print(interrupted_line(len(store.results), out_dir))
            return 130
    wall = time.perf_counter() - wall0
    store.close()
    agreement = None
    if args.target == "both":
        pic = {k[4:]: r for k, r in results.items() if k.startswith("pic:")}
        results = {k: r for k, r in results.items() if not k.startswith("pic:")}
        keyed = [(k, s) for k, s in keyed if not k.startswith("pic:")]
        differing = sorted(k for k in results if pic[k]["survived"] != results[k]["survived"])
        agreement = {"walks": len(results), "equal": len(results) - len(differing),
                     "differing": differing,
                     "pic_cpu_s": round(sum(r["cpu_s"] for r in pic.values()), 1),
                     "host_cpu_s": round(sum(r["cpu_s"] for r in results.values()), 1)}
        console.print(f"PIC image: {agreement['equal']} of {agreement['walks']} disturbed walks "
                      f"survived or fell as on the host build (CPU {agreement['pic_cpu_s']} s "
                      f"against {agreement['host_cpu_s']} s)")
    found = curves(results, sizes, args.phases, seeds, args.steps_after)
    _print(console, found, args)
    try:
        written = _write(out_dir, settings, cycle_doc, found, keyed, results)
        if agreement is not None:
            p = out_dir / "pic_agreement.json"
            p.write_text(json.dumps(agreement, indent=2) + "\n")
            written.append(p)
        cpu = sum(r["cpu_s"] for r in store.results.values())
        timing = out_dir / "timing.json"
        timing.write_text(json.dumps({"executor": ex.kind, "wall_s": wall, "walks": len(results),
                                      "walked_this_run": len(results) - resumed, "cpu_s": cpu,
                                      "walks_per_cpu_s": len(results) / cpu if cpu else None}, indent=2) + "\n")
        written.append(timing)
        if not args.no_plots:
            from maxloop.sim.studies.basin_plots import plot_survival
            written.append(plot_survival(out_dir / "survival.png", found))
    except OSError as err:
        raise os_error(err, f"cannot write to {out_dir}: {err}", "give a writable --out directory") from None
    status.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written))
    doc = json.loads((out_dir / "survival.json").read_text())
    figures = {c["kind"]: {"largest_survived": c["largest_survived_at_every_phase"],
                           "probability_min": min((pt["probability"] for pt in c["points"]), default=None)}
               for c in found}
    doc["gate"] = gate = study_gate(figures, requirements, "the survival curves")
    from maxloop.host.run_files import add_to_json
    add_to_json(out_dir / "survival.json", {"gate": gate})
    emit_json(args, doc)
    from maxloop.host.output import verdict_console
    from maxloop.host.study_options import study_verdict
    verdict_console().print(study_verdict(gate))       # printed under --quiet too
    return 0 if gate["passed"] else 1


def _print(console: Console, found, args) -> None:
    for c in found:
        unit, scale = c["display_unit"], c["display_scale"]
        rows = [([f"{p['size'] * scale:g}", f"{p['survived']}/{p['walks']}", f"{p['probability']:.2f}",
                  f"{p['interval_90'][0]:.2f}..{p['interval_90'][1]:.2f}",
                  " ".join(str(v) for v in p["survived_per_phase"])], None) for p in c["points"]]
        print_fitted(console, args, f"{c['label']}: walks {c['steps_after']} more steps "
                                    f"({args.phases} phases x {args.seeds} seeds per size)",
                     [(col, "right") for col in (f"size {unit}", "survived", "probability",
                                                 "90 % interval", "survivors per phase")], rows)
        worst = c["largest_survived_at_every_phase"]
        line = f"largest survived at every phase and seed: {'none' if worst is None else f'{worst * scale:g} {unit}'}"
        if c["kind"] == "push":
            back = c["largest_backward_push_survived_at_every_phase"]
            line += f" forward, {'none' if back is None else f'{back * scale:g} {unit}'} backward"
        console.print(line)


def _write(out_dir: Path, settings, cycle_doc, found, keyed, results) -> list[Path]:
    columns = ("kind", "size", "phase", "seed", "reached", "survived", "steps_after", "fall_kind",
               "fall_time_s", "simulated_s")
    csv_path = out_dir / "survival.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for key, _ in keyed:
            r = results[key]
            w.writerow({k: ("" if r[k] is None else r[k]) for k in columns})
    json_path = out_dir / "survival.json"
    json_path.write_text(json.dumps({"settings": settings, "cycle": cycle_doc, "curves": found}, indent=1) + "\n")
    return [csv_path, json_path]
