"""`maxloop pointmass`: the point-mass walker with a bisecting upper body (docs/pointmass.md).

    maxloop pointmass cycle   [--plot step.png]         fixed point, gait figures vs Table II
    maxloop pointmass floquet                            Floquet multipliers of the cycle
    maxloop pointmass basin   [--cells 20] [--plot basin.png]   cell mapping, uniform error
    maxloop pointmass sweep-k [--to 0.1 --step 0.01] [--plot bif.png]
    maxloop pointmass sweep   --param body_mass --from 0 --to 0.9 --steps 10
    maxloop pointmass match   --body-mass 0.9 --body-length 1.0

Every subcommand takes --params FILE, --set NAME=VALUE (repeatable) and --json PATH.
"""
from __future__ import annotations

import argparse
import math
import json
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from maxloop.core.errors import UserError, os_error
from maxloop.sim.pointmass.params import PointMassParams, load_params, load_reference_cycle
from maxloop.sim.pointmass.plots import plot_basin, plot_bifurcation, plot_step
from maxloop.host.study_options import add_scheduler_options, scheduler_options

console = Console()          # results; stderr while --json - holds stdout (see _with_consoles)
status = Console(stderr=True)   # progress and "wrote ..." lines
MAX_CELLS_PER_AXIS = 200       # 8 million cells: hours of step maps, a few hundred MB
PARAM_NAMES = ("foot_mass", "body_mass", "body_length", "hip_spring", "slope_rad")


def register(subparsers: argparse._SubParsersAction) -> None:
    top = subparsers.add_parser(
        "pointmass", help="the point-mass walker: limit cycle, stability, basin, parameter studies",
        description="The simplest walking model with a point-mass upper body on a bisecting hip "
                    "(scaled units: leg 1, g 1, time sqrt(leg/g)). See docs/pointmass.md.")
    sub = top.add_subparsers(dest="pointmass_command", required=True)

    def add(name: str, help_: str, func) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.add_argument("--params", type=Path, default=None,
                       help="parameter file (default sim/config/pointmass.toml)")
        p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                       help=f"override a parameter ({', '.join(PARAM_NAMES)}); repeatable")
        p.add_argument("--json", default=None, metavar="PATH|-",
                       help="write the results as JSON to PATH, or to stdout with '-' (then nothing "
                            "else goes to stdout)")
        p.set_defaults(func=_with_consoles(func))
        return p

    p = add("cycle", "find the period-one gait (Newton) and its figures, compared with Table II", _cycle)
    p.add_argument("--plot", type=Path, default=None, metavar="PNG", help="plot the angles over one step")

    add("floquet", "Floquet multipliers of the period-one gait", _floquet)

    p = add("basin", "basin of attraction by cell mapping over (theta0, theta0_rate, phi0_rate)", _basin)
    p.add_argument("--cells", type=int, nargs="+", default=[20], metavar="N",
                   help="cells per axis: one number for all three, or three (default 20)")
    p.add_argument("--theta0", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="theta0 range (default 0.20 0.80)")
    p.add_argument("--theta0-rate", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="theta0_rate range (default -0.90 -0.10)")
    p.add_argument("--phi0-rate", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="phi0_rate range (default -0.80 1.40)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    add_scheduler_options(p)
    p.add_argument("--no-uniform-error", action="store_true",
                   help="skip the search for the largest uniform relative error")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="plot three slices of the basin through the fixed point")

    p = add("sweep-k", "lower the hip spring k: period-one stability, attractors, falls", _sweep_k)
    p.add_argument("--from", dest="k_from", type=float, default=None, help="start k (default: the file's)")
    p.add_argument("--to", dest="k_to", type=float, default=0.10, help="lowest k (default 0.10)")
    p.add_argument("--step", dest="k_step", type=float, default=0.01, help="k decrement (default 0.01)")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="bifurcation diagram: theta0 of the attractor against k")

    p = add("sweep", "follow the period-one gait through a range of one parameter", _sweep)
    p.add_argument("--param", required=True, choices=PARAM_NAMES, help="the parameter to vary")
    p.add_argument("--from", dest="v_from", type=float, required=True, help="its first value")
    p.add_argument("--to", dest="v_to", type=float, required=True, help="its last value")
    p.add_argument("--steps", type=int, default=10, help="number of values (default 10)")

    p = add("match", "for a changed body, the k and slope that give a target step length and time", _match)
    p.add_argument("--body-mass", type=float, default=None, help="new m_b")
    p.add_argument("--body-length", type=float, default=None, help="new l_b")
    p.add_argument("--foot-mass", type=float, default=None, help="new m_f")
    p.add_argument("--step-length", type=float, default=None,
                   help="target step length (default: the default gait's)")
    p.add_argument("--step-time", type=float, default=None,
                   help="target step time (default: the default gait's)")


# --- helpers --------------------------------------------------------------------------

def _with_consoles(func):
    """Run `func` with the results console on stdout, or on stderr under --json -."""
    def run(args) -> int:
        global console
        console = Console(stderr=getattr(args, "json", None) == "-")
        return func(args)
    return run


def _load(args) -> PointMassParams:
    p = load_params(args.params)
    changes: dict[str, float] = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in PARAM_NAMES:
            raise UserError(f"--set {item!r} is not NAME=VALUE with a known NAME",
                            f"use one of {', '.join(PARAM_NAMES)}, e.g. --set hip_spring=0.3")
        try:
            changes[name] = float(value)
        except ValueError:
            raise UserError(f"--set {item!r}: {value!r} is not a number", "give a plain number") from None
    return p.replace(**changes) if changes else p


def _default_gait(args, p: PointMassParams):
    """Period-one gait, Newton started from Table II (continued from the file's parameters
    when --set moved them)."""
    from maxloop.sim.pointmass.cycle import NoCycle, gait
    from maxloop.sim.pointmass.sweeps import continue_gait

    z_ref = load_reference_cycle(args.params).state()
    try:
        return gait(z_ref, p)
    except NoCycle:
        pass
    base = load_params(args.params)
    z = z_ref
    try:
        for name in PARAM_NAMES:          # walk the parameters over one at a time
            target = getattr(p, name)
            if target != getattr(base, name):
                pts = continue_gait(base, name, np.linspace(getattr(base, name), target, 21), z)
                if pts[-1].gait is None:
                    raise NoCycle(name)
                z = pts[-1].gait.state
                base = base.replace(**{name: target})
        return gait(z, p)
    except NoCycle:
        raise UserError("no period-one gait found for these parameters",
                        "move the parameters closer to sim/config/pointmass.toml") from None


@contextmanager
def _progress(total: int | None, label: str):
    with Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=status, transient=True) as prog:
        task = prog.add_task(label, total=total)
        yield lambda n=1: prog.advance(task, n)


def _write_json(args, data: dict) -> None:
    """The results, with their provenance (docs/provenance.md), where --json says."""
    target = args.json
    if target is None:
        return
    from maxloop.host.provenance import provenance
    from maxloop.sim.pointmass.params import DEFAULT_CONFIG_PATH
    params_path = Path(args.params) if args.params else DEFAULT_CONFIG_PATH
    data = {**data, "provenance": provenance(getattr(args, "argv", None),
                                             params_path=params_path if params_path.is_file() else None,
                                             params_copy=None)}
    def conv(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        if isinstance(o, complex):
            return [o.real, o.imag]
        raise TypeError(type(o))
    text = json.dumps(data, indent=2, default=conv) + "\n"
    if target == "-":
        sys.stdout.write(text)
        return
    path = Path(target)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as err:
        raise os_error(err, f"cannot write {path}: {err.strerror}", "choose a writable path") from None
    status.print(f"wrote {path}")


def _saved(path: Path) -> None:
    status.print(f"wrote {path}")


def _params_dict(p: PointMassParams) -> dict:
    return {n: getattr(p, n) for n in PARAM_NAMES}


def _fmt_mult(m: complex) -> str:
    return f"{m.real:+.4f}" if abs(m.imag) < 1e-12 else f"{m.real:+.4f} {m.imag:+.4f}i"


def _mult_table(g) -> Table:
    t = Table(title="Floquet multipliers (step map on the states after heel strike)")
    t.add_column("#", justify="right")
    t.add_column("multiplier", justify="right")
    t.add_column("|multiplier|", justify="right")
    for i, m in enumerate(g.multipliers, 1):
        t.add_row(str(i), _fmt_mult(m), f"{abs(m):.4f}")
    return t


# --- subcommands ----------------------------------------------------------------------

def _cycle(args) -> int:
    p = _load(args)
    ref = load_reference_cycle(args.params)
    g = _default_gait(args, p)
    t = Table(title="Period-one gait, states just after heel strike (scaled units)")
    t.add_column("state")
    t.add_column("found", justify="right")
    t.add_column("Table II", justify="right")
    t.add_column("difference", justify="right")
    for name, val, r in (("theta0 (rad)", g.theta0_rad, ref.theta0_rad),
                         ("phi0 = 2 theta0 (rad)", 2 * g.theta0_rad, ref.phi0_rad),
                         ("theta0_rate", g.theta0_rate, ref.theta0_rate),
                         ("phi0_rate", g.phi0_rate, ref.phi0_rate)):
        t.add_row(name, f"{val:+.5f}", f"{r:+.4f}", f"{val - r:+.1e}")
    console.print(t)
    f = Table(title="Gait figures")
    f.add_column("figure")
    f.add_column("value", justify="right")
    rows = [("step length (leg lengths)", f"{g.step_length:.4f}"), ("step time (sqrt(l/g))", f"{g.step_time:.4f}"),
            ("speed (sqrt(g l))", f"{g.speed:.4f}"),
            ("specific resistance (impact loss / weight distance)", f"{g.specific_resistance:.5f}"),
            ("sin(slope)", f"{np.sin(p.slope_rad):.5f}"),
            ("largest |multiplier|", f"{g.max_multiplier:.4f} ({'stable' if g.stable else 'UNSTABLE'})"),
            ("old stance foot lift-off rate", f"{g.old_foot_liftoff_rate:+.4f}")]
    for r in rows:
        f.add_row(*r)
    console.print(f)
    if args.plot:
        _saved(plot_step(args.plot, g.state, p))
    _write_json(args, {"params": _params_dict(p), "gait": g.as_dict(),
                            "table_ii": ref.__dict__})
    return 0


def _floquet(args) -> int:
    p = _load(args)
    g = _default_gait(args, p)
    console.print(_mult_table(g))
    console.print(f"largest |multiplier| {g.max_multiplier:.4f}: "
                  f"{'stable (all inside the unit circle)' if g.stable else 'UNSTABLE'}")
    _write_json(args, {"params": _params_dict(p), "fixed_point": g.state,
                            "multipliers": [[m.real, m.imag] for m in g.multipliers],
                            "moduli": [abs(m) for m in g.multipliers], "stable": g.stable})
    return 0


def _basin(args) -> int:
    from maxloop.sim.pointmass.basin import BasinGrid, basin, uniform_relative_error
    from maxloop.sim.studies.executor import Executor

    p = _load(args)
    g = _default_gait(args, p)
    cells = args.cells * 3 if len(args.cells) == 1 else args.cells
    if len(cells) != 3 or min(cells) < 2 or max(cells) > MAX_CELLS_PER_AXIS:
        raise UserError(f"--cells {args.cells} must be one or three numbers from 2 to {MAX_CELLS_PER_AXIS}", "e.g. --cells 20 or --cells 30 30 20")
    d = BasinGrid()
    rng = [args.theta0 or d.theta0[:2], args.theta0_rate or d.theta0_rate[:2], args.phi0_rate or d.phi0_rate[:2]]
    for (lo, hi), name in zip(rng, ("--theta0", "--theta0-rate", "--phi0-rate")):
        if not hi > lo:
            raise UserError(f"{name} {lo} {hi}: the range is empty", "give LO < HI")
    if rng[0][0] <= 0:
        raise UserError("--theta0 must be above 0 (just after heel strike theta0 > 0)", "e.g. --theta0 0.2 0.6")
    grid = BasinGrid(*(tuple((float(lo), float(hi), int(n))) for (lo, hi), n in zip(rng, cells)))
    scheduler_options(args)
    eps = None
    with Executor(args.workers, args.scheduler) as ex:
        if ex.dashboard_link:
            console.print(f"Dask dashboard: {ex.dashboard_link}")
        with _progress(grid.size, f"cell mapping {cells[0]}x{cells[1]}x{cells[2]}") as adv:
            b = basin(p, g.state, grid, mapper=ex.map, progress=adv)
        if not args.no_uniform_error:
            with _progress(None, "uniform relative error (levels tried)") as adv:
                eps = uniform_relative_error(p, g.state, mapper=ex.map, batch=ex.jobs, progress=adv)
    t = Table(title="Basin of attraction (simple cell mapping)")
    t.add_column("figure")
    t.add_column("value", justify="right")
    t.add_row("grid", f"{cells[0]}x{cells[1]}x{cells[2]} over theta0 {rng[0]}, theta0_rate {rng[1]}, phi0_rate {rng[2]}")
    t.add_row("cells in the basin", f"{int(b.in_basin.sum())} of {grid.size} ({100 * b.fraction:.1f} %)")
    t.add_row("basin volume (rad^3/time^2)", f"{b.volume:.4f}")
    t.add_row("fixed point's cell in the basin", "yes" if b.contains(g.state) else "NO")
    t.add_row("periodic cell groups found", str(len(b.groups)))
    if eps is not None:
        t.add_row("largest uniform relative error", f"{100 * eps:.1f} % (all 26 sign combinations recover)")
    console.print(t)
    if args.plot:
        _saved(plot_basin(args.plot, b, g.state))
    _write_json(args, {"params": _params_dict(p), "fixed_point": g.state,
                            "grid": {"theta0": grid.theta0, "theta0_rate": grid.theta0_rate,
                                     "phi0_rate": grid.phi0_rate},
                            "cells_in_basin": int(b.in_basin.sum()), "cells": grid.size,
                            "fraction": b.fraction, "volume": b.volume, "uniform_relative_error": eps,
                            "in_basin": b.in_basin.astype(int).tolist()})
    return 0


def _sweep_k(args) -> int:
    from maxloop.sim.pointmass.sweeps import sweep_k

    p = _load(args)
    g = _default_gait(args, p)
    k0 = p.hip_spring if args.k_from is None else args.k_from
    if args.k_step <= 0 or not all(math.isfinite(v) for v in (k0, args.k_to, args.k_step)):
        raise UserError(f"--step {args.k_step:g} is not a step of k", "give --step above 0, e.g. --step 0.01")
    if args.k_to >= k0 or args.k_to < 0:
        raise UserError(f"sweep from k={k0} down to {args.k_to} in steps of {args.k_step} is empty",
                        "give 0 <= --to < --from and --step > 0")
    if (k0 - args.k_to) / args.k_step > 10_000:
        raise UserError(f"sweep from k={k0} down to {args.k_to} in steps of {args.k_step}: "
                        "more than 10000 steps", "give a larger --step, e.g. --to 0.1 --step 0.01")
    if k0 != p.hip_spring:
        from maxloop.sim.pointmass.sweeps import continue_gait
        pts = continue_gait(p, "hip_spring", np.linspace(p.hip_spring, k0, 11), g.state)
        if pts[-1].gait is None:
            raise UserError(f"no period-one gait at k={k0}", "start nearer the file's k")
        g = pts[-1].gait
    ks = np.round(np.arange(k0, args.k_to - 1e-12, -args.k_step), 10)
    with _progress(len(ks), "k sweep") as adv:
        r = sweep_k(p, g.state, ks, progress=adv)
    t = Table(title="Hip spring sweep (downward)")
    for col in ("k", "period-one theta0", "step time", "largest |mult|", "critical multiplier", "attractor"):
        t.add_column(col, justify="right")
    for pt in r.points:
        if pt.gait:
            cyc = (f"{pt.gait.theta0_rad:.4f}", f"{pt.gait.step_time:.3f}", f"{pt.gait.max_multiplier:.3f}",
                   _fmt_mult(pt.gait.multipliers[0]))
        else:
            cyc = ("-", "-", "-", "-")
        a = pt.attractor
        if a is None or a.fell:
            att = "falls" if a is None else a.fell.split(" (")[0]
        elif a.period is None:
            att = "walks, aperiodic"
        else:
            att = f"period {a.period}"
        t.add_row(f"{pt.value:.3f}", *cyc, att)
    console.print(t)
    s = Table(title="Where the gait changes")
    s.add_column("figure")
    s.add_column("k", justify="right")
    s.add_row("period one loses stability" + (f" (multiplier {_fmt_mult(r.lost_multiplier)})" if r.lost_multiplier is not None else ""),
              "-" if r.k_period_one_lost is None else f"{r.k_period_one_lost:.4f}")
    s.add_row("lowest swept k with a stable periodic gait",
              "-" if r.k_lowest_periodic is None else f"{r.k_lowest_periodic:.4f}")
    s.add_row("lowest k at which the walker still walks",
              "-" if r.k_lowest_walking is None else f"{r.k_lowest_walking:.4f}")
    s.add_row("periods seen", ", ".join(f"{'aperiodic' if q is None else q}: k {min(v):.3f}..{max(v):.3f}"
                                        for q, v in r.periods_seen.items()))
    console.print(s)
    if args.plot:
        _saved(plot_bifurcation(args.plot, r))
    _write_json(args, {"params": _params_dict(p), **r.as_dict()})
    return 0


def _sweep(args) -> int:
    from maxloop.sim.pointmass.sweeps import continue_gait

    p = _load(args)
    g = _default_gait(args, p)
    if args.steps < 2:
        raise UserError("--steps must be at least 2", "e.g. --steps 10")
    if not (math.isfinite(args.v_from) and math.isfinite(args.v_to)) or args.steps > 10_000:
        raise UserError(f"--from {args.v_from} --to {args.v_to} --steps {args.steps}: the ends must be "
                        "finite numbers and the steps at most 10000", "e.g. --from 0.3 --to 0.5 --steps 10")
    start = getattr(p, args.param)
    values = np.linspace(args.v_from, args.v_to, args.steps)
    state = g.state
    if args.v_from != start:        # continue from the file's value to the start
        pre = continue_gait(p, args.param, np.linspace(start, args.v_from, 11), g.state)
        if pre[-1].gait is None:
            raise UserError(f"no period-one gait at {args.param}={args.v_from}",
                            "start the sweep nearer the file's value")
        state = pre[-1].gait.state
    with _progress(len(values), f"{args.param} sweep") as adv:
        pts = continue_gait(p, args.param, values, state, progress=adv)
    t = Table(title=f"Period-one gait against {args.param}")
    for col in (args.param, "theta0", "step length", "step time", "speed", "largest |mult|", "stable"):
        t.add_column(col, justify="right")
    for pt in pts:
        if pt.gait is None:
            t.add_row(f"{pt.value:.4f}", "no gait", "", "", "", "", "")
            continue
        q = pt.gait
        t.add_row(f"{pt.value:.4f}", f"{q.theta0_rad:.4f}", f"{q.step_length:.4f}", f"{q.step_time:.4f}",
                  f"{q.speed:.4f}", f"{q.max_multiplier:.4f}", "yes" if q.stable else "no")
    console.print(t)
    _write_json(args, {"params": _params_dict(p), "param": args.param,
                            "points": [pt.as_dict() for pt in pts]})
    return 0


def _match(args) -> int:
    from maxloop.sim.pointmass.match import NoMatch, match

    p = _load(args)
    g = _default_gait(args, p)
    body = {k: v for k, v in (("body_mass", args.body_mass), ("body_length", args.body_length),
                              ("foot_mass", args.foot_mass)) if v is not None}
    if not body:
        raise UserError("match needs a changed body", "give --body-mass, --body-length and/or --foot-mass")
    length = g.step_length if args.step_length is None else args.step_length
    time = g.step_time if args.step_time is None else args.step_time
    p.replace(**body)     # validates the new body
    try:
        with _progress(12, "match") as adv:
            m = match(p, g.state, body, length, time, progress=adv)
    except NoMatch as err:
        raise UserError(f"match failed: {err}", "try a smaller change of the body or other targets") from None
    t = Table(title="Match: k and slope for the changed body")
    t.add_column("figure")
    t.add_column("value", justify="right")
    for name, v in body.items():
        t.add_row(name, f"{v:.4f}")
    t.add_row("target step length / step time", f"{length:.4f} / {time:.4f}")
    t.add_row("hip spring k", f"{m.hip_spring:.4f}")
    t.add_row("slope gamma (rad)", f"{m.slope_rad:.4f}")
    t.add_row("step length / step time reached", f"{m.gait.step_length:.6f} / {m.gait.step_time:.6f}")
    t.add_row("fixed point (theta0, theta0_rate, phi0_rate)",
              ", ".join(f"{v:+.4f}" for v in m.gait.state))
    t.add_row("multipliers", ", ".join(_fmt_mult(x) for x in m.gait.multipliers))
    t.add_row("largest |multiplier|", f"{m.gait.max_multiplier:.4f} ({'stable' if m.gait.stable else 'UNSTABLE'})")
    console.print(t)
    _write_json(args, {"params": _params_dict(m.params), "body": body, "target_step_length": length,
                            "target_step_time": time, "gait": m.gait.as_dict()})
    return 0
