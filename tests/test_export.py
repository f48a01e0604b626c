"""The run in the robotics tools people use: an MCAP file that reads back with the mcap
reader, and decoded frames as JSON over UDP for PlotJuggler, from the simulation and from a
recorded serial line alike."""
from __future__ import annotations

import csv
import json
import socket
import time
from datetime import datetime
import threading

import numpy as np
import pytest

from maxloop.host.cli import main
from maxloop.host.telemetry import decode_all, encode, make_frame
from maxloop.sim.loop.trace import load_truth


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp") / "r"
    assert main(["sim", "--seconds", "6", "--no-plots", "--out", str(out)]) == 0
    return out


def _listener() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    return sock


class _Receiver:
    """Collects datagrams in a thread while the command runs (a socket buffer would overflow)."""

    def __init__(self) -> None:
        self.sock = _listener()
        self.port = self.sock.getsockname()[1]
        self.got: list[dict] = []
        self._stop = threading.Event()
        self.sock.settimeout(0.1)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while True:
            try:
                self.got.append(json.loads(self.sock.recv(65536)))
            except socket.timeout:
                if self._stop.is_set():
                    return

    def stop(self) -> list[dict]:
        self._stop.set()             # then drains until the socket is quiet
        self.thread.join(10)
        self.sock.close()
        return self.got


def test_the_mcap_file_reads_back_with_the_mcap_reader(run_dir, tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "run.mcap"
    assert main(["export", str(run_dir), "--mcap", "--out", str(out)]) == 0
    truth = load_truth(run_dir / "truth.npz")
    frames, _ = decode_all((run_dir / "telemetry.bin").read_bytes())
    with (run_dir / "steps.csv").open() as fh:
        steps = list(csv.DictReader(fh))
    by_topic: dict[str, list] = {}
    schemas: dict[str, tuple[str, str]] = {}
    with out.open("rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            schemas[channel.topic] = (schema.name, schema.encoding)
            if channel.message_encoding == "protobuf":        # Foxglove's own schemas
                by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
                continue
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            by_topic.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    # the log times are on the wall clock: the run's start plus the simulated time
    meta = json.loads((run_dir / "run.json").read_text())
    t0_ns = round(datetime.fromisoformat(meta["started_utc"]).timestamp() * 1e9)
    assert abs(t0_ns - time.time_ns()) < 24 * 3600 * 1e9          # made today, not in 1970
    # the 3D scene in Foxglove's schemas, at 30 Hz over the walk
    assert schemas["/scene"] == ("foxglove.SceneUpdate", "protobuf")
    assert schemas["/tf"] == ("foxglove.FrameTransforms", "protobuf")
    scene = by_topic["/scene"]
    span_s = (scene[-1][0] - scene[0][0]) / 1e9
    assert abs(len(scene) - 30 * span_s) <= 2 and b"robot" in scene[0][1] and b"world" in scene[0][1]
    assert scene[0][0] == t0_ns + round(truth["t_s"][0] * 1e9)
    # the truth at every physics step (1 kHz), each row equal to truth.npz
    rows = by_topic["/truth"]
    assert len(rows) == len(truth["t_s"])
    assert np.all(np.diff([t for t, _ in rows]) > 0)
    for k in (0, len(rows) // 2, len(rows) - 1):
        t_ns, row = rows[k]
        assert t_ns == t0_ns + round(truth["t_s"][k] * 1e9)
        assert row["hip_x_m"] == pytest.approx(truth["hip_x_m"][k], abs=0, rel=1e-12)
        assert set(row) == set(truth)
    # the telemetry at 50 Hz: every frame of telemetry.bin, in order
    tel = by_topic["/telemetry"]
    assert [r["seq"] for _, r in tel] == [f.seq for f in frames]
    assert np.allclose(np.diff([r["t_s"] for _, r in tel]), 0.02)
    # the decoded hip angle agrees with the plant's interleg angle to one encoder count
    k = len(tel) // 2
    i = int(np.searchsorted(truth["tick_ms"], tel[k][1]["tick_ms"]))
    assert tel[k][1]["hip_rad"] == pytest.approx(truth["interleg_rad"][i], abs=2 * np.pi / 2000)
    # valve events: one per valve bit that switched in the trace
    v = truth["valves"].astype(int)
    switchings = sum(bin(int(a ^ b)).count("1") for a, b in zip(v[:-1], v[1:]))
    assert len(by_topic["/events/valve"]) == switchings > 0
    heel = by_topic["/events/heel_strike"]
    assert [h["foot"] for _, h in heel] == [s["swing_foot"] for s in steps]
    assert len(by_topic["/run"]) == 1


def test_export_of_a_non_run_is_a_user_error(tmp_path, capsys):
    assert main(["export", str(tmp_path), "--mcap"]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_sim_sends_every_frame_as_json_over_udp(tmp_path):
    rx = _Receiver()
    out = tmp_path / "r"
    assert main(["sim", "--steps", "2", "--no-plots", "--out", str(out),
                 "--udp", f"127.0.0.1:{rx.port}"]) == 0
    got = rx.stop()
    frames, _ = decode_all((out / "telemetry.bin").read_bytes())
    assert [g["seq"] for g in got] == [f.seq for f in frames]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["udp"]["sent"] == len(frames) and summary["udp"]["dropped"] == 0
    truth = load_truth(out / "truth.npz")
    g = got[len(got) // 2]
    i = int(np.searchsorted(truth["tick_ms"], g["tick_ms"]))
    assert g["hip_rad"] == pytest.approx(truth["interleg_rad"][i], abs=2 * np.pi / 2000)


def test_log_sends_every_frame_it_records_over_udp(tmp_path):
    from maxloop.host.link import PtyServer

    rx = _Receiver()
    pty = PtyServer()
    # 31 frames for 30 recorded: the decoder holds a frame back until the next one confirms it
    # (docs/telemetry.md, "Plausibility")
    sent = [make_frame(seq=k, tick_ms=20 * k, encoder_counts=(k, -k, 2 * k, 7)) for k in range(31)]

    def feed() -> None:
        pty.wait_for_reader(20)
        for f in sent:
            pty.write_some(encode(f), block=True, timeout_s=5)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        assert main(["log", "--port", pty.path, "--out", str(tmp_path / "rec"), "--frames", "30",
                     "--quiet", "--udp", f"127.0.0.1:{rx.port}"]) == 0
    finally:
        feeder.join(10)
        pty.close()
    got = rx.stop()
    assert [g["seq"] for g in got] == list(range(30))
    assert [g["hip_count"] for g in got] == list(range(30))


@pytest.mark.parametrize("target", ["nohost", "127.0.0.1:", "127.0.0.1:99999", ":80"])
def test_a_bad_udp_address_is_a_user_error(target, tmp_path):
    assert main(["sim", "--steps", "1", "--no-plots", "--out", str(tmp_path / "r"), "--udp", target]) == 2
