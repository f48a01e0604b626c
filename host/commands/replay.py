"""`maxloop replay DIR`: summary and plots of a recording or a simulation run.

    maxloop replay runs/robot-1              # a `maxloop log` recording
    maxloop replay runs/20261213-021500      # a `maxloop sim` run: plant truth overlaid

Prints the summary (heel strikes from the foot-switch bits, step frequency, error counters,
frame loss), writes DIR/replay.json and DIR/telemetry.png (docs/logging.md).
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from rich.console import Console
from rich.table import Table

from maxloop.core.errors import UserError, os_error
from maxloop.host.output import add_json_option, emit_json, result_console, status_console
from maxloop.host.plots import plot_traces
from maxloop.host.replay import angles_and_rate, load_recording, read_meta, recording_section, summarize
from maxloop.host.sim_truth import load_truth
from maxloop.host.telemetry_gas import replay_section
from maxloop.host.units import load_units

SUMMARY_NAME = "replay.json"
PLOT_NAME = "telemetry.png"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay", help="summarise and plot a telemetry recording or simulation run",
        description="Decode DIR/telemetry.bin, print a summary, write replay.json and "
                    "telemetry.png; a simulation run's ground truth is overlaid.")
    p.add_argument("dir", type=Path, help="recording directory (maxloop log) or runs/<time>/")
    p.add_argument("--params", type=Path, default=None,
                   help="parameter file for units (default: the run's own, else "
                        "sim/config/max.toml)")
    p.add_argument("--window", type=float, default=10.0, metavar="S",
                   help="plot the last S seconds (default 10; 0 = all)")
    p.add_argument("--out", type=Path, default=None,
                   help="where to write replay.json and telemetry.png (default DIR)")
    p.add_argument("--animate", action="store_true",
                   help="for a simulation run: also write walk.gif, the animated figure from its truth trace")
    add_json_option(p, "replay.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    directory: Path = args.dir
    if not directory.is_dir():
        raise UserError(f"{directory} is not a directory",
                        "give a recording directory (maxloop log --out) or a runs/<time>/ "
                        "directory of maxloop sim")
    if not (math.isfinite(args.window) and args.window >= 0):
        raise UserError(f"--window {args.window:g} is not a duration",
                        "give --window 0 (all) or a positive number of seconds")
    traces, stats = load_recording(directory)
    meta = recording_section(directory, read_meta(directory), traces, stats)
    truth = load_truth(directory)
    params = args.params
    if params is None and truth is not None and Path(truth.meta.get("params_source", "")).is_file():
        params = Path(truth.meta["params_source"])     # the run's own parameter file
    units = load_units(params)
    if truth is not None:
        units = truth.units(units)
    summary = summarize(traces, stats, meta)
    angles, rate = angles_and_rate(traces, units)
    out = args.out or directory
    try:
        out.mkdir(parents=True, exist_ok=True)
        png = plot_traces(traces, angles, rate, out / PLOT_NAME,
                          truth=truth.for_plot() if truth is not None else None,
                          window_s=args.window or None,
                          title=f"{directory}" + (" (plant truth dashed)" if truth else ""))
    except OSError as err:
        raise os_error(err, f"cannot write the replay into {out}: {err.strerror}",
                        "give a writable --out directory") from None
    if truth is not None:
        summary["truth_comparison"] = truth.compare(traces, units)
        summary["partial"] = truth.partial
        if truth.partial:
            t_end = float(truth.columns["t_s"][-1])
            summary["partial_until_s"] = round(t_end, 3)
            status_console().print(
                f"[yellow]partial run: it stopped before it was complete (killed, a full disk or "
                f"Ctrl-C); replayed up to {t_end:.1f} s simulated, where its streamed trace ends[/yellow]")
    try:
        summary["co2_estimate"] = replay_section(traces, params, truth)   # docs/gas.md
    except UserError as err:
        # a recording too short for the gas estimate is still worth its summary
        summary["co2_estimate"] = {"error": str(err.cause)}
    try:
        (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + "\n")
    except OSError as err:
        raise os_error(err, f"cannot write {out / SUMMARY_NAME}: {err.strerror}",
                        "give a writable --out directory, on a disk with free space") from None
    _print(result_console(args), summary, directory, png, out / SUMMARY_NAME,
           status_console())
    if args.animate:
        from maxloop.sim.loop.trace import find_truth
        if find_truth(directory) is None:
            raise UserError(f"{directory} has no truth trace to animate",
                            "--animate needs a maxloop sim run directory (a recording has no plant truth)")
        from maxloop.host.animate import write_walk_gif
        from maxloop.sim.plant.params import load_params
        gif = write_walk_gif(out / "walk.gif", find_truth(directory), load_params(params))
        status_console().print(f"wrote {gif}")
    emit_json(args, summary)
    return 0


def _print(console: Console, s: dict, directory: Path, png: Path, js: Path,
           status: Console | None = None) -> None:
    t = Table(title=f"replay {directory}", show_header=False)
    t.add_column("what")
    t.add_column("value", justify="right")
    d = s["decoder"]
    t.add_row("frames", str(s["frames"]))
    t.add_row("duration", f"{s['duration_s']:.2f} s")
    t.add_row("firmware version", ", ".join(s["firmware_versions"]))
    hs = s["heel_strikes"]
    t.add_row("heel strikes (outer + inner)", f"{hs['total']} ({hs['outer']} + {hs['inner']})")
    sf = s["step_frequency_hz"]
    t.add_row("step frequency", f"{sf:.3f} steps/s" if sf is not None else "-")
    fs = s["firmware_step_count"]
    t.add_row("firmware step count", f"{fs['first']} -> {fs['last']}")
    t.add_row("frames lost (sequence / time)",
              f"{s['frames_lost_by_sequence']} / {s['frames_lost_by_time']} "
              f"({100 * s['frame_loss_fraction']:.3f} %)")
    t.add_row("CRC failures / bytes skipped", f"{d['crc_failures']} / {d['bytes_skipped']}")
    if d.get("rejected_frames"):
        t.add_row("frames rejected (CRC good, not plausible)", str(d["rejected_frames"]))
    t.add_row("encoder errors", " ".join(str(v) for v in s["encoder_errors"].values()))
    t.add_row("valve switch-ons", " ".join(f"{k}={v}" for k, v in s["valve_switch_ons"].items()))
    t.add_row("states seen", ", ".join(s["states_seen"]))
    t.add_row("faults seen", ", ".join(s["faults_seen"]) or "none")
    gas = s["co2_estimate"]
    if "error" in gas:
        t.add_row("CO2 spent (from valve events)", f"- ({gas['error']})")
    else:
        per_step = gas["co2_per_step_mg"]
        t.add_row("CO2 spent (from valve events)",
                  f"{gas['co2_mg']:.0f} mg" + (f", {per_step:.0f} mg/step" if per_step else "")
                  + (f" (plant {gas['plant_co2_mg']:.0f} mg)" if "plant_co2_mg" in gas else ""))
    flags = [k for k, v in s["flags_seen"].items() if v]
    t.add_row("flags seen", ", ".join(flags) or "none")
    rec = s.get("recording") or {}
    if rec.get("stale"):
        t.add_row("log.json", "stale (" + ", ".join(rec["stale"]) + "): rebuilt from the data")
    if "truth_comparison" in s:
        c = s["truth_comparison"]
        t.add_row("max angle error vs truth",
                  f"{c['angle_error_max_counts']:.4f} counts ({c['angle_error_max_rad']:.2e} rad)")
        t.add_row("max body-rate error vs truth", f"{c['rate_error_max_rad_s']:.4f} rad/s")
    console.print(t)
    (status or console).print(f"wrote {js} and {png}")
