"""`maxloop basin`: the section of the walker's basin of attraction at the end of a step (Fig. 12).

Finds the closed loop's fixed point on the end-state section (the outer foot coming down for
its heel strike), walks starts on a grid over the interleg angle and the body rate (the
stance-leg rate at the fixed point, or at each --stance-rate), refining only where the
outcome changes, and draws the regions (walks, falls forward by scuffing, falls backward, ...),
the boundary, the fixed point, the line of the muscles' maximal extension and the study's end
states. Every walk is stored as it finishes: the same command run again resumes.
--uniform-error adds the largest relative error on all end states at once that the walker
survives. docs/basin.md.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from maxloop.core.errors import UserError, os_error
from maxloop.host.study_run import STORE_NAME, executor_line, interrupted_line, resumable_dir
from maxloop.host.study_options import (add_require_option, add_walk_options, check_require_names,
                                        study_gate, walk_options)
from maxloop.host.output import (add_format_options, add_json_option, emit_json, print_fitted,
                                 result_console, status_console)
from maxloop.host.fwrev import add_firmware_options
from maxloop.host.outdir import make_out_dir


# What --require may name (docs/gate.md): the share of the first section's grid that walks on
# (returns to the cycle), that survives, the largest uniform error (--uniform-error), the
# fixed point.
REQUIRE_NAMES = ("walks_fraction", "survives_fraction", "uniform_error", "fixed_point.interleg_rad",
                 "fixed_point.body_rate_rad_s", "fixed_point.stance_rate_rad_s")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("basin", help="basin of attraction on the end-state section (Fig. 12)",
                              description=__doc__)
    p.add_argument("--interleg", type=float, nargs=2, default=(0.30, 0.80), metavar=("LO", "HI"),
                   help="interleg angle range, rad (default 0.30 0.80)")
    p.add_argument("--body-rate", type=float, nargs=2, default=(0.0, 2.6), metavar=("LO", "HI"),
                   help="body rate range, rad/s (default 0 2.6)")
    p.add_argument("--grid", type=int, nargs="+", default=[40], metavar="N",
                   help="points per axis: N, or N_INTERLEG N_BODY_RATE (default 40)")
    p.add_argument("--coarse", type=int, default=9, metavar="C",
                   help="points per axis of the first round; refinement does the rest (default 9)")
    p.add_argument("--stance-rate", default=None, metavar="V[,V...]",
                   help="stance-leg rate(s) of the section, rad/s (default: the fixed point's)")
    p.add_argument("--strides", type=int, default=10, metavar="N",
                   help="strides a start may take to return to the cycle (default 10)")
    p.add_argument("--uniform-error", action="store_true",
                   help="also find the largest uniform relative error the walker survives")
    p.add_argument("--log", type=Path, default=None, metavar="DIR",
                   help="draw the end states of a telemetry log (maxloop log / maxloop sim) as dots")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed of every walk (default 0)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default sim/config/max.toml)")
    add_walk_options(p)
    p.add_argument("--target", choices=("host", "pic", "both"), default="host",
                   help="firmware build the walks run on: the host library, the PIC image in "
                        "gpsim (docs/pic.md, one per worker process), or both: the host's map, "
                        "then every start it walked again on the PIC, outcome against outcome")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/basin-<digest of the settings>: "
                        "the same command resumes there)")
    p.add_argument("--no-plots", action="store_true", help="skip basin.png")
    add_firmware_options(p)
    add_json_option(p, "the basin document (basin.json)")
    add_require_option(p, REQUIRE_NAMES, "the section")
    add_format_options(p)
    p.set_defaults(func=run)


def _section_args(args: argparse.Namespace):
    grid = list(args.grid)
    if len(grid) == 1:
        grid = grid * 2
    if len(grid) != 2:
        raise UserError(f"--grid {' '.join(map(str, args.grid))}: give one or two numbers",
                        "e.g. --grid 40 or --grid 40 30")
    if min(grid) < 2 or max(grid) > 400:
        raise UserError(f"--grid {grid[0]} {grid[1]}: each axis needs 2..400 points", "e.g. --grid 40")
    if args.coarse < 2:
        raise UserError(f"--coarse {args.coarse}: needs 2 or more", "e.g. --coarse 9")
    if not 1 <= args.strides <= 200:
        raise UserError(f"--strides {args.strides}: give 1..200", "e.g. --strides 10")
    rates = None
    if args.stance_rate is not None:
        try:
            rates = tuple(float(v) for v in args.stance_rate.split(","))
        except ValueError:
            raise UserError(f"--stance-rate {args.stance_rate!r} is not a list of numbers",
                            "e.g. --stance-rate 0.54 or --stance-rate 0.4,0.54,0.7") from None
        if not all(math.isfinite(v) for v in rates):
            raise UserError(f"--stance-rate {args.stance_rate!r}: every value must be finite",
                            "e.g. --stance-rate 0.54")
    return grid, rates


def run(args: argparse.Namespace) -> int:
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.plant.params import params_from_mapping
    from maxloop.sim.studies.basin import Section, fixed_point, map_section, uniform_error, walk_from, write_basin
    from maxloop.sim.studies.executor import Executor, Identity, ResultStore

    grid, rates = _section_args(args)
    faults = walk_options(args)    # the fixed point is the healthy walker's
    from maxloop.host.gate import parse_requirements
    requirements = parse_requirements(args.require)
    check_require_names(requirements, list(REQUIRE_NAMES), "the basin section")
    Section(tuple(args.interleg), tuple(args.body_rate), grid[0], grid[1], rates or (0.0,), args.coarse)
    source = args.params or DEFAULT_PARAMS_PATH
    doc = read_toml(source)
    params = params_from_mapping(doc, str(source))
    from maxloop.host.fwrev import choose_firmware
    choice = choose_firmware(args, log=status_console(args=args).print)
    lib = str(choice.library)
    identity = Identity.of(source, library=choice.library)   # every worker must see these files
    console, status = result_console(args), status_console(args=args)
    measured = log_end_states(args.log, source) if args.log is not None else []

    with status.status("finding the fixed point (a walk from the push launch)"):
        fixed = fixed_point(doc, str(source), seed=args.seed, firmware_lib=lib)
    section = Section(tuple(args.interleg), tuple(args.body_rate), grid[0], grid[1],
                      rates or (round(fixed.stance_rate_rad_s, 6),), args.coarse)
    settings = {"study": "basin", "params": str(source), "params_sha256": identity.params_sha256,
                "library_sha256": identity.library_sha256, "interleg_rad": list(args.interleg),
                "body_rate_rad_s": list(args.body_rate), "grid": grid, "coarse": args.coarse,
                "stance_rates_rad_s": list(section.stance_rates), "strides": args.strides,
                "seed": args.seed, "faults": [f.text for f in faults]}
    if args.target != "host":           # (the host's settings, and so its directory, as before)
        from maxloop.firmware.pic import check_available
        check_available()               # the image and the shim, before any walk
        settings["target"] = args.target
    out_dir = resumable_dir(args.out, "basin", settings)
    args.run_dir = out_dir           # what a machine failure keeps (host/cli.py)
    make_out_dir(out_dir)
    store = ResultStore(out_dir / STORE_NAME, {**settings, "fixed_point": fixed.as_dict()})
    resumed = len(store.results)

    done = {"n": 0}
    with Executor(args.jobs, args.scheduler, identity) as ex, \
            Progress(TextColumn("[bold]{task.description}[/bold]"), BarColumn(), MofNCompleteColumn(),
                     TextColumn("walks"), TimeElapsedColumn(), console=status) as bar:
        status.print(executor_line(ex, resumed, out_dir))
        task = bar.add_task("basin section", total=0)

        def stream(keyed):
            base = done["n"]
            bar.update(task, total=base + len(keyed))

            def progress(n, total):
                bar.update(task, completed=base + n)
            got = ex.stream(walk_from, keyed, store, progress)
            done["n"] = base + len(keyed)
            return got

        wall0 = time.perf_counter()
        try:
            target = "pic" if args.target == "pic" else "host"
            result = map_section(doc, str(source), section, fixed, stream=stream,
                                 max_strides=args.strides, seed=args.seed, faults=faults,
                                 target=target, firmware_lib=lib)
            uniform = None
            if args.uniform_error:
                bar.update(task, description="uniform error")
                uniform = uniform_error(doc, str(source), fixed, stream=stream,
                                        max_strides=args.strides, seed=args.seed, faults=faults,
                                        target=target, firmware_lib=lib)
            agreement = None
            if args.target == "both":
                bar.update(task, description="the same starts on the PIC")
                pic_wall0 = time.perf_counter()
                agreement = pic_agreement(stream, doc, str(source), result, args, faults)
                agreement["pic_wall_s"] = round(time.perf_counter() - pic_wall0, 1)
        except KeyboardInterrupt:
            store.close()
            status.print(interrupted_line(len(store.results), out_dir))
            return 130
        wall = time.perf_counter() - wall0
    store.close()

    _print_tables(console, result, fixed, params, uniform, args)
    if agreement is not None:
        console.print(f"PIC image: {agreement['equal']} of {agreement['starts']} starts walked to the "
                      f"host build's outcome in {agreement['pic_wall_s']} s"
                      + (f"; differing: {', '.join(agreement['differing'][:10])}" if agreement["differing"] else ""))
    try:
        written = write_basin(out_dir, result, settings, uniform)
        if agreement is not None:
            p = out_dir / "pic_agreement.json"
            p.write_text(json.dumps(agreement, indent=2) + "\n")
            written.append(p)
        written.append(_write_timing(out_dir, store, wall, resumed, ex.kind, result))
        if not args.no_plots:
            from maxloop.sim.studies.basin_plots import plot_basin
            for k in range(len(section.stance_rates)):      # one figure per stance-leg rate
                written.append(plot_basin(
                    out_dir / ("basin.png" if k == 0 else f"basin-{k}.png"), result, k=k,
                    max_extension_interleg_rad=2.0 * params.muscles.leg_to_body_limit_rad,
                    reference={"interleg_rad": params.end_state_sim.interleg_rad,
                               "body_rate_rad_s": params.end_state_sim.body_rate_rad_s},
                    prototype=_prototype(doc), measured=measured))
    except OSError as err:
        raise os_error(err, f"cannot write to {out_dir}: {err}", "give a writable --out directory") from None
    status.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written))
    doc = json.loads((out_dir / "basin.json").read_text())
    gate = basin_gate(result, fixed, uniform, requirements)
    doc["gate"] = gate
    from maxloop.host.run_files import add_to_json
    add_to_json(out_dir / "basin.json", {"gate": gate})
    emit_json(args, doc)
    from maxloop.host.output import verdict_console
    from maxloop.host.study_options import study_verdict
    verdict_console().print(study_verdict(gate))       # printed under --quiet too
    return 0 if gate["passed"] else 1


def basin_gate(result, fixed, uniform, requirements) -> dict:
    """The --require checks on the section's figures (REQUIRE_NAMES)."""
    from maxloop.sim.studies.basin import OUTCOMES
    labels = result.labels[0]
    figures = {"walks_fraction": float((labels == OUTCOMES.index("walks")).mean()),
               "survives_fraction": float(((labels == OUTCOMES.index("walks"))
                                           | (labels == OUTCOMES.index("survives"))).mean()),
               "uniform_error": None if uniform is None else uniform["uniform_error"],
               "fixed_point": {"interleg_rad": fixed.interleg_rad, "body_rate_rad_s": fixed.body_rate_rad_s,
                               "stance_rate_rad_s": fixed.stance_rate_rad_s}}
    return study_gate(figures, requirements, "the basin section")


def pic_agreement(stream, doc, source: str, result, args, faults) -> dict:
    """--target both: every start the host's map walked, walked again on the PIC image (keys
    "pic:" + the host's, in the same store), outcome against outcome."""
    from maxloop.sim.studies.basin import StartSpec, start_of

    keys = sorted(result.walks)
    keyed = []
    for key in keys:
        k, i, j = (int(v) for v in key.split(":"))
        keyed.append(("pic:" + key, StartSpec(doc, source, start_of(result.section, result.fixed, k, i, j),
                                              result.fixed, args.strides, args.seed, faults=faults,
                                              target="pic")))
    got = stream(keyed)
    differing = [key for key in keys if got["pic:" + key]["outcome"] != result.walks[key]["outcome"]]
    return {"starts": len(keys), "equal": len(keys) - len(differing), "differing": differing,
            "outcomes": {key: {"host": result.walks[key]["outcome"], "pic": got["pic:" + key]["outcome"]}
                         for key in keys},
            "pic_cpu_s": round(sum(got["pic:" + k]["cpu_s"] for k in keys), 1)}


def _prototype(doc) -> dict | None:
    proto = doc.get("end_state_prototype")
    if not proto:
        return None
    return {"interleg_rad": proto["interleg_rad"], "body_rate_rad_s": proto["body_rate_rad_s"]}


def _print_tables(console, result, fixed, params, uniform, args=None) -> None:
    from maxloop.sim.studies.basin import OUTCOMES, boundaries

    ref = params.end_state_sim
    print_fitted(console, args, "fixed point on the section (outer foot 3 mm above the floor, coming down)",
                 [("", "left"), ("interleg rad", "right"), ("body rate rad/s", "right"),
                  ("stance-leg rate rad/s", "right"), ("interleg rate rad/s", "right")],
                 [(["closed loop", f"{fixed.interleg_rad:.3f}", f"{fixed.body_rate_rad_s:.3f}",
                    f"{fixed.stance_rate_rad_s:.3f}", f"{fixed.interleg_rate_rad_s:.3f}"], None),
                  (["study (sim, at heel strike)", f"{ref.interleg_rad:.3f}", f"{ref.body_rate_rad_s:.3f}",
                    "", f"{ref.interleg_rate_rad_s:.3f}"], "dim")], key_width=14)
    s = result.section
    for k in range(len(s.stance_rates)):
        counts = {o: int((result.labels[k] == n).sum()) for n, o in enumerate(OUTCOMES)}
        rows = boundaries(result, k)
        f = (lambda v: "" if v is None else f"{v:.3f}")
        print_fitted(console, args, f"section at stance-leg rate {s.stance_rates[k]:.3f} rad/s: "
                     + ", ".join(f"{o} {c}" for o, c in counts.items() if c)
                     + f" of {result.labels[k].size} ({int(result.walked[k].sum())} walked)",
                     [(col, "right") for col in ("interleg rad", "walks from body rate", "to",
                                                 "below it", "above it")],
                     [([f"{row['interleg_rad']:.3f}", f(row["body_rate_low"]), f(row["body_rate_high"]),
                        row["below"] or "", row["above"] or ""], None)
                      for row in rows[::max(1, len(rows) // 10)]])
    if uniform is not None:
        first = uniform["first_failure"]
        console.print(f"largest uniform relative error: [bold]{100 * uniform['uniform_error']:.1f} %[/bold] "
                      "(all 26 sign combinations return to the cycle); first failure at "
                      + ("none tried" if first is None else f"{100 * first:.1f} %"))


def _write_timing(out_dir: Path, store, wall_s: float, resumed: int, kind: str, result) -> Path:
    """timing.json: what the section cost (apart from basin.json, which holds no times)."""
    walks = list(store.results.values())
    cpu = sum(w.get("cpu_s", 0.0) for w in walks)
    sim = sum(w.get("simulated_s", 0.0) for w in walks)
    path = out_dir / "timing.json"
    path.write_text(json.dumps({
        "executor": kind, "wall_s": wall_s, "walks": len(walks), "walked_this_run": len(walks) - resumed,
        "cpu_s": cpu, "walks_per_cpu_s": len(walks) / cpu if cpu else None,
        "simulated_s": sim, "simulated_s_per_walk": sim / len(walks) if walks else None,
        "dense_grid": result.labels[0].size * len(result.labels),
    }, indent=2) + "\n")
    return path


def log_end_states(directory: Path, params_path: Path) -> list[tuple[float, float]]:
    """(interleg, body rate) of a telemetry log at every closing of the outer foot switch
    with the inner leg in stance: the last frame before it (20 ms frames)."""
    from maxloop.host.replay import angles_and_rate, load_recording
    from maxloop.host.sim_truth import load_truth
    from maxloop.host.units import load_units
    from maxloop.host.telemetry import IN_OUTER

    if not Path(directory).is_dir():
        raise UserError(f"--log {directory} is not a directory",
                        "give a directory written by maxloop log or maxloop sim")
    traces, _ = load_recording(directory)
    units = load_units(params_path)
    truth = load_truth(directory)
    if truth is not None:
        units = truth.units(units)
    angles, rate = angles_and_rate(traces, units)
    outer = (traces.inputs & IN_OUTER) != 0
    edges = [i for i in range(1, len(outer)) if outer[i] and not outer[i - 1]]
    points = [(float(angles[i - 1, 0]), float(rate[i - 1])) for i in edges]
    return [p for p in points if p[0] > 0.05]
