"""Watching a walk live: --realtime paces it to the wall clock, --udp carries the plant's
truth beside the telemetry (docs/live.md)."""
from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest

from maxloop.host.cli import main
from maxloop.sim.loop.trace import load_truth


class Listener:
    """A UDP server like PlotJuggler's: stamps each datagram with its arrival (wall clock)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.got: list[tuple[float, dict]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65536)
            except socket.timeout:
                continue
            self.got.append((time.monotonic(), json.loads(data)))

    def stop(self) -> list[tuple[float, dict]]:
        time.sleep(0.2)
        self._stop.set()
        self._thread.join()
        self.sock.close()
        return self.got


def test_a_realtime_walk_takes_its_time_and_sends_the_truth_at_the_robots_rate(tmp_path):
    rx = Listener()
    out = tmp_path / "rt"
    t0 = time.monotonic()
    assert main(["sim", "--seconds", "3", "--realtime", "--no-plots", "--quiet", "--out", str(out),
                 "--udp", f"127.0.0.1:{rx.port}"]) == 0
    wall = time.monotonic() - t0
    got = rx.stop()
    assert wall >= 3.0                       # paced: never faster than the robot
    arrivals = np.array([a for a, _ in got])
    # 50 Hz telemetry, one datagram a frame, spread over the walk's 3 s (not sent in a burst)
    assert len(got) >= 0.9 * 50 * 3
    assert arrivals[-1] - arrivals[0] >= 2.9
    assert np.percentile(np.diff(arrivals), 90) < 0.05       # no gap of more than a few frames
    summary = json.loads((out / "summary.json").read_text())
    assert summary["realtime"]["speed"] == 1.0
    # every datagram carries the plant's truth, and it is the truth: the trace at that instant
    truth = load_truth(out / "truth.npz")
    for _, doc in got[10::25]:
        i = int(np.argmin(np.abs(truth["t_s"] - doc["true_t_s"])))
        assert abs(truth["t_s"][i] - doc["true_t_s"]) < 1e-6
        true = {k.removeprefix("true_"): v for k, v in doc.items() if k.startswith("true_")}
        assert len(true) == 19
        for column, value in true.items():      # truth.npz's names, units and signs
            assert value == pytest.approx(float(truth[column][i]), abs=1e-9), column
        # beside the robot's own estimate: the hip encoder's angle, same frame
        assert "hip_rad" in doc and "t_s" in doc


def test_speed_scales_the_pace(tmp_path):
    t0 = time.monotonic()
    assert main(["sim", "--seconds", "4", "--realtime", "--speed", "4", "--no-plots", "--quiet",
                 "--out", str(tmp_path / "x4")]) == 0
    assert time.monotonic() - t0 >= 1.0       # 4 s at four times real time


@pytest.mark.parametrize("argv, message", [
    (["--speed", "2"], "--speed goes with --realtime"),
    (["--seconds", "inf"], "until Ctrl-C"),
    (["--realtime", "--speed", "0"], "--speed 0"),
    (["--realtime", "--speed", "nan"], "--speed nan"),
])
def test_bad_pacing_is_one_clear_error(argv, message, tmp_path, capsys):
    assert main(["sim", "--no-plots", "--out", str(tmp_path / "o"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_an_endless_walk_runs_until_interrupted_with_memory_flat(tmp_path):
    """--seconds inf --realtime: the Pacer's sleep is where Ctrl-C lands; interrupted, the run
    keeps its telemetry and truth. Memory: the loop holds no more rows at 60 s than at 10 s."""
    import os
    import signal

    import resource

    from maxloop.host.realtime import Pacer
    marks: dict[float, int] = {}
    real = Pacer.on_uart

    def on_uart(self, data, t_s):       # watch the walk go; Ctrl-C at 60 s simulated
        real(self, data, t_s)
        for mark in (10.0, 60.0):
            if t_s >= mark and mark not in marks:
                marks[mark] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        if t_s >= 60.0:
            os.kill(os.getpid(), signal.SIGINT)

    mp = pytest.MonkeyPatch()
    mp.setattr(Pacer, "on_uart", on_uart)
    try:
        code = main(["sim", "--seconds", "inf", "--realtime", "--speed", "200", "--no-plots", "--quiet",
                     "--out", str(tmp_path / "inf")])
    finally:
        mp.undo()
    assert code == 130
    assert (tmp_path / "inf" / "telemetry.bin").stat().st_size > 50 * 60 * 20
    # peak resident memory grew by less than 20 MB from 10 s to 60 s of walking
    assert marks[60.0] - marks[10.0] < 20_000, marks


# ---- Foxglove live -------------------------------------------------------------------------
# The protocol's two names: foxglove-sdk 0.30 accepts it under its new name only, and a client
# (as the Foxglove app does) offers both.
SUBPROTOCOLS = "foxglove.websocket.v1, foxglove.sdk.v1"


def ws_messages(port: int, subprotocol: str = SUBPROTOCOLS, want: int = 2,
                timeout_s: float = 10.0) -> tuple[str, list]:
    """A minimal WebSocket client (RFC 6455 over a plain socket): the handshake, then the
    server's first `want` messages (text as JSON, binary as bytes). Returns the protocol the
    server accepted and the messages."""
    import base64
    import os
    import struct

    sock = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                  f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                  f"Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n").encode())
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += sock.recv(4096)
    head, buf = buf.split(b"\r\n\r\n", 1)
    lines = head.decode().split("\r\n")
    assert " 101 " in lines[0], lines[0]
    accepted = next(v.strip() for k, _, v in (h.partition(":") for h in lines[1:])
                    if k.lower() == "sec-websocket-protocol")

    def need(n: int) -> bytes:
        nonlocal buf
        while len(buf) < n:
            chunk = sock.recv(65536)
            assert chunk, "the server closed the connection"
            buf += chunk
        out, buf = buf[:n], buf[n:]
        return out

    messages: list = []
    while len(messages) < want:
        b0, b1 = need(2)
        length = b1 & 0x7F
        if length == 126:
            length = struct.unpack(">H", need(2))[0]
        elif length == 127:
            length = struct.unpack(">Q", need(8))[0]
        payload = need(length)            # a server's frames are not masked
        opcode = b0 & 0x0F
        if opcode == 1:
            messages.append(json.loads(payload))
        elif opcode == 2:
            messages.append(payload)
    sock.close()
    return accepted, messages


def test_a_foxglove_client_is_advertised_the_channels_of_the_walk(tmp_path):
    """`sim --foxglove 0 --realtime`: a client speaking foxglove.websocket.v1 gets the server's
    info and the advertisement of every channel, the 3D scene in Foxglove's schema."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "maxloop.host.cli", "sim", "--seconds", "3",
                             "--realtime", "--foxglove", "0", "--no-plots", "--quiet",
                             "--out", str(tmp_path / "fx")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("foxglove: ws://127.0.0.1:"), line + proc.stderr.read()
        port = int(line.split("ws://127.0.0.1:")[1].split()[0])
        accepted, messages = ws_messages(port)
    finally:
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert accepted in ("foxglove.websocket.v1", "foxglove.sdk.v1")
    # the messages of foxglove.websocket.v1: serverInfo, then advertise with each channel's
    # id, topic, encoding, schemaName and schema
    info = next(m for m in messages if isinstance(m, dict) and m.get("op") == "serverInfo")
    assert info["name"] == "maxloop"
    channels = {c["topic"]: c for m in messages if isinstance(m, dict) and m.get("op") == "advertise"
                for c in m["channels"]}
    from maxloop.host.foxglove_live import TOPICS
    assert set(TOPICS) <= set(channels)
    assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
    assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert channels["/telemetry"]["encoding"] == "json"
    assert all({"id", "topic", "encoding", "schemaName", "schema"} <= set(c) for c in channels.values())
    summary = json.loads((tmp_path / "fx" / "summary.json").read_text())
    sent = summary["foxglove"]["messages"]
    # over 3 s: 50 Hz telemetry, the truth at 50 Hz or more, 30 Hz scene, some valve events and heel strikes
    assert sent["/telemetry"] >= 140 and sent["/truth"] >= 145 and 85 <= sent["/scene"] <= 95
    assert sent["/events/valve"] > 0 and sent["/events/heel_strike"] > 0


def test_the_saved_layout_opens_panels_on_topics_that_exist():
    """docs/foxglove-layout.json: a 3D panel on /scene following hip, plots and a valve
    timeline on fields the live server and the MCAP export both carry."""
    from pathlib import Path

    from maxloop.host.foxglove_live import TOPICS
    from maxloop.host.frame_json import frame_json  # noqa: F401  (the /telemetry keys' home)
    from maxloop.sim.loop.trace import TRUTH_COLUMNS

    layout = json.loads((Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json").read_text())
    panels = layout["configById"]
    three_d = panels["3D!robot"]
    assert three_d["followTf"] == "hip" and three_d["topics"]["/scene"]["visible"]
    telemetry_keys = {"hip_rad", "body_rate_rad_s", "state_name", "front", "back", "latch_outer",
                      "latch_inner", "outer", "inner"}
    for config in panels.values():
        for path in [p["value"] for p in config.get("paths", [])] + [config.get("topicPath", "/scene")]:
            topic, _, field = path.partition(".")
            assert topic in TOPICS, path
            if topic == "/truth":
                assert field in TRUTH_COLUMNS, path
            if topic == "/telemetry":
                assert field in telemetry_keys, path
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)
