"""`maxloop stability`: is the walker's cycle stable, and how quickly does it recover?

Walks the closed loop from `--launches` push launches scattered around the default one
(stance-leg rate +-15 %, swing-leg rate +-30 %, swing-leg angle +-0.03 rad, times --spread),
in parallel, and estimates the Floquet multipliers of the stride-to-stride map of the end
states just before heel strike, as the study does (sim/studies/stability.py, docs/stability.md).
Writes `runs/stability-<timestamp>/` with stability.json and stability.png.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from maxloop.host.fwrev import add_firmware_options
from maxloop.host.outdir import make_out_dir, new_run_dir
from maxloop.host.output import add_format_options, add_json_option
from maxloop.core.errors import UserError, os_error
from maxloop.host.study_options import add_walk_length_options, add_walk_options, walk_length, walk_options

RUNS_DIR = Path("runs")
# What --require may name (docs/gate.md): the largest |multiplier| of both sections, per
# section, its stride pairs, and the launches that fell.
REQUIRE_NAMES = ("largest_abs", "outer.largest_abs", "inner.largest_abs", "outer.stride_pairs",
                 "inner.stride_pairs", "fell")
MIN_SECONDS = 15.0      # five strides per section after the launch's at ~1 Hz


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("stability", help="Floquet multipliers of the walker from perturbed launches",
                              description=__doc__)
    p.add_argument("--launches", type=int, default=16, metavar="N", help="perturbed launches (default 16)")
    p.add_argument("--spread", type=float, default=1.0, metavar="X",
                   help="scale of the launch scatter (default 1)")
    add_walk_length_options(p, each=True)
    p.add_argument("--seed", type=int, default=0, help="seed of the launch scatter (default 0)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default sim/config/max.toml)")
    add_walk_options(p, target=True)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/stability-<timestamp>)")
    p.add_argument("--no-plots", action="store_true", help="skip stability.png")
    add_json_option(p, "stability.json (with its gate)")
    add_format_options(p)
    p.add_argument("--allow-uncertain", action="store_true",
                   help="pass when the bootstrap range (5..95 %%) of the largest |multiplier| "
                        "reaches 1 though the estimate is below it (default: that fails, exit 1)")
    p.add_argument("--require", action="append", default=[], metavar="EXPR",
                   help="NAME OP NUMBER the estimate must meet, NAME one of "
                        + ", ".join(REQUIRE_NAMES) + " (e.g. 'largest_abs<=0.6'); repeatable")
    add_firmware_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.plant.params import params_from_mapping
    from maxloop.sim.studies.stability import estimate, launch_points, walk_launches
    from maxloop.host.fwrev import choose_firmware
    from maxloop.host.output import emit_json, print_fitted, result_console, status_console, verdict_console
    from maxloop.host.gate import parse_requirements
    from maxloop.host.study_options import check_require_names

    if args.launches < 2:
        raise UserError(f"--launches {args.launches} is too few to fit a map", "give --launches 2 or more")
    if not (math.isfinite(args.spread) and args.spread > 0):
        raise UserError(f"--spread {args.spread} is not a scale", "give a positive --spread, e.g. 1")
    faults = walk_options(args)
    requirements = parse_requirements(args.require)
    check_require_names(requirements, list(REQUIRE_NAMES), "the stability estimate")
    source = args.params or DEFAULT_PARAMS_PATH
    doc = read_toml(source)
    params = params_from_mapping(doc, str(source))
    seconds, steps = walk_length(args, params.gait.step_frequency_hz, min_s=MIN_SECONDS)
    console, status, verdict = result_console(args), status_console(args=args), verdict_console()
    choice = choose_firmware(args, log=status.print)
    if args.target == "pic":
        from maxloop.firmware.pic import check_available
        check_available()                 # the image and the shim, before any walk
    from maxloop.sim.studies.executor import Identity
    identity = Identity.of(source, library=choice.library)   # every worker must see these files
    if args.out is not None:
        make_out_dir(args.out)       # before the walks: an unwritable place fails now
    out_dir = args.out or new_run_dir(RUNS_DIR, "stability-")   # never another study's
    args.run_dir = out_dir           # what a machine failure keeps (host/cli.py)
    points = launch_points(doc, args.launches, args.spread, args.seed)
    with Progress(TextColumn("[bold]launching[/bold]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("walks"), TimeElapsedColumn(), console=status) as bar:
        task = bar.add_task("walks", total=len(points))
        walks = walk_launches(doc, str(source), points, seconds, args.jobs, max_steps=steps,
                              progress=lambda done, total: bar.update(task, completed=done),
                              firmware_lib=str(choice.library) if args.target == "host" else None,
                              scheduler=args.scheduler,
                              identity=identity, faults=faults, target=args.target)
    fell = sum(w.fell for w in walks)
    results, no_estimate = [], []
    for section in ("outer", "inner"):
        try:
            results.append(estimate(walks, section, seed=args.seed))
        except UserError as err:     # too few strides: no estimate, which fails the gate
            no_estimate.append({"section": section, "why": err.cause, "fix": err.fix})
            verdict.print(f"[red]no estimate at the {section} heel strikes: {err.cause}[/red]")

    print_fitted(console, args, *stability_table(params, results, len(walks), args.spread, fell))
    doc_out = stability_json(args, str(source), walks, results, fell, seconds)
    doc_out["no_estimate"] = no_estimate
    doc_out["gate"] = stability_gate(results, no_estimate, requirements, fell, args.allow_uncertain)
    from maxloop.host.provenance import copy_params, firmware_section, provenance
    doc_out["provenance"] = provenance(getattr(args, "argv", None),
                                       firmware=firmware_section(choice.library, choice.origin),
                                       params_path=Path(source))
    try:
        written = [out_dir / "stability.json"]       # out_dir was made before the walks
        written[0].write_text(json.dumps(doc_out, indent=2) + "\n")
        written.append(copy_params(Path(source), out_dir))
        if not args.no_plots and results:
            from maxloop.sim.studies.plots import plot_stability
            written.append(plot_stability(out_dir / "stability.png", walks, results))
    except OSError as err:
        raise os_error(err, f"cannot write to {out_dir}: {err}", "give a writable --out directory") from None
    status.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written))
    gate = doc_out["gate"]
    verdict.print("gate: passed (every multiplier inside the unit circle)" if gate["passed"] else
                 "[red]gate: FAILED: " + "; ".join(gate["failed"]) + "[/red]")
    emit_json(args, doc_out)
    return 0 if gate["passed"] else 1


def stability_table(params, results, launches: int, spread: float, fell: int) -> tuple[str, list, list]:
    """(title, headers, rows) of the estimate for host/output.py print_fitted: the fixed point
    and the multipliers of each section beside the study's."""
    ref = params.end_state_sim
    title = f"stride map at heel strikes: {launches} launches (spread {spread:g}), {fell} fell"
    headers = [("section (heel strike of)", "left"), ("interleg rad", "right"),
               ("interleg rate rad/s", "right"), ("body rate rad/s", "right"),
               ("|multipliers|", "right"), ("largest, 5..95 %", "right"), ("stride pairs", "right")]
    rows: list = [(["reference (sim)", f"{ref.interleg_rad:.3f}", f"{ref.interleg_rate_rad_s:.3f}",
                    f"{ref.body_rate_rad_s:.3f}", "inside unit circle", "", ""], "dim")]
    for m in results:
        mags = ", ".join(f"{abs(e):.2f}" for e in m.eigenvalues)
        verdict = "" if m.stable else " [red]unstable[/red]"
        lo, hi = m.largest_spread
        spread_text = f"{lo:.2f}..{hi:.2f}" + (" [yellow]reaches 1[/yellow]" if hi >= 1.0 else "")
        rows.append(([m.section, *(f"{v:.3f}" for v in m.fixed_point), mags + verdict,
                      spread_text, str(m.strides)], None))
    return title, headers, rows


def stability_gate(results, no_estimate: list[dict], requirements=(), fell: int = 0,
                   allow_uncertain: bool = False) -> dict:
    """Passed when both sections have an estimate, every multiplier lies inside the unit
    circle (largest |multiplier| < 1), the bootstrap range (5..95 %) of the largest stays
    below 1 (unless `allow_uncertain`) and every --require holds; docs/gate.md."""
    from maxloop.host.gate import check_requirement
    failed = [f"{m.section}: largest |multiplier| {m.largest:.3f} >= 1" for m in results if not m.stable]
    if not allow_uncertain:
        failed += [f"{m.section}: the 5..95 % range of the largest |multiplier| reaches "
                   f"{m.largest_spread[1]:.2f} >= 1 (uncertain; --allow-uncertain accepts it)"
                   for m in results if m.stable and m.largest_spread[1] >= 1.0]
    failed += [f"{n['section']}: no estimate ({n['why']})" for n in no_estimate]
    figures: dict = {"fell": fell, "largest_abs": None, "outer": {"largest_abs": None, "stride_pairs": None},
                     "inner": {"largest_abs": None, "stride_pairs": None}}
    for m in results:
        figures[m.section] = {"largest_abs": m.largest, "stride_pairs": m.strides}
    if results and not no_estimate:
        figures["largest_abs"] = max(m.largest for m in results)
    checks = [check_requirement(figures, r, "the stability estimate") for r in requirements]
    failed += [f"{c.what} ({c.why})" for c in checks if not c.passed]
    return {"passed": not failed, "failed": failed, "checks": [c.as_dict() for c in checks]}


def stability_json(args: argparse.Namespace, source: str, walks, results, fell: int,
                   seconds: float) -> dict:
    return {
        "settings": {"params": source, "launches": args.launches,
                     "spread": args.spread, "seconds": seconds, "steps": args.steps,
                     "seed": args.seed},
        "fell": fell,
        "launches": [{"launch": dict(w.launch), "steps": len(w.swing_feet), "fell": w.fell} for w in walks],
        "sections": [{
            "section": m.section,
            "fixed_point": {"interleg_rad": m.fixed_point[0], "interleg_rate_rad_s": m.fixed_point[1],
                            "body_rate_rad_s": m.fixed_point[2]},
            "multipliers": [{"re": e.real, "im": e.imag, "abs": abs(e)} for e in m.eigenvalues],
            "largest_abs": m.largest,
            "largest_abs_5_95": list(m.largest_spread),
            "stable": m.stable,
            "stride_pairs": m.strides,
            "walks_used": m.walks,
            "noise_scaled_rms": m.noise,
        } for m in results],
    }
