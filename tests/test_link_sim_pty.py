"""`maxloop sim --serve-pty` and `maxloop log` together across a real pseudo-terminal, then
`maxloop replay` of both directories: one set of host tools for simulation and robot."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from maxloop.host.telemetry import decode_all

pytest.importorskip("maxloop.sim.loop.cosim")
REPO = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "maxloop.host.cli"]


def _serve(run_dir: Path, *extra: str, seconds: float = 4.0) -> tuple[subprocess.Popen, str]:
    sim = subprocess.Popen([*CLI, "sim", "--serve-pty", "--seconds", str(seconds), "--no-plots",
                            "--reader-timeout", "60", "--out", str(run_dir), *extra],
                           cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    assert sim.stdout is not None
    while time.monotonic() < deadline:
        line = sim.stdout.readline()
        if line.startswith("telemetry pty: "):
            return sim, line.split(": ", 1)[1].strip()
        assert line, f"sim ended before serving: {sim.stderr.read() if sim.stderr else ''}"
    raise AssertionError("no pty path printed")


def _serve_and_log(run_dir: Path, log_dir: Path, *extra: str, seconds: float = 4.0) -> bytes:
    """Serve a walk on a pty, record it with `maxloop log` until the hang-up; both must exit 0.
    Returns the bytes the firmware sent (the run's telemetry.bin)."""
    sim, path = _serve(run_dir, *extra, seconds=seconds)
    log = subprocess.run([*CLI, "log", "--port", path, "--out", str(log_dir), "--quiet"],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    _, sim_err = sim.communicate(timeout=120)
    assert sim.returncode == 0, sim_err
    assert log.returncode == 0, log.stderr
    return (run_dir / "telemetry.bin").read_bytes()


def test_sim_pty_to_log_to_replay(tmp_path):
    run_dir, log_dir = tmp_path / "run", tmp_path / "log"
    sent = _serve_and_log(run_dir, log_dir, "--fast")

    # the logger got every byte the firmware sent, and saw the simulation end as a hang-up
    assert (log_dir / "telemetry.bin").read_bytes() == sent
    meta = json.loads((log_dir / "log.json").read_text())
    assert meta["end_reason"] == "device disconnected"
    assert meta["stats"]["frames_lost"] == 0 and meta["stats"]["crc_failures"] == 0
    frames, _ = decode_all(sent)
    assert meta["stats"]["frames"] == len(frames) >= 195          # 4 s at 50 Hz
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["telemetry_pty"]["bytes_dropped"] == 0

    # replay of the simulation run compares with the plant's truth
    rep = subprocess.run([*CLI, "replay", str(run_dir)], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert rep.returncode == 0, rep.stderr
    r = json.loads((run_dir / "replay.json").read_text())
    c = r["truth_comparison"]
    assert c["frames_missing"] == 0 and c["frames_compared"] == len(frames)
    assert c["angle_error_max_counts"] <= 0.5 + 1e-6
    assert c["rate_error_max_rad_s"] <= c["rate_tolerance_rad_s"]
    # replay of the recording (no truth there) tells the same story from the frames alone
    rep = subprocess.run([*CLI, "replay", str(log_dir)], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert rep.returncode == 0, rep.stderr
    rl = json.loads((log_dir / "replay.json").read_text())
    assert rl["heel_strikes"] == r["heel_strikes"] and rl["heel_strikes"]["total"] >= 2
    assert rl["frames_lost_by_time"] == 0 and "truth_comparison" not in rl


def test_real_time_serving_loses_nothing_with_a_reader(tmp_path):
    # the default pacing: 1.5 s of walking takes 1.5 s, and the reader still gets every byte
    run_dir, log_dir = tmp_path / "run", tmp_path / "log"
    sent = _serve_and_log(run_dir, log_dir, seconds=1.5)
    assert len(sent) >= 70 * 37
    assert (log_dir / "telemetry.bin").read_bytes() == sent
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["telemetry_pty"]["realtime"] is True
    assert summary["telemetry_pty"]["bytes_dropped"] == 0


def test_sim_without_reader_times_out_with_one_message(tmp_path):
    sim = subprocess.run([*CLI, "sim", "--serve-pty", "--seconds", "1", "--no-plots",
                          "--reader-timeout", "0.3", "--out", str(tmp_path / "run")],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    assert sim.returncode == 2
    assert "nobody opened the pseudo-terminal" in sim.stderr and "Traceback" not in sim.stderr
