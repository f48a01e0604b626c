"""A crash loses at most the last half second: a walk killed at any moment (SIGKILL, a full
disk) leaves a run directory `maxloop replay` reads up to where it stopped, saying it is
partial (docs/sim.md, "A crash loses at most the last half second")."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
from maxloop.sim.loop.trace import DiskColumns, load_truth
from maxloop.sim.plant.params import load_params

CLI = [sys.executable, "-m", "maxloop.host.cli"]
STEP_S = load_params().physics.step_s       # the default file's: a truth row a step


def _replay(run_dir: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(CLI + ["replay", str(run_dir), "--out", str(out), "--json", "-"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)


def _streamed_rows(run_dir: Path) -> int:
    try:
        return DiskColumns(run_dir / "truth").rows
    except Exception:       # noqa: BLE001 -- no columns.json yet: nothing streamed
        return 0


def _kill_when(proc: subprocess.Popen, run_dir: Path, moment: tuple[str, float]) -> None:
    """Wait for the moment, then SIGKILL: ("walked", S) once S s of the walk are streamed (a
    kill while it walks, whatever the machine's speed), ("after run.json", S) S s of wall
    time after run.json appears (walking, plotting or done), ("at once", 0) straight away."""
    kind, value = moment
    deadline = time.monotonic() + 120
    if kind == "walked":
        while (_streamed_rows(run_dir) * STEP_S < value and proc.poll() is None
               and time.monotonic() < deadline):
            time.sleep(0.01)
    elif kind == "after run.json":
        while not (run_dir / "run.json").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(value)
    proc.send_signal(signal.SIGKILL)


def test_a_walk_killed_at_random_moments_replays_up_to_where_it_stopped(tmp_path):
    """Walks of 300 s (a second or two here, its plots and animation some more) killed at
    random moments: the first before it can stream anything, four while they walk (at a random
    simulated time, so on any machine), two a random wall time after run.json appears."""
    rng = random.Random(24)
    moments = ([("at once", 0.0)] + [("walked", rng.uniform(5.0, 200.0)) for _ in range(4)]
               + [("after run.json", rng.uniform(0.0, 4.0)) for _ in range(2)])
    seen = {"partial": 0, "complete": 0, "nothing yet": 0}
    for n, moment in enumerate(moments):
        run_dir = tmp_path / f"run{n}"
        proc = subprocess.Popen(CLI + ["sim", "--seconds", "300", "--out", str(run_dir)],
                                cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _kill_when(proc, run_dir, moment)
        proc.wait(timeout=30)
        rows = _streamed_rows(run_dir)
        replay = _replay(run_dir, tmp_path / f"replay{n}")
        assert "Traceback" not in replay.stderr, replay.stderr
        if rows == 0:
            # killed before the first chunk: nothing to replay is one clear message
            assert replay.returncode == 2 and "fix:" in replay.stderr, (moment, replay.stderr)
            seen["nothing yet"] += 1
            continue
        assert replay.returncode == 0, (moment, replay.stderr)
        summary = json.loads(replay.stdout)
        meta = json.loads((run_dir / "run.json").read_text())     # never half a file
        truth = load_truth(run_dir)
        assert len(truth["t_s"]) == rows
        assert np.all(np.diff(truth["t_s"]) > 0)
        assert summary["partial"] is (meta["complete"] is not True)
        if summary["partial"]:
            assert summary["partial_until_s"] == pytest.approx(truth["t_s"][-1], abs=1e-3)
            assert "partial run" in replay.stderr
            # the telemetry reaches as far as the truth, less what was still on the wire
            assert summary["duration_s"] >= truth["t_s"][-1] - 1.0
            assert meta["seed"] == 0 and "provenance" in meta
            seen["partial"] += 1
        else:
            seen["complete"] += 1
        # no temporary file is ever left where a reader would take it for the real one
        assert not [p for p in run_dir.iterdir() if p.name.endswith(".tmp")]
    assert seen["partial"] >= 4 and seen["nothing yet"] >= 1, seen


@pytest.fixture
def full_disk(tmp_path):
    """A 6 MB file system: the walk's first 10 s chunk of truth (3.1 MB) fits, the second not."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    where = tmp_path / "small"
    where.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=6m", "tmpfs", str(where)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=True)


def test_a_full_disk_is_exit_3_and_the_run_replays_up_to_it(full_disk, tmp_path):
    run_dir = full_disk / "run"
    proc = subprocess.run(CLI + ["sim", "--seconds", "60", "--no-plots", "--out", str(run_dir)],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 3, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "No space left on device" in last and "kept:" in last and "Traceback" not in proc.stderr
    replay = _replay(run_dir, tmp_path / "replayed")
    assert replay.returncode == 0, replay.stderr
    summary = json.loads(replay.stdout)
    assert summary["partial"] is True and summary["partial_until_s"] >= 9.9
    assert json.loads((run_dir / "run.json").read_text())["complete"] is False
