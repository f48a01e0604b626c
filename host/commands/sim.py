"""`maxloop sim` (= `make sim`): walk the default robot in closed loop and report.

Walks Max with the real firmware for about a minute of simulated time (or `--steps N`),
shows a progress bar, prints the gait figures beside the study's, and writes
`runs/<timestamp>/`: summary.json, run.json, steps.csv, truth.npz, telemetry.bin and PNG
plots (docs/sim.md).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from core.errors import UserError

if TYPE_CHECKING:
    from sim.plant.floor import Floor

DEFAULT_SECONDS = 60.0
RUNS_DIR = Path("runs")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sim", help="walk the simulated robot in closed loop and report",
                              description=__doc__)
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="stop after N complete steps (default: walk for --seconds)")
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help=f"simulated time limit (default {DEFAULT_SECONDS:g} s, or enough for --steps)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--target", choices=("host", "pic", "both"), default="host",
                   help="the firmware build that walks: the host library (default), the PIC image "
                        "in gpsim (needs make firmware pil), or both, compared (docs/pic.md)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default sim/config/max.toml)")
    p.add_argument("--launch", choices=("push", "standing"), default="push",
                   help="initial state: a push near the cycle, or standing (default push)")
    p.add_argument("--floor", default="level", metavar="SPEC",
                   help="level (default) | step:X_M:RISE_M (negative rise: a step down) | "
                        "slope:ANGLE_RAD[:START_X_M] | random:SEED[:AMPLITUDE_M]")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run directory (default runs/<timestamp>)")
    p.add_argument("--summary-json", type=Path, default=None, metavar="PATH",
                   help="also write summary.json here")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--canister-g", type=float, default=None, metavar="G",
                   help="CO2 left in the canister at the start (default: full; docs/gas.md)")
    p.add_argument("--dissipation", action="store_true",
                   help="also account where the energy goes: heel strikes, chain damping, knee "
                        "stops (doubles the run time; docs/sim.md)")
    p.add_argument("--serve-pty", action="store_true",
                   help="serve the firmware's UART on a pseudo-terminal (prints its path, waits "
                        "for a reader, paces bytes in real time; docs/logging.md)")
    p.add_argument("--fast", action="store_true",
                   help="with --serve-pty: write as fast as the reader reads, not in real time")
    p.add_argument("--reader-timeout", type=float, default=120.0, metavar="S",
                   help="with --serve-pty: how long to wait for a reader (default 120 s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Walk, report, write the run directory."""
    from sim.loop.config import load_loop_config
    from sim.plant.params import load_params

    console = Console()
    if args.steps is not None and args.steps < 1:
        raise UserError(f"--steps {args.steps} is not a number of steps", "give --steps 1 or more")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UserError(f"--seconds {args.seconds} is not a duration", "give a positive --seconds")
    params = load_params(args.params)
    loop = load_loop_config(args.params)
    if args.seconds is not None:
        max_s = args.seconds
    elif args.steps is not None:
        # room for the steps at half the reference frequency, plus the launch
        max_s = 10.0 + 2.0 * args.steps / params.gait.step_frequency_hz
    else:
        max_s = DEFAULT_SECONDS
    out_dir = args.out or RUNS_DIR / time.strftime("%Y%m%d-%H%M%S")
    floor = parse_floor(args.floor)      # before make_observers: it may wait for a pty reader
    if args.target == "both":
        if args.serve_pty:
            raise UserError("--serve-pty serves one firmware's telemetry", "give --target host or pic")
        if args.summary_json is not None:
            raise UserError("--summary-json takes one walk's summary",
                            "give --target host or pic, or read DIR/host/summary.json and "
                            "DIR/pic/summary.json of --target both")
        runs = {t: walk(args, t, params, loop, floor, max_s, out_dir / t, console)
                for t in ("host", "pic")}
        report_both(runs, out_dir, console)
    else:
        walk(args, args.target, params, loop, floor, max_s, out_dir, console)
    return 0   # a fall is a result (summary.json "fell"), not a command error


def walk(args: argparse.Namespace, target: str, params: object, loop: object, floor: "Floor",
         max_s: float, out_dir: Path, console: Console) -> tuple:
    """One walk on one firmware target; prints its table and writes its run directory.
    Returns (RunResult, summary)."""
    from binding.pic import firmware_for
    from sim.loop.cosim import Cosim
    from sim.loop.report import build_summary, gait_table, write_run

    firmware = firmware_for(target)      # a missing image or shim is a UserError here
    observers = make_observers(args, params, console)
    try:
        cosim = Cosim(params, loop, seed=args.seed, launch=args.launch, floor=floor,
                      observers=observers, firmware=firmware)
        if target == "pic":
            firmware.start_timing()          # cycles of every interrupt and control tick

        with Progress(TextColumn(f"[bold]walking ({target})[/bold]"), BarColumn(),
                      TextColumn("{task.fields[t]:6.1f} s simulated, {task.fields[steps]} steps"),
                      TimeElapsedColumn(), console=console, transient=False) as bar:
            total = float(args.steps) if args.steps is not None else max_s
            task = bar.add_task("walk", total=total, t=0.0, steps=0)

            def progress(t_s: float, steps: int) -> None:
                done = steps if args.steps is not None else t_s
                bar.update(task, completed=min(done, total), t=t_s, steps=steps)

            result = cosim.run(max_time_s=max_s, max_steps=args.steps, progress=progress)
        result.meta["target"] = target
        extra: list[dict] = [{"target": target}]
        timing = None
        if target == "pic":
            timing = firmware.timing()
            extra.append({"pic_timing": timing_summary(timing, firmware.tick_tcy,
                                                       firmware.tick_tcy * firmware.ticks_per_control)})
        summary = build_summary(result, extra=extra)
        from sim.studies.dissipation import dissipation_table_rows
        from sim.plant.energy import energy_table_rows
        rows = energy_table_rows(summary)
        if args.dissipation:
            rows += dissipation_table_rows(summary)
        console.print(gait_table(summary, params, extra_rows=rows))
        if timing is not None:
            console.print(timing_table(timing, summary["pic_timing"]))
        try:
            written = write_run(out_dir, result, summary, params, plots=not args.no_plots)
            if timing is not None:
                p = out_dir / "pic_timing.json"
                p.write_text(json.dumps(timing, indent=1) + "\n")
                written.append(p)
            if args.summary_json is not None:
                args.summary_json.parent.mkdir(parents=True, exist_ok=True)
                args.summary_json.write_text(json.dumps(summary, indent=2) + "\n")
                written.append(args.summary_json)
        except OSError as err:
            raise UserError(f"cannot write the run to {out_dir}: {err}",
                            "give a writable --out directory") from None
        console.print(f"{result.sim_s:.1f} s simulated in {result.wall_s:.1f} s "
                      f"({result.speed_x_real_time:.1f}x real time; {result.speed_x_real_time_cpu:.1f}x "
                      f"by CPU time) on the {target} firmware; "
                      f"{summary['firmware']['state']}, fault {summary['firmware']['fault']}, "
                      f"{summary['firmware']['step_count']} steps counted")
        console.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written if p.parent == out_dir))
    finally:
        for obs in observers:       # the telemetry pty, if any
            if hasattr(obs, "close"):
                obs.close()
    return result, summary


# What each cycle count is held against: the fast tick (the ISR must end before the next
# one) and the control period (the tick and its period's interrupts must fit in 1 ms).
def percentile(hist: dict, q: float) -> int:
    """The smallest cycle count with at least a fraction q of the samples at or below it."""
    total = sum(hist.values())
    run = 0
    for cycles in sorted(hist, key=int):
        run += hist[cycles]
        if run >= q * total:
            return int(cycles)
    return 0


def timing_summary(timing: dict, tick_tcy: int, period_tcy: int) -> dict:
    """summary.json's pic_timing: per measure count, mean, median, 99th and 99.9th percentile,
    worst, budget and headroom, in cycles (the histograms go to pic_timing.json)."""
    budgets = {"isr": tick_tcy, "control_tick": period_tcy, "busy_per_period": period_tcy}
    return {name: {"count": t["count"], "mean_cycles": t["mean"],
                   "p50_cycles": percentile(t["histogram"], 0.5),
                   "p99_cycles": percentile(t["histogram"], 0.99),
                   "p999_cycles": percentile(t["histogram"], 0.999),
                   "worst_cycles": t["worst"], "budget_cycles": budgets[name],
                   "headroom_cycles": budgets[name] - t["worst"]}
            for name, t in timing.items()}


def timing_table(timing: dict, summary: dict) -> "Table":
    """Cycles of the PIC under the walk: distribution, worst and headroom against the budget."""
    from rich.table import Table

    t = Table(title="PIC16F877 cycles under the walk (gpsim, every interrupt and control tick; "
                    "histograms in pic_timing.json)")
    for col in ("measure", "count", "mean", "median", "99 %", "99.9 %", "worst", "budget", "headroom"):
        t.add_column(col, justify="right")
    for name, label in (("isr", "interrupt"), ("control_tick", "control tick"),
                        ("busy_per_period", "busy per 1 ms")):
        s = summary[name]
        t.add_row(label, str(s["count"]), str(s["mean_cycles"]), str(s["p50_cycles"]),
                  str(s["p99_cycles"]), str(s["p999_cycles"]), str(s["worst_cycles"]),
                  str(s["budget_cycles"]), str(s["headroom_cycles"]))
    return t


def report_both(runs: dict, out_dir: Path, console: Console) -> None:
    """The host and PIC walks side by side: valve events, gait figures, telemetry fields;
    writes compare.json."""
    from rich.table import Table
    from host.targets import compare

    (host, host_sum), (pic, pic_sum) = runs["host"], runs["pic"]
    cmp = compare(host, pic, host_sum, pic_sum)
    ev = cmp["valve_events"]
    t = Table(title="valve events, PIC against host (first 12; all in compare.json)")
    for col in ("host t (ms)", "PIC t (ms)", "valves host", "valves PIC", "PIC - host (ms)"):
        t.add_column(col, justify="right")
    for p in ev["pairs"][:12]:
        h, q = p["host_t_s"], p["pic_t_s"]
        t.add_row(f"{h * 1e3:.0f}" if h is not None else "-", f"{q * 1e3:.0f}" if q is not None else "-",
                  f"{p['host_valves']:#04x}" if h is not None else "-",
                  f"{p['pic_valves']:#04x}" if q is not None else "-",
                  f"{(q - h) * 1e3:+.0f}" if h is not None and q is not None else "-")
    console.print(t)
    console.print(f"valve events: host {ev['host']}, PIC {ev['pic']}, paired {ev['paired']}, "
                  f"unpaired or different {ev['unpaired_or_different']}, largest |PIC - host| "
                  f"{ev['largest_abs_difference_ms']} ms")
    g = Table(title="gait, host against PIC")
    for col in ("figure", "host", "PIC", "PIC / host - 1"):
        g.add_column(col, justify="right")
    for key, row in cmp["gait"].items():
        fmt = (lambda v: "-" if v is None else f"{v:.4g}")
        rel = row["relative_difference"]
        g.add_row(f"{key} ({row['unit']})" if row["unit"] else key, fmt(row["host"]), fmt(row["pic"]),
                  "-" if rel is None else f"{rel:+.2%}")
    console.print(g)
    tel = cmp["telemetry"]
    f = Table(title=f"telemetry: {tel['host']['frames']} host frames, {tel['pic']['frames']} PIC "
                    f"frames ({tel['pic']['crc_failures']} CRC failures, {tel['pic']['frames_lost']} "
                    f"lost), {tel['frames_paired_by_tick']} paired by tick_ms")
    for col in ("field", "frames differing", "largest difference"):
        f.add_column(col, justify="right")
    for name, row in tel["fields"].items():
        f.add_row(name, str(row["frames_differing"]), str(row["largest_difference"]))
    console.print(f)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "compare.json").write_text(json.dumps(cmp, indent=2) + "\n")
    console.print(f"wrote {out_dir}/compare.json, {out_dir}/host/, {out_dir}/pic/")




def parse_floor(spec: str) -> "Floor":
    """The floor of a --floor SPEC (see the option's help)."""
    from sim.plant.floor import Floor

    kind, _, rest = spec.partition(":")
    fix = "use level, step:X_M:RISE_M, slope:ANGLE_RAD[:START_X_M] or random:SEED[:AMPLITUDE_M]"
    try:
        values = [float(v) for v in rest.split(":")] if rest else []
        if kind == "level" and not values:
            return Floor.level()
        if kind == "step" and len(values) == 2:
            return Floor.steps([values[0]], [values[1]])
        if kind == "slope" and len(values) in (1, 2):
            return Floor.slope(*values)
        if kind == "random" and len(values) in (1, 2) and values[0].is_integer():
            return Floor.random(int(values[0]), *values[1:])
    except ValueError as err:
        raise UserError(f"--floor {spec}: {err}", fix) from None
    raise UserError(f"--floor {spec} is not a floor", fix)


def make_observers(args: argparse.Namespace, params: object, console: Console) -> list:
    """The run's observers (sim/loop/cosim.py `Observer`): each gets the loop's events and may add
    a section to summary.json. Gas accounting and the telemetry pty plug in here."""
    from sim.plant.energy import GasObserver
    if args.canister_g is not None and not (math.isfinite(args.canister_g) and args.canister_g >= 0):
        raise UserError(f"--canister-g {args.canister_g} is not a mass of CO2",
                        "give the grams left in the canister, 0 or more")
    observers: list = [GasObserver(None if args.canister_g is None else args.canister_g * 1e-3)]
    if getattr(args, "dissipation", False):
        from sim.studies.dissipation import DissipationObserver
        observers.append(DissipationObserver())
    if getattr(args, "serve_pty", False):
        from host.link import PtySink
        sink = PtySink(realtime=not args.fast)
        # plain print: scripts read the path from this line
        print(f"telemetry pty: {sink.path}", flush=True)
        console.print(f"waiting up to {args.reader_timeout:g} s for a reader, e.g. "
                      f"`maxloop log --port {sink.path} --out DIR`; bytes paced "
                      + ("as fast as it reads" if args.fast else "in real time"))
        try:
            sink.wait_for_reader(args.reader_timeout)
        except BaseException:
            sink.close()
            raise
        observers.append(sink)
    return observers
