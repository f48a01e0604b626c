"""`maxloop log`: record the telemetry stream of the robot or the simulation.

    maxloop log --port /dev/ttyUSB0 --out runs/robot-1
    maxloop log --port /dev/pts/7 --out runs/sim-pty --duration 30

Ctrl-C (or SIGTERM), an unplugged device and a full disk all end the recording with every
byte received so far on disk and the files valid (docs/logging.md).
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from types import FrameType

import serial
from rich.console import Console

from maxloop.host.output import add_json_option
from rich.table import Table

from maxloop.core.errors import UserError, os_error
from maxloop.host.link import DEFAULT_BAUD, open_port
from maxloop.host.recorder import META_NAME, RAW_NAME, Recorder, record
from maxloop.host.units import load_units


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "log", help="record telemetry from a serial port (robot or simulation pty)",
        description="Record the 50 Hz telemetry stream: raw bytes, decoded CSV and metadata "
                    "JSON in DIR. Stop with Ctrl-C.")
    p.add_argument("--port", required=True,
                   help="serial device (/dev/ttyUSB0), the pty printed by `maxloop sim "
                        "--serve-pty`, or a pyserial URL")
    p.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="line rate (default 57600)")
    p.add_argument("--out", required=True, type=Path, help="recording directory to create")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds of wall-clock time")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="stop after N good frames")
    p.add_argument("--params", type=Path, default=None,
                   help="parameter file for the units of the CSV (default sim/config/max.toml)")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    add_json_option(p, "the recording's metadata (log.json)")
    p.add_argument("--udp", default=None, metavar="HOST:PORT",
                   help="also send every decoded frame as JSON to this UDP address "
                        "(PlotJuggler's UDP server; docs/export.md)")
    p.set_defaults(func=run)


class _StopFlag:
    """SIGINT/SIGTERM set a flag; the read loop sees it within one read timeout."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, object] = {}

    def __enter__(self) -> "_StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)  # type: ignore[arg-type]

    def __call__(self) -> bool:
        return self.requested


def run(args: argparse.Namespace) -> int:
    console = Console(stderr=True)
    out: Path = args.out
    if (out / RAW_NAME).exists() or (out / META_NAME).exists():
        raise UserError(f"{out} already holds a recording",
                        "give a new directory to --out (recordings are never overwritten)")
    if args.baud <= 0:
        raise UserError(f"--baud {args.baud} is not a line rate", "give the robot's rate, e.g. --baud 57600")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration {args.duration} is not a duration", "give a positive --duration")
    if args.frames is not None and args.frames < 1:
        raise UserError(f"--frames {args.frames} is not a number of frames", "give --frames 1 or more")
    units = load_units(args.params)
    udp = None
    if args.udp is not None:
        from maxloop.host.udp import UdpJsonSender
        udp = UdpJsonSender(args.udp, units)
    port = open_port(args.port, args.baud)
    try:
        try:
            recorder = Recorder(out, args.port, args.baud, units)
        except OSError as err:
            raise os_error(err, f"cannot write the recording into {out}: {err}",
                            "choose a directory you can write, on a disk with free space")
        console.print(f"recording [bold]{args.port}[/] at {args.baud} baud into "
                      f"[bold]{out}[/] - Ctrl-C to stop")
        live = sys.stderr.isatty() and not args.quiet
        last = [0.0]

        def progress(rec: Recorder) -> None:
            if live and time.monotonic() - last[0] > 0.5:
                last[0] = time.monotonic()
                s = rec.decoder.stats
                console.print(f"  {rec.elapsed_s:7.1f} s  {s.frames} frames  "
                              f"{s.crc_failures} CRC failures  {s.frames_lost} lost",
                              end="\r", highlight=False)

        with _StopFlag() as stop:
            reason = record(port, recorder, stop=stop, max_s=args.duration,
                            max_frames=args.frames, on_progress=progress,
                            disconnect_errors=(serial.SerialException, OSError),
                            on_frames=udp.send_frames if udp else None)
    finally:
        port.close()
        if udp is not None:
            udp.close()
    meta = recorder.metadata(True)
    from maxloop.host.output import emit_json, result_console
    _print_summary(result_console(args), meta, out)
    emit_json(args, meta)
    if reason.startswith("disk full"):
        from maxloop.core.errors import MachineError
        raise MachineError(reason, f"{out}/ cut back to its last whole frame and row, log.json "
                                   "complete (`maxloop replay` reads it)")
    return 0


def _print_summary(console: Console, meta: dict, out: Path) -> None:
    s = meta["stats"]
    t = Table(title=f"recording {out}", show_header=False)
    t.add_column("what")
    t.add_column("value", justify="right")
    t.add_row("ended", str(meta["end_reason"]))
    t.add_row("duration", f"{meta['duration_s']:.1f} s")
    t.add_row("firmware version", str(meta["firmware_version"]))
    t.add_row("bytes received", str(s["bytes_in"]))
    t.add_row("frames", str(s["frames"]))
    t.add_row("CRC failures", str(s["crc_failures"]))
    t.add_row("bytes skipped", str(s["bytes_skipped"]))
    t.add_row("sequence gaps / frames lost", f"{s['sequence_gaps']} / {s['frames_lost']}")
    console.print(t)
    if s["frames"] == 0:
        hint = ("bytes arrived but not one good frame: check --baud (57600) and that the device "
                "sends maxloop telemetry" if s["bytes_in"] else
                "no byte arrived: check that the robot is powered and sending, or that the "
                "simulation serves this pty")
        console.print(f"[yellow]warning:[/] {hint}")
