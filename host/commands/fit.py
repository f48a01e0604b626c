"""`maxloop fit LOG_DIR`: fit named model parameters to a recorded walk.

Reads the log's per-step figures (step period, interleg angle and body rate at heel strike,
knee extension time, the phase-normalised mean traces), walks the model (the real firmware
with the plant) with candidate values on the studies' executor until its figures, measured
the same way from its own telemetry, match the log's in the least-squares sense; prints the
fitted values with their standard deviations and the residual of every figure, and writes
runs/fit-<timestamp>/ with fit.json, fit.csv, fitted.toml and fit.png (docs/fit.md).

  maxloop fit runs/robot-1        # of the five muscle figures and the CoM, those the log determines
  maxloop fit runs/robot-1 --fit muscle_fit.preload_m --fit body.com_forward_m:0.0005
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from maxloop.core.errors import UserError
from maxloop.host.fit import AVERAGE_WALKS
from maxloop.host.fwrev import add_firmware_options
from maxloop.host.outdir import make_out_dir, new_run_dir
from maxloop.host.output import add_format_options, add_json_option
from maxloop.host.study_options import add_walk_options, walk_options

RUNS_DIR = Path("runs")
DEFAULT_MAX_ITERATIONS = 20


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("fit", help="fit model parameters to a recorded walk (robot or simulation)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", type=Path, metavar="LOG_DIR",
                   help="a recording (maxloop log) or a simulation run (maxloop sim) with telemetry.bin")
    p.add_argument("--fit", dest="names", action="append", default=[], metavar="NAME[:STEP]",
                   help="a number of the parameter file to fit, SECTION.KEY, optionally with its "
                        "finite-difference step (default 3 %% of its value; body.com_forward_m "
                        "0.5 mm); repeatable (default: of the five [muscle_fit] figures and "
                        "body.com_forward_m, those the log's figures determine at the start)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="the model to start from, and the log's units (default sim/config/max.toml)")
    p.add_argument("--skip-steps", type=int, default=None, metavar="N",
                   help="launch steps left out of the log and the model (default: [gait_metrics] "
                        "steady_skip_steps)")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed of the model's walks (default 0)")
    p.add_argument("--launch", choices=("push", "standing"), default="push",
                   help="how the model's walks start (default push)")
    p.add_argument("--average", type=int, default=AVERAGE_WALKS, metavar="K",
                   help="the model's figures of a point: the mean of K walks at and just around it "
                        "(default %(default)s); 1: one walk")
    p.add_argument("--max-iterations", type=int, default=DEFAULT_MAX_ITERATIONS, metavar="N",
                   help=f"Levenberg-Marquardt iterations at most (default {DEFAULT_MAX_ITERATIONS})")
    add_walk_options(p, inject=False)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/fit-<timestamp>)")
    add_json_option(p, "fit.json")
    p.add_argument("--require", action="append", default=[], metavar="EXPR",
                   help="NAME OP NUMBER the fit must meet, NAME one of cost, misfit, converged, "
                        "fitted.PARAM, sd.PARAM (PARAM a --fit name), e.g. 'misfit<=2'; repeatable; "
                        "exit 1 when one fails")
    add_format_options(p)
    add_firmware_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.host.fit import DEFAULT_CANDIDATES, Fitter, check_unique, parse_parameter, read_log
    from maxloop.host.fit_report import (fit_document, identifiability_lines, identifiability_table,
                                         parameter_table, residual_table, screening_document,
                                         screening_table, summary_lines, write_fit)
    from maxloop.host.fit_screen import screen
    from maxloop.host.fwrev import choose_firmware
    from maxloop.host.output import emit_json, print_fitted, result_console, status_console
    from maxloop.host.provenance import firmware_section, provenance
    from maxloop.host.run_files import add_to_json
    from maxloop.sim.studies.executor import Executor, Identity

    walk_options(args)
    if args.max_iterations < 1:
        raise UserError(f"--max-iterations {args.max_iterations} is not a count", "give 1 or more")
    if args.average < 1:
        raise UserError(f"--average {args.average} is not a count of walks", "give 1 or more")
    if args.skip_steps is not None and args.skip_steps < 0:
        raise UserError(f"--skip-steps {args.skip_steps} is not a count", "give 0 or more")
    source = args.params or DEFAULT_PARAMS_PATH
    doc = read_toml(source)
    from maxloop.sim.studies.sweep import check_points
    check_points(doc, [{}], str(source))             # the start file loads, before anything else
    parameters = [parse_parameter(n, doc) for n in (args.names or DEFAULT_CANDIDATES)]
    check_unique(parameters)
    screening_candidates = None if args.names else parameters    # the default set: screened
    from maxloop.host.gate import parse_requirements
    from maxloop.host.study_options import check_require_names, study_gate
    requirements = parse_requirements(args.require)
    check_require_names(requirements, ["cost", "misfit", "converged"]
                        + [f"{k}.{q.name}" for k in ("fitted", "sd") for q in parameters], "the fit")
    skip = args.skip_steps if args.skip_steps is not None else \
        int(doc.get("gait_metrics", {}).get("steady_skip_steps", 0))
    log = read_log(args.dir, doc, str(source), skip)
    console, status = result_console(args), status_console(args=args)
    choice = choose_firmware(args, log=status.print)

    def fitter_of(params: list) -> Fitter:
        return Fitter(log, doc, str(source), params, seed=args.seed, launch=args.launch,
                      firmware_lib=str(choice.library), average=args.average)
    fitter = fitter_of(parameters)
    if args.out is not None:
        make_out_dir(args.out)
    out_dir = args.out or new_run_dir(RUNS_DIR, "fit-")
    args.run_dir = out_dir           # what a machine failure keeps (host/cli.py)
    status.print(f"fitting {len(parameters)} parameter(s){' (those of them the figures determine)' if screening_candidates else ''} "
                 f"to {log.figures.steps} steps of {args.dir} ({log.kind}): "
                 f"{len(fitter.comparison.mean)} figures")
    identity = Identity.of(source, library=choice.library)
    with Executor(args.jobs, args.scheduler, identity) as ex, \
            Progress(TextColumn("[bold]fitting[/bold] {task.fields[what]:>8}"), BarColumn(),
                     MofNCompleteColumn(), TextColumn("walks, cost {task.fields[cost]}"),
                     TimeElapsedColumn(), console=status) as bar:
        task = bar.add_task("fit", total=None, what="start", cost="-")
        walked_before = [0]          # the screening's walks, once its fitter is replaced

        def progress(what: str, done: int, total: int) -> None:
            # fitter.walks counts the batches done; the bar's total grows batch by batch
            walked = fitter.walks + walked_before[0]
            bar.update(task, completed=walked + done, total=walked + total, what=what)

        def on_iteration(it) -> None:
            bar.update(task, cost=f"{it.cost:.1f} (iteration {it.iteration})")

        screening = None
        if screening_candidates:
            screening = screen(fitter, ex, progress)
            parameters = [screening_candidates[i] for i in screening.kept]
            check_require_names(requirements, ["cost", "misfit", "converged"]
                                + [f"{k}.{q.name}" for k in ("fitted", "sd") for q in parameters],
                                "the fit (its default set, as screened: name a parameter "
                                "with --fit to fit it)")
            fitter, walked_before[0] = fitter_of(parameters), screening.walks
        result = fitter.run(ex, progress, max_iterations=args.max_iterations, log=on_iteration)
    if screening is not None:
        print_fitted(console, args, *screening_table(screening), key_width=24)
    print_fitted(console, args, *parameter_table(result), key_width=24)
    print_fitted(console, args, *residual_table(result), key_width=24)
    print_fitted(console, args, *identifiability_table(result), key_width=24)
    for line in identifiability_lines(result):
        console.print(line)
    for line in summary_lines(result):
        console.print(line)
    written = write_fit(out_dir, result, Path(source))
    prov = provenance(getattr(args, "argv", None), firmware=firmware_section(choice.library, choice.origin),
                      params_path=Path(source), params_copy=None)
    add_to_json(out_dir / "fit.json", {"provenance": prov,
                                       "screening": screening_document(screening)})
    status.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written))
    doc_out = fit_document(result)
    doc_out["provenance"] = prov
    doc_out["screening"] = screening_document(screening)
    figures: dict = {"cost": result.lsq.cost, "misfit": result.lsq.misfit,
                     "converged": bool(result.lsq.converged), "fitted": {}, "sd": {}}
    for i, q in enumerate(result.parameters):      # dotted names: nested as the gate reads them
        for k, v in (("fitted", float(result.values[i])), ("sd", float(result.sd[i]))):
            node = figures[k]
            *head, last = q.name.split(".")
            for part in head:
                node = node.setdefault(part, {})
            node[last] = v if math.isfinite(v) else None
    doc_out["gate"] = gate = study_gate(figures, requirements, "the fit")
    add_to_json(out_dir / "fit.json", {"gate": gate})
    emit_json(args, doc_out)
    if not all(math.isfinite(v) for v in result.sd):
        status.print("[yellow]some parameters are not determined by these figures (sd nan): "
                     "fit fewer, or a longer log[/yellow]")
    from maxloop.host.output import verdict_console
    from maxloop.host.study_options import study_verdict
    verdict_console().print(study_verdict(gate))       # printed under --quiet too
    return 0 if gate["passed"] else 1

