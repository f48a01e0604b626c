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
        for key, column in (("true_interleg_rad", "interleg_rad"), ("true_body_pitch_rad", "body_angle_rad"),
                            ("true_body_rate_rad_s", "body_rate_rad_s"), ("true_hip_x_m", "hip_x_m"),
                            ("true_inner_knee_rad", "inner_knee_rad"), ("true_outer_latched", "outer_latched")):
            assert doc[key] == pytest.approx(float(truth[column][i]), abs=1e-9), key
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
