"""`maxloop sim` (= `make sim`): walk the default robot in closed loop and report.

Walks Max with the real firmware for about a minute of simulated time (or `--steps N`),
shows a progress bar, prints the gait figures beside the study's, and writes
`runs/<timestamp>/`: summary.json, run.json, steps.csv, truth/, telemetry.bin and PNG
plots (docs/sim.md).
"""
from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from maxloop.core.errors import UserError
from maxloop.host.fwrev import add_firmware_options
from maxloop.host.outdir import make_out_dir, new_run_dir
from maxloop.host.output import add_format_options, add_json_option, print_fitted, print_table
from maxloop.host.study_options import (DEFAULT_WALK_SECONDS, add_spread_options, add_walk_length_options,
                                        check_require_names, spread_off, walk_length)
from maxloop.host.walk_summary import walk_summary
from maxloop.sim.loop.faults import parse_fault
from maxloop.sim.plant.floor import FLOOR_HELP, Floor

if TYPE_CHECKING:
    from maxloop.sim.loop.cosim import Cosim

DEFAULT_SECONDS = DEFAULT_WALK_SECONDS      # host/study_options.py: the same on every command
DEFAULT_READER_TIMEOUT_S = 120.0
RUNS_DIR = Path("runs")
# --until-empty: a full canister lasts about 34 minutes of walking (docs/gas.md); the walk is
# bounded all the same, at four hours of simulated time
UNTIL_EMPTY_LIMIT_S = 4 * 3600.0
# --seconds inf --realtime: until Ctrl-C, bounded by the loop's step counter (2**31 steps of
# 1 ms are 24.8 days)
UNTIL_CTRL_C_S = 20 * 24 * 3600.0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sim", help="walk the simulated robot in closed loop and report",
                              description=__doc__)
    add_walk_length_options(p, inf=True)
    p.add_argument("--until-empty", action="store_true",
                   help="walk until the canister can no longer hold the walk (the walker falls or "
                        f"stops as the supply pressure sinks; at most {UNTIL_EMPTY_LIMIT_S / 3600:g} h "
                        "simulated): the canister life measured in closed loop (docs/gas.md)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the sensor noise and of the robot's spread (default 0)")
    add_spread_options(p)
    p.add_argument("--inject", action="append", default=[], metavar="SPEC",
                   help="inject a fault, KIND[:KEY=VALUE,...], e.g. switch-stuck-open:foot=outer,at=5 "
                        "(repeatable; kinds and keys: docs/faults.md)")
    p.add_argument("--target", choices=("host", "pic", "both"), default="host",
                   help="the firmware build that walks: the host library (default), the PIC image "
                        "in gpsim (needs make firmware pil), or both, compared (docs/pic.md)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default sim/config/max.toml)")
    p.add_argument("--launch", default="push", metavar="push|standing|end-state:PHI,PHIDOT,PSIDOT",
                   help="initial state: a push near the cycle, standing, or just before a heel "
                        "strike in the given end state (interleg angle rad, interleg rate and "
                        "body rate rad/s; docs/sim.md) (default push)")
    p.add_argument("--floor", default="level", metavar="SPEC", help=FLOOR_HELP)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run directory (default runs/<timestamp>)")
    p.add_argument("--summary-json", type=Path, default=None, metavar="PATH",
                   help="also write summary.json here (the same as --json PATH)")
    add_json_option(p, "summary.json (with its gate section)")
    add_format_options(p)
    add_gate_options(p)
    add_firmware_options(p)
    p.add_argument("--no-plots", action="store_true",
                   help="skip the PNG plots, walk.gif and report.html")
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
    p.add_argument("--reader-timeout", type=float, default=DEFAULT_READER_TIMEOUT_S, metavar="S",
                   help="with --serve-pty: how long to wait for a reader (default 120 s)")
    p.add_argument("--udp", default=None, metavar="HOST:PORT",
                   help="send every telemetry frame, decoded, with the plant's truth beside it, as "
                        "JSON to this UDP address (PlotJuggler's UDP server; docs/live.md)")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                   help="serve the walk over Foxglove's WebSocket protocol on 127.0.0.1:PORT "
                        "(default 8765; 0: any free port): telemetry, truth, events and the robot in "
                        "3D; with --realtime, watched as it walks (docs/live.md)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the walk to the wall clock: the telemetry on --serve-pty, --udp and "
                        "--foxglove comes at the robot's rate (docs/live.md)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="with --realtime: X times real time (default 1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Walk, report, write the run directory."""
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.plant.params import load_params

    from maxloop.host.output import result_console, status_console
    from maxloop.host.fwrev import choose_firmware

    console, status = result_console(args), status_console(args=args)
    check_walk_options(args)
    params = load_params(args.params)
    args.end_state = launch_end_state(args.launch)
    loop = load_loop_config(args.params).without_spread(spread_off(args))
    status.print(loop.spread.describe())
    if args.until_empty and (args.seconds is not None or args.steps is not None):
        raise UserError("--until-empty walks until the gas runs out: it takes no --seconds or --steps",
                        "drop --seconds/--steps, or drop --until-empty")
    if args.until_empty:
        max_s = UNTIL_EMPTY_LIMIT_S
    else:
        max_s, _ = walk_length(args, params.gait.step_frequency_hz, allow_inf=args.realtime)
        if math.isinf(max_s):
            max_s = UNTIL_CTRL_C_S
    requirements = parse_gate_options(args)
    check_require_names(requirements, summary_names(params, loop, args), "summary.json")
    floor = Floor.parse(args.floor)      # before make_observers: it may wait for a pty reader
    faults = tuple(parse_fault(spec) for spec in args.inject)
    choice = choose_firmware(args, log=status.print)
    out_dir = args.out or new_run_dir(RUNS_DIR)      # never one of another run
    if args.target == "both":
        if args.serve_pty:
            raise UserError("--serve-pty serves one firmware's telemetry", "give --target host or pic")
        if args.summary_json is not None:
            raise UserError("--summary-json takes one walk's summary",
                            "give --json PATH or --json - (both walks' summaries and their "
                            "comparison), or read DIR/host/summary.json and DIR/pic/summary.json")
        runs = {t: walk(args, t, params, loop, floor, max_s, out_dir / t, faults, requirements,
                        choice, console, status) for t in ("host", "pic")}
        cmp = report_both({t: (r[0], r[1]) for t, r in runs.items()}, out_dir, console, args)
        codes = [gate_exit(r[2], r[3], status) for r in runs.values()]
        from maxloop.host.output import emit_json
        # --json with --target both: {"host": summary, "pic": summary, "compare": compare.json}
        emit_json(args, {"host": runs["host"][1], "pic": runs["pic"][1], "compare": cmp})
        return max(codes)
    result, summary, gate, gate_error = walk(args, args.target, params, loop, floor, max_s, out_dir,
                                             faults, requirements, choice, console, status)
    code = gate_exit(gate, gate_error, status)
    from maxloop.host.output import emit_json
    emit_json(args, summary)
    return code


def launch_end_state(launch: str):
    """The EndState of `--launch end-state:...`, None for push and standing; a bad launch is
    one UserError."""
    from maxloop.sim.studies.endstate import END_STATE_FORM, parse_end_state_launch
    end = parse_end_state_launch(launch)
    if end is None and launch not in ("push", "standing"):
        raise UserError(f"--launch {launch}: no such launch", "give --launch push, standing or " + END_STATE_FORM)
    return end


def gate_exit(gate, gate_error, status: Console) -> int:
    """The run's exit code from its gate (docs/gate.md); an unknown --require name is raised
    once the run is written."""
    from maxloop.host.gate import EXIT_PASSED, describe
    from maxloop.host.output import verdict_console
    if gate_error is not None:
        raise gate_error
    verdict_console().print(describe(gate))
    return gate.exit_code if gate is not None else EXIT_PASSED


def walk(args: argparse.Namespace, target: str, params, loop, floor: "Floor", max_s: float,
         out_dir: Path, faults: tuple, requirements: list, choice, console: Console,
         status: Console) -> tuple:
    """One walk on one firmware target: its table, its run directory, its gate.
    Returns (RunResult, summary, gate, gate_error)."""
    from maxloop.firmware.pic import firmware_for
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.loop.report import calibrated_lines, gait_table, write_run
    from maxloop.sim.loop.trace import write_atomic

    # a missing image or shim is a UserError here
    firmware = firmware_for(target, str(choice.library) if target == "host" else None)
    make_out_dir(out_dir)                # the truth trace streams into it as the walk goes
    args.run_dir = out_dir               # what a machine failure keeps (host/cli.py)
    prov = start_files(args, out_dir, choice)
    udp = udp_observer(args)           # before the pty: a bad address fails at once
    observers = make_observers(args, params, status) + ([udp] if udp else [])
    if args.foxglove is not None:
        from maxloop.host.foxglove_live import FoxgloveLive
        live = FoxgloveLive(args.foxglove, params)
        observers.append(live)
        # plain print, as the pty's path: a script reads the address from this line
        print(f"foxglove: {live.url}", flush=True,
              file=sys.stderr if getattr(args, "json", None) == "-" else sys.stdout)
        status.print("in Foxglove: Open connection -> Foxglove WebSocket, that address; layout "
                     "docs/foxglove-layout.json" + ("" if args.realtime else
                                                    " (without --realtime the walk is over in a moment)"))
    if args.realtime:
        from maxloop.host.realtime import Pacer
        observers.insert(0, Pacer(args.speed))    # first: the others send once it has slept
    try:
        start_kw = {}
        if args.end_state is not None:
            from maxloop.sim.studies.endstate import end_state_cosim_kw
            start_kw = end_state_cosim_kw(params, args.end_state)
        cosim = Cosim(params, loop, seed=args.seed, launch=args.launch, floor=floor,
                      firmware=firmware, observers=observers, truth_dir=out_dir, faults=faults,
                      **start_kw)
        if args.end_state is not None:
            from maxloop.sim.studies.endstate import launch_in_progress
            launch_in_progress(cosim)           # the firmware's launch, its latch pulse masked
        write_run_json(out_dir, {**cosim.meta(), "target": target, "provenance": prov,
                                 "complete": False})
        if target == "pic":
            firmware.start_timing()          # cycles of every interrupt and control tick

        with Progress(TextColumn(f"[bold]walking ({target})[/bold]"), BarColumn(),
                      TextColumn("{task.fields[t]:6.1f} s simulated, {task.fields[steps]} steps"),
                      TimeElapsedColumn(), console=status, transient=False) as bar:
            total = float(args.steps) if args.steps is not None else (
                None if max_s == UNTIL_CTRL_C_S else max_s)          # --seconds inf: no end to show
            task = bar.add_task("walk", total=total, t=0.0, steps=0)

            ctrl_c = CtrlC()

            def progress(t_s: float, steps: int) -> None:
                ctrl_c.check()
                done = steps if args.steps is not None else t_s
                bar.update(task, completed=done if total is None else min(done, total), t=t_s, steps=steps)

            started_utc = datetime.now(timezone.utc).isoformat()      # the MCAP's clock
            try:
                with ctrl_c:
                    result = cosim.run(max_time_s=max_s, max_steps=args.steps, progress=progress)
            except KeyboardInterrupt:
                keep_interrupted(cosim, out_dir, status)
                raise
        result.meta["target"] = target
        result.meta["provenance"] = prov
        result.meta["started_utc"] = started_utc      # wall clock at simulated time 0 (docs/export.md)
        timing = firmware.timing() if target == "pic" else None
        summary = walk_summary(result, params, target, firmware, timing)
        if args.until_empty:
            summary["until_empty"] = until_empty_section(summary)
        from maxloop.sim.studies.dissipation import dissipation_table_rows
        from maxloop.sim.plant.energy import energy_table_rows
        from maxloop.sim.plant.resistance import candidate_rows
        rows = energy_table_rows(summary) + candidate_rows(summary)
        if args.dissipation:
            rows += dissipation_table_rows(summary)
        print_table(console, gait_table(summary, params, extra_rows=rows), args)
        if calibrated := calibrated_lines(params):
            console.print(f"calibrated, not the study's figures ({params.source}, [calibrated]):\n"
                          + "\n".join(calibrated), highlight=False, markup=False)
        if timing is not None:
            print_fitted(console, args, *timing_table(timing, summary["pic_timing"]))
        if faults:
            print_fitted(console, args, *fault_table(summary["faults"], summary), key_width=20)
        if args.until_empty:
            u = summary["until_empty"]
            def minutes(value) -> str:
                return f"{value:.1f} min" if value is not None else "-"
            console.print(f"until empty: walked {minutes(u['walked_min'])} ({u['ended']}); the steady "
                          f"gait's gas bill predicts {minutes(u['predicted_full_canister_life_min'])} "
                          "for a full canister")
        gate, gate_error = gate_run(summary, requirements, args.allow_fall,
                                    args.allow_stop or args.until_empty)
        try:
            written = write_run(out_dir, result, summary, params, plots=not args.no_plots)
            written += write_run_extras(args, out_dir, result, summary, params, choice, status)
            if timing is not None:
                p = out_dir / "pic_timing.json"
                write_atomic(p, json.dumps(timing, indent=1) + "\n")
                written.append(p)
            if args.summary_json is not None:
                args.summary_json.parent.mkdir(parents=True, exist_ok=True)
                write_atomic(args.summary_json, json.dumps(summary, indent=2) + "\n")
                written.append(args.summary_json)
        except OSError as err:
            from maxloop.core.errors import os_error
            raise os_error(err, f"cannot write the run to {out_dir}", "give a writable --out directory",
                           kept=f"{out_dir}/ (run.json, telemetry.bin and truth/ as the walk "
                                f"streamed them; `maxloop replay {out_dir}` reads it)") from None
        status.print(f"{result.sim_s:.1f} s simulated in {result.wall_s:.1f} s "
                     f"({result.speed_x_real_time:.1f}x real time; {result.speed_x_real_time_cpu:.1f}x "
                     f"by CPU time) on the {target} firmware; "
                     f"{summary['firmware']['state']}, fault {summary['firmware']['fault']}, "
                     f"{summary['firmware']['step_count']} steps counted")
        status.print(f"wrote {out_dir}/: " + ", ".join(p.name for p in written if p.parent == out_dir))
    finally:
        for obs in observers:       # the telemetry pty, if any
            if hasattr(obs, "close"):
                obs.close()
    return result, summary, gate, gate_error


def udp_observer(args: argparse.Namespace):
    """The --udp sender (host/udp.py), an observer of the walk, or None."""
    if getattr(args, "udp", None) is None:
        return None
    from maxloop.host.udp import UdpJsonSender
    return UdpJsonSender(args.udp)


def add_gate_options(p: argparse.ArgumentParser) -> None:
    """--allow-fall and --require NAME OP NUMBER (host/gate.py, docs/gate.md)."""
    p.add_argument("--allow-fall", action="store_true",
                   help="a fall does not fail the run (exit 0 unless a --require fails)")
    p.add_argument("--allow-stop", action="store_true",
                   help="a walker that stops (no heel strike for the stall timeout, or fewer than "
                        "0.5 steps/s after the first 3 s) does not fail the run (docs/gate.md)")
    p.add_argument("--require", action="append", default=[], metavar="EXPR",
                   help="NAME OP NUMBER on a summary.json key, e.g. 'speed_m_s>=0.38' (OP: >= <= > < "
                        "== !=); repeatable; exit 1 when one fails")


def parse_gate_options(args: argparse.Namespace) -> list:
    from maxloop.host.gate import parse_requirements
    return parse_requirements(getattr(args, "require", []))


DRY_WALK_S = 0.3      # the walk whose summary names the keys a --require may name (~0.2 s)


def summary_names(params, loop, args: argparse.Namespace) -> list[str]:
    """The keys of summary.json a --require may name, known before the walk: those of the
    summary of a short walk with the same sections (the gas account, the dissipation's),
    and by name the sections only the real walk writes (until_empty, pic_timing)."""
    if not getattr(args, "require", None):
        return []
    from maxloop.host.gate import known_names
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.loop.report import build_summary
    from maxloop.sim.plant.energy import GasObserver

    observers: list = [GasObserver()]
    if getattr(args, "dissipation", False):
        from maxloop.sim.studies.dissipation import DissipationObserver
        observers.append(DissipationObserver())
    summary = build_summary(Cosim(params, loop, observers=observers).run(max_time_s=DRY_WALK_S))
    names = known_names(summary)
    if getattr(args, "until_empty", False):
        names += [f"until_empty.{k}" for k in ("walked_min", "supply_end_mpa",
                                               "predicted_full_canister_life_min")]
    if getattr(args, "target", "host") != "host":
        names += [f"pic_timing.{m}.{k}" for m in ("isr", "control_tick", "busy_per_period", "response")
                  for k in ("count", "mean_cycles", "p50_cycles", "p99_cycles", "p999_cycles",
                            "worst_cycles", "budget_cycles", "bound_cycles", "headroom_cycles")]
        names.append("pic_timing.overruns")
    return names


def gate_run(summary: dict, requirements: list, allow_fall: bool, allow_stop: bool = False) -> tuple:
    """(gate, None), or (None, the UserError of an unknown name) to raise once the run is
    written; the gate is added to the summary as its `gate` section."""
    from maxloop.host.gate import gate_summary
    from maxloop.host.gate import Gate
    try:
        gate = gate_summary(summary, requirements, allow_fall, allow_stop=allow_stop)
    except UserError as err:
        return None, err
    if "pic_timing" in summary:        # a PIC walk: an overrun fails it
        gate = Gate(gate.checks + (overrun_check(summary),))
    summary["gate"] = gate.as_dict()
    return gate, None


def start_files(args: argparse.Namespace, out_dir: Path, choice) -> dict:
    """Before the walk: params.toml beside the run; returns the provenance (docs/provenance.md)
    that run.json carries from the start."""
    from maxloop.core.config import DEFAULT_PARAMS_PATH
    from maxloop.host.provenance import copy_params, firmware_section, provenance

    params_path = Path(args.params or DEFAULT_PARAMS_PATH)
    prov = provenance(getattr(args, "argv", None),
                      firmware=firmware_section(choice.library, choice.origin),
                      params_path=params_path)
    copy_params(params_path, out_dir)
    return prov


def write_run_json(out_dir: Path, meta: dict) -> None:
    """run.json at the start of the walk (seed, settings, provenance; `complete: false`):
    a run killed at any moment still says how it was made. write_run completes it."""
    from maxloop.host.output import to_json
    from maxloop.sim.loop.trace import write_atomic
    write_atomic(out_dir / "run.json", to_json(meta))


def write_run_extras(args: argparse.Namespace, out_dir: Path, result, summary: dict, params,
                     choice, status: Console) -> list[Path]:
    """Beside write_run's files: params.toml (written at the start), and (unless --no-plots)
    walk.gif and report.html (docs/provenance.md, docs/report.md)."""
    from maxloop.host.provenance import PARAMS_COPY
    written = [out_dir / PARAMS_COPY]
    if not args.no_plots:
        from maxloop.host.animate import write_walk_gif
        from maxloop.host.report_html import write_report
        written.append(write_walk_gif(out_dir / "walk.gif", out_dir / "truth", params))
        written.append(write_report(out_dir, params))
    return written


def check_walk_options(args: argparse.Namespace) -> None:
    """Refuse option values no walk can have, before anything runs."""
    walk_length(args, 1.0, allow_inf=True)       # a bad --steps/--seconds fails first
    if args.seconds is not None and math.isinf(args.seconds) and args.until_empty:
        raise UserError("--until-empty walks until the gas runs out", "drop --seconds inf")
    if args.seed < 0:
        raise UserError(f"--seed {args.seed} is negative", "give a seed of 0 or more")
    if args.speed != 1.0 and not args.realtime:
        raise UserError("--speed goes with --realtime", "add --realtime, or drop --speed")
    if args.realtime:
        from maxloop.host.realtime import check_speed
        check_speed(args.speed)
    if args.seconds is not None and math.isinf(args.seconds) and args.steps is None and not args.realtime:
        raise UserError("--seconds inf walks until Ctrl-C: only paced to the wall clock",
                        "add --realtime, or give a finite --seconds")
    if not args.serve_pty and (args.fast or args.reader_timeout != DEFAULT_READER_TIMEOUT_S):
        raise UserError("--fast and --reader-timeout go with --serve-pty", "add --serve-pty, or drop them")
    if not (math.isfinite(args.reader_timeout) and 0 < args.reader_timeout <= 24 * 3600):
        raise UserError(f"--reader-timeout {args.reader_timeout} is not a time to wait",
                        "give seconds above 0, at most a day")


class CtrlC:
    """Ctrl-C during the walk, taken at the loop's next progress call (every 0.1 s simulated).

    A KeyboardInterrupt raised where Python's handler happens to run would often land inside
    one of pymunk's collision callbacks, whose cffi wrapper prints it and carries on: the walk
    would ignore Ctrl-C. The handler only notes the press; `check()` raises it in the loop."""

    def __init__(self) -> None:
        self.pressed = False
        self._old: object = None

    def __enter__(self) -> "CtrlC":
        self._old = signal.signal(signal.SIGINT, self._note)
        return self

    def __exit__(self, *exc: object) -> None:
        signal.signal(signal.SIGINT, self._old)

    def _note(self, signum: int, frame: object) -> None:
        self.pressed = True

    def check(self) -> None:
        if self.pressed:
            self.pressed = False
            raise KeyboardInterrupt


def keep_interrupted(cosim: "Cosim", out_dir: Path, console: Console) -> None:
    """Ctrl-C mid-walk: keep what was recorded (the trace up to now, the telemetry bytes)."""
    cosim.truth.flush()                 # the last rows and UART bytes, streamed
    console.print(f"interrupted at {cosim.robot.t_s:.1f} s simulated: kept {out_dir}/telemetry.bin, "
                  f"run.json and the truth trace in {out_dir}/truth/ (`maxloop replay {out_dir}` "
                  "reads it)")


def fault_table(report: list[dict], summary: dict) -> tuple[str, list, list, int, str]:
    """What was injected, whether and how fast the firmware noticed, how the walk ended: a row
    per figure, a column per fault ((title, headers, rows, keys, caption) for host/output.py
    print_fitted; many faults split into parts that fit; rows: host/fault_rows.py)."""
    from maxloop.host.fault_rows import fault_rows, how_it_ended
    rows = [([label] + values, None) for label, values in fault_rows(report)]
    headers = [("", "left")] + [(r["fault"].replace(",", ", "), "left") for r in report]
    return "injected faults", headers, rows, 1, how_it_ended(summary)


def until_empty_section(summary: dict) -> dict:
    """How the walk to an empty canister ended, beside the canister life the gait predicts."""
    end_s = summary.get("fall_time_s") or summary.get("stopped_time_s") or summary.get("duration_s")
    return {"walked_min": round(end_s / 60.0, 3) if end_s is not None else None,
            "ended": ("fell: " + str(summary.get("fall_kind"))) if summary.get("fell")
            else ("stopped" if summary.get("stopped_time_s") is not None else "time limit"),
            "supply_end_mpa": summary.get("energy", {}).get("supply_end_mpa"),
            "predicted_full_canister_life_min": summary.get("canister_life_min")}


def make_observers(args: argparse.Namespace, params: object, console: Console) -> list:
    """The run's observers (sim/loop/cosim.py `Observer`): each gets the loop's events and may add
    a section to summary.json. Gas accounting and the telemetry pty plug in here."""
    from maxloop.sim.plant.energy import GasObserver
    if args.canister_g is not None and not (math.isfinite(args.canister_g) and args.canister_g >= 0):
        raise UserError(f"--canister-g {args.canister_g} is not a mass of CO2",
                        "give the grams left in the canister, 0 or more")
    observers: list = [GasObserver(None if args.canister_g is None else args.canister_g * 1e-3)]
    if getattr(args, "dissipation", False):
        from maxloop.sim.studies.dissipation import DissipationObserver
        observers.append(DissipationObserver())
    if getattr(args, "serve_pty", False):
        from maxloop.host.link import PtySink
        sink = PtySink(realtime=not args.fast)
        # plain print: scripts read the path from this line (on stderr when --json - has stdout)
        print(f"telemetry pty: {sink.path}", flush=True,
              file=sys.stderr if getattr(args, "json", None) == "-" else sys.stdout)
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


def timing_table(timing: dict, summary: dict) -> tuple[str, list, list]:
    """Cycles of the PIC under the walk: distribution, worst, the build's bound, headroom
    against the budget (the control tick's: its response-time margin); (title, headers, rows)
    for host/output.py print_fitted."""
    title = ("PIC16F877 cycles under the walk (gpsim, every interrupt and control tick; "
             f"histograms in pic_timing.json); {summary['overruns']} overruns")
    headers = [(col, "left" if col == "measure" else "right")
               for col in ("measure", "count", "mean", "median", "99 %", "99.9 %", "worst", "bound",
                           "budget", "headroom")]
    rows = []
    for name, label in (("isr", "interrupt"), ("control_tick", "control tick (GO to PORTC)"),
                        ("busy_per_period", "busy per 1 ms"),
                        ("response", "control tick response")):
        if name not in summary:
            continue
        s = summary[name]
        bound = s.get("bound_cycles")
        rows.append(([label, str(s["count"]), str(s["mean_cycles"]), str(s["p50_cycles"]),
                      str(s["p99_cycles"]), str(s["p999_cycles"]), str(s["worst_cycles"]),
                      "-" if bound is None else str(bound),
                      str(s["budget_cycles"]), str(s["headroom_cycles"])], None))
    return title, headers, rows


def overrun_check(summary: dict):
    """The gate's line for a PIC walk: no control tick overran its millisecond."""
    from maxloop.host.gate import Check

    n = summary["pic_timing"]["overruns"]
    return Check("no control tick overran", n, n == 0,
                 f"control tick overran its millisecond {n} times" if n else "")


def report_both(runs: dict, out_dir: Path, console: Console,
                args: argparse.Namespace | None = None) -> dict:
    """The host and PIC walks side by side: valve events, gait figures, telemetry fields
    (split to fit the console by host/output.py print_fitted, as --format asks); writes
    compare.json."""
    from maxloop.host.targets import compare
    from maxloop.sim.loop.trace import write_atomic

    (host, host_sum), (pic, pic_sum) = runs["host"], runs["pic"]
    cmp = compare(host, pic, host_sum, pic_sum)
    ev = cmp["valve_events"]
    rows = []
    for p in ev["pairs"][:12]:
        h, q = p["host_t_s"], p["pic_t_s"]
        rows.append(([f"{h * 1e3:.0f}" if h is not None else "-",
                      f"{q * 1e3:.0f}" if q is not None else "-",
                      f"{p['host_valves']:#04x}" if h is not None else "-",
                      f"{p['pic_valves']:#04x}" if q is not None else "-",
                      f"{(q - h) * 1e3:+.0f}" if h is not None and q is not None else "-"], None))
    print_fitted(console, args, "valve events, PIC against host (first 12; all in compare.json)",
                 [(col, "right") for col in ("host t (ms)", "PIC t (ms)", "valves host",
                                             "valves PIC", "PIC - host (ms)")], rows)
    console.print(f"valve events: host {ev['host']}, PIC {ev['pic']}, paired {ev['paired']}, "
                  f"unpaired or different {ev['unpaired_or_different']}, largest |PIC - host| "
                  f"{ev['largest_abs_difference_ms']} ms")
    fmt = (lambda v: "-" if v is None else f"{v:.4g}")
    rows = []
    for key, row in cmp["gait"].items():
        rel = row["relative_difference"]
        rows.append(([f"{key} ({row['unit']})" if row["unit"] else key, fmt(row["host"]),
                      fmt(row["pic"]), "-" if rel is None else f"{rel:+.2%}"], None))
    print_fitted(console, args, "gait, host against PIC",
                 [("figure", "left")] + [(col, "right") for col in ("host", "PIC", "PIC / host - 1")],
                 rows)
    tel = cmp["telemetry"]
    print_fitted(console, args,
                 f"telemetry: {tel['host']['frames']} host frames, {tel['pic']['frames']} PIC "
                 f"frames ({tel['pic']['crc_failures']} CRC failures, {tel['pic']['frames_lost']} "
                 f"lost), {tel['frames_paired_by_tick']} paired by tick_ms",
                 [("field", "left"), ("frames differing", "right"), ("largest difference", "right")],
                 [([name, str(row["frames_differing"]), str(row["largest_difference"])], None)
                  for name, row in tel["fields"].items()])
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "compare.json", json.dumps(cmp, indent=2) + "\n")
    console.print(f"wrote {out_dir}/compare.json, {out_dir}/host/, {out_dir}/pic/")
    return cmp
