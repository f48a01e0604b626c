"""Decoded telemetry frames as JSON datagrams, for PlotJuggler's UDP server (docs/export.md).

`maxloop log --port P --udp HOST:PORT` (the real robot or a pty) and `maxloop sim --serve-pty
--udp HOST:PORT` (the simulation) send every decoded frame as one UDP datagram holding the
JSON object of host/frame_json.py, so both are watched live the same way: in PlotJuggler,
Streaming -> "UDP Server", port PORT, message protocol JSON, timestamp field `t_s`. From the
simulation each datagram also carries the plant's truth as the frame left (the `true_*` keys
of host/live_truth.py), so the robot's estimate and the true angles plot side by side; with
`--realtime` the datagrams come at the robot's 50 Hz (docs/live.md).
Sending never blocks the walk or the recording: a datagram that cannot go out is counted
(`dropped`), not retried.
"""
from __future__ import annotations

import json
import socket
from typing import Iterable

from maxloop.core.errors import UserError
from maxloop.host.telemetry import Decoder, Frame
from maxloop.host.units import Units

FIX = "give --udp HOST:PORT, e.g. --udp 127.0.0.1:9870 (PlotJuggler's UDP server)"


def parse_target(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"--udp {text!r} is not HOST:PORT", FIX)
    try:
        info = socket.getaddrinfo(host, int(port), type=socket.SOCK_DGRAM)
    except socket.gaierror as err:
        raise UserError(f"--udp {text!r}: cannot resolve {host}: {err.strerror}", FIX) from None
    return info[0][4][0], int(port)


class UdpJsonSender:
    """Sends frames as JSON datagrams; also a Cosim observer (on_start, on_uart)."""

    def __init__(self, target: str, units: Units | None = None) -> None:
        self.target = parse_target(target)
        family = socket.AF_INET6 if ":" in self.target[0] else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.units = units
        self.decoder = Decoder()
        self.sent = 0
        self.dropped = 0
        self.cosim = None             # the simulation's plant, whose truth goes along

    def send_frames(self, frames: Iterable[Frame], truth: dict | None = None) -> None:
        from maxloop.host.frame_json import frame_json
        if self.units is None:
            from maxloop.host.units import load_units
            self.units = load_units(None)
        for frame in frames:
            doc = frame_json(frame, self.units)
            if truth:
                doc.update(truth)
            data = json.dumps(doc).encode()
            try:
                self.sock.sendto(data, self.target)
                self.sent += 1
            except OSError:            # no listener (ICMP refused), buffer full: keep going
                self.dropped += 1

    # ---- as an observer of the co-simulation (sim/loop/cosim.py) --------------------------
    def on_start(self, cosim) -> None:
        from maxloop.host.sim_truth import SimTruth
        from maxloop.host.units import load_units
        self.cosim = cosim
        if self.units is None:
            # the firmware counts from 0 at reset: zero the units at the start pose
            self.units = SimTruth(columns={}, meta=cosim.meta()).units(load_units(cosim.loop.source))

    def on_uart(self, data: bytes, t_s: float) -> None:
        frames = self.decoder.feed(data)
        if frames:
            from maxloop.host.live_truth import live_truth
            self.send_frames(frames, live_truth(self.cosim) if self.cosim is not None else None)

    def summary(self, result) -> dict:
        self.send_frames(self.decoder.finish())      # the frame the decoder held back
        return {"udp": {"target": f"{self.target[0]}:{self.target[1]}", "sent": self.sent,
                        "dropped": self.dropped}}

    def close(self) -> None:
        self.sock.close()
