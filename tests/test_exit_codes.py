"""Exit codes that separate the cases (docs/gate.md): 1 the walk failed its gate (fell,
stopped, a requirement), 2 the user's error, 3 the machine's, 130 interrupted; never a
traceback."""
from __future__ import annotations

import errno
import json
import os
import signal
from pathlib import Path

import pytest

from maxloop.host.cli import classify, main
from maxloop.host.gate import EXIT_MACHINE, EXIT_USER_ERROR, gate_summary

DEFAULT = Path(__file__).resolve().parents[1] / "sim" / "config" / "max.toml"


def stopping_params(tmp_path: Path) -> Path:
    """The default robot with its body's CoM 6 mm behind the hip (calibrated: 3 mm ahead):
    it takes two steps, then stands still on both feet without falling."""
    text = DEFAULT.read_text()
    assert "com_forward_m = 0.00296" in text
    p = tmp_path / "behind.toml"
    p.write_text(text.replace("com_forward_m = 0.00296", "com_forward_m = -0.006", 1))
    return p


def test_a_walker_that_stops_fails_the_gate_and_allow_stop_accepts_it(tmp_path, capsys):
    params = stopping_params(tmp_path)
    out = tmp_path / "stop"
    assert main(["sim", "--seconds", "20", "--no-plots", "--params", str(params), "--out", str(out)]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["fell"] and summary["stopped_time_s"] is not None
    failed = [c["check"] for c in summary["gate"]["checks"] if not c["passed"]]
    assert failed == ["kept walking"]
    assert "kept walking" in capsys.readouterr().err
    assert main(["sim", "--seconds", "20", "--no-plots", "--params", str(params), "--out",
                 str(tmp_path / "ok"), "--allow-stop"]) == 0


def test_too_few_steps_for_the_time_is_a_stop():
    walking = {"fell": False, "steps": 20, "duration_s": 20.0, "stopped_time_s": None}
    assert gate_summary(walking, []).passed
    slow = {**walking, "steps": 5}       # 5 steps in 20 s: 0.5 steps/s after 3 s would be 8
    gate = gate_summary(slow, [])
    assert not gate.passed and "fewer than the 8" in gate.failures[0].why
    assert gate_summary(slow, [], allow_stop=True).passed


@pytest.mark.parametrize("err, code, words", [
    (OSError(errno.ENOSPC, "No space left on device"), EXIT_MACHINE, "No space left"),
    (MemoryError(), EXIT_MACHINE, "out of memory"),
    (OSError(errno.EIO, "Input/output error"), EXIT_MACHINE, "Input/output"),
    (PermissionError(errno.EACCES, "Permission denied"), EXIT_USER_ERROR, "Permission denied"),
    (TimeoutError("no workers"), EXIT_MACHINE, "timed out"),
    (RuntimeError("a bug"), EXIT_MACHINE, "internal error"),
])
def test_every_exception_class_has_its_code(err, code, words):
    got, line = classify(err)
    assert got == code and words in line


def test_the_pool_s_and_dask_s_losses_are_the_machine_s():
    from concurrent.futures.process import BrokenProcessPool
    assert classify(BrokenProcessPool("gone"))[0] == EXIT_MACHINE
    distributed = pytest.importorskip("distributed")
    assert classify(distributed.comm.core.CommClosedError("lost"))[0] == EXIT_MACHINE
    killed = distributed.scheduler.KilledWorker.__new__(distributed.scheduler.KilledWorker)
    assert classify(killed)[0] == EXIT_MACHINE


@pytest.mark.parametrize("err", [OSError(errno.ENOSPC, "No space left on device"), RuntimeError("boom")])
def test_a_machine_failure_mid_walk_is_exit_3_one_line_no_traceback(err, monkeypatch, tmp_path, capsys):
    from maxloop.sim.loop.cosim import Cosim

    def failing(self, **kw):
        raise err
    monkeypatch.setattr(Cosim, "run", failing)
    out = tmp_path / "r"
    assert main(["sim", "--seconds", "6", "--no-plots", "--out", str(out)]) == 3
    lines = capsys.readouterr().err.strip().splitlines()
    last = lines[-1]
    assert "Traceback" not in "\n".join(lines) and "the machine failed" in last or "internal error" in last
    assert f"kept: {out}" in last
    if isinstance(err, RuntimeError):           # the traceback went to the file it names
        path = last.split("traceback in ")[1].split(";")[0]
        assert "RuntimeError: boom" in Path(path).read_text()
        os.unlink(path)


def test_a_pool_worker_killed_mid_sweep_is_exit_3(monkeypatch, tmp_path, capsys):
    """As the out-of-memory killer would: SIGKILL in a worker process of the pool."""
    from maxloop.sim.loop.cosim import Cosim
    parent = os.getpid()
    real = Cosim.run

    def killed_in_a_worker(self, **kw):
        if os.getpid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(self, **kw)
    monkeypatch.setattr(Cosim, "run", killed_in_a_worker)    # the forked workers inherit it
    code = main(["sweep", "--set", "firmware.latch_pulse_ms=50,60", "--seconds", "3", "--jobs", "2",
                 "--no-plots", "--out", str(tmp_path / "sw")])
    err = capsys.readouterr().err
    assert code == 3 and "worker process of the pool died" in err and "Traceback" not in err


def test_the_exit_codes_table_names_3():
    docs = Path(__file__).resolve().parents[1]
    for text in ((docs / "docs" / "gate.md").read_text(), (docs / "README.md").read_text()):
        assert "| 3 |" in text and "machine failed" in text and "--allow-stop" in text
