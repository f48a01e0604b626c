"""The truth trace streams to disk as the walk goes, in chunks, and memory does not grow with
the walk; a cut walk leaves a readable trace; `--until-empty` walks until the gas runs out."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
from maxloop.host.cli import main
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.trace import CHUNK_ROWS, TRUTH_DIR_NAME, DiskColumns, load_truth, save_truth
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.params import load_params

PARAMS, LOOP = load_params(), load_loop_config()
SECONDS = 12.5          # more than one chunk of CHUNK_ROWS, and a partial one


def _walk(truth_dir: Path | None) -> tuple[Cosim, object]:
    cosim = Cosim(PARAMS, LOOP, seed=2, observers=[GasObserver(None)], truth_dir=truth_dir)
    return cosim, cosim.run(max_time_s=SECONDS)


def test_a_streamed_trace_equals_the_one_kept_in_memory(tmp_path):
    assert SECONDS / PARAMS.physics.step_s > CHUNK_ROWS
    _, in_memory = _walk(None)
    cosim, on_disk = _walk(tmp_path)
    assert isinstance(on_disk.truth, DiskColumns)
    assert set(on_disk.truth) == set(in_memory.truth)
    for name, column in in_memory.truth.items():
        assert np.array_equal(np.asarray(on_disk.truth[name]), column), name
        assert np.asarray(on_disk.truth[name]).dtype == column.dtype, name
    # the gait analysed from the disk columns is the one analysed in memory
    assert on_disk.gait == in_memory.gait
    # and a truth/ written from either holds the same bytes as the one streamed
    save_truth(tmp_path / "a", in_memory.truth)
    save_truth(tmp_path / "b", on_disk.truth)
    for path in (tmp_path / TRUTH_DIR_NAME).iterdir():
        assert (tmp_path / "a" / path.name).read_bytes() == path.read_bytes(), path.name
        assert (tmp_path / "b" / path.name).read_bytes() == path.read_bytes(), path.name


def test_memory_holds_at_most_a_chunk_of_raw_rows(tmp_path):
    """While the walk goes, the raw rows held (the trace's and the gas observer's) never pass a
    chunk, and a streamed trace keeps no columns in memory."""
    gas = GasObserver(None)
    cosim = Cosim(PARAMS, LOOP, seed=2, observers=[gas], truth_dir=tmp_path)
    held = []
    cosim.run(max_time_s=SECONDS, progress=lambda t, steps: held.append(
        (cosim.truth.pending_rows, gas.pending_rows)))
    assert len(held) > SECONDS * 5
    assert max(h for h, _ in held) <= CHUNK_ROWS and max(g for _, g in held) <= CHUNK_ROWS
    assert cosim.truth._memory == {}, "a streamed trace keeps no columns in memory"


def test_disk_columns_slice_like_arrays(tmp_path):
    _, on_disk = _walk(tmp_path)
    t = on_disk.truth["t_s"]
    whole = np.asarray(t)
    assert len(t) == len(whole)
    assert t[0] == whole[0] and t[-1] == whole[-1]
    assert np.array_equal(t[100:250], whole[100:250])
    assert np.array_equal(t[::1000], whole[::1000])
    with pytest.raises(IndexError):
        t[len(whole)]


def test_a_cut_walk_leaves_a_trace_readable_to_its_last_chunk(tmp_path):
    """Ctrl-C in the middle of `maxloop sim`: exit 130, telemetry.bin and the trace so far
    kept (the chunks streamed, and the rows since the last one flushed at the interrupt), and
    load_truth reads it: every column the same length, one row per physics step."""
    out = tmp_path / "run"
    # a background job may inherit SIGINT ignored: give the walk the default (Ctrl-C) back
    proc = subprocess.Popen([sys.executable, "-m", "maxloop.host.cli", "sim", "--seconds", "1200",
                             "--no-plots", "--out", str(out)], cwd=REPO_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    parts = out / TRUTH_DIR_NAME
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (parts / "t_s.npy").exists():
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    output = proc.communicate(timeout=60)[0].decode()
    assert proc.returncode == 130, output
    assert (out / "telemetry.bin").stat().st_size > 0
    truth = load_truth(out / "truth.npz")          # a caller's old path: read from truth/
    lengths = {len(c) for c in truth.values()}
    assert len(lengths) == 1
    rows = lengths.pop()
    assert rows >= CHUNK_ROWS
    assert truth["t_s"][-1] == pytest.approx(rows * PARAMS.physics.step_s)
    assert np.all(np.diff(truth["t_s"]) > 0)
    assert "interrupted" in output


def test_until_empty_walks_until_the_gas_runs_out(tmp_path):
    """40 g of CO2 last about 180 steps (200 mg a step, and the canister's last grams do not
    hold the regulated 0.6 MPa): the walk ends by itself, long before the time limit, with
    the supply pressure fallen."""
    out = tmp_path / "empty"
    assert main(["sim", "--until-empty", "--canister-g", "40", "--no-plots", "--allow-fall",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    u = summary["until_empty"]
    assert u["ended"] != "time limit"
    assert 100 < summary["steps"] < 260
    assert summary["energy"]["regulation_held"] is False
    assert u["supply_end_mpa"] < 0.6
    assert 1.0 < u["walked_min"] < 5.0


def test_until_empty_takes_no_time_limit(tmp_path):
    assert main(["sim", "--until-empty", "--seconds", "5", "--out", str(tmp_path / "x")]) == 2
