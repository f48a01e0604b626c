"""A real Dask scheduler and workers (`dask scheduler`, `dask worker`): a worker started from
another checkout, whose firmware differs in one default, is refused before it walks (exit 3,
naming the worker and what differs); a worker killed mid-run changes nothing (its walks run
again on another: the pool's result); a scheduler with no worker, or one that loses them all,
ends with a message (exit 3), not a wait for ever; tls:// without certificates is one clear
error (tests/test_cluster_tls.py runs one with real certificates)."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
from maxloop.host.cli import main

pytest.importorskip("distributed")
DASK = Path(sys.executable).with_name("dask")
BASIN = ["basin", "--grid", "6", "--coarse", "3", "--strides", "2", "--interleg", "0.4", "0.7",
         "--body-rate", "0.3", "2.0", "--no-plots"]
CLI = [sys.executable, "-m", "maxloop.host.cli"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """A scheduler on a free port and the workers started for it; every process it started is
    stopped at the end, by its own id."""

    def __init__(self, tmp: Path, tls: dict[str, list[str]] | None = None) -> None:
        """`tls`: the scheduler's, the workers' and the client's TLS options (--tls-ca-file,
        --tls-cert, --tls-key), keyed by who; None: plain tcp://."""
        self.port = _free_port()
        self.address = f"{'tls' if tls else 'tcp'}://127.0.0.1:{self.port}"
        self.tmp = tmp
        self.tls = tls
        self.procs: list[subprocess.Popen] = []
        self.scheduler = self._start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port",
                                      str(self.port), "--no-dashboard"]
                                     + (["--protocol", "tls"] + tls["scheduler"] if tls else []), "scheduler")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1).close()
                return
            except OSError:
                time.sleep(0.2)
        raise RuntimeError("the dask scheduler did not start")

    def _start(self, argv: list[str], name: str, env: dict | None = None) -> subprocess.Popen:
        log = open(self.tmp / f"{name}-{len(self.procs)}.log", "wb")
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=self.tmp)
        self.procs.append(proc)
        return proc

    def worker(self, env: dict | None = None, python: Path | None = None) -> subprocess.Popen:
        """One single-threaded worker process, `dask worker` of this venv or of `python`'s
        (no nanny: killing it kills the worker, as the out-of-memory killer would)."""
        command = [str(DASK), "worker"] if python is None else [str(python), "-m", "distributed.cli.dask_worker"]
        return self._start(command + [self.address, "--nworkers", "1", "--nthreads", "1",
                                      "--no-nanny", "--no-dashboard"]
                           + (self.tls["worker"] if self.tls else []), "worker", env)

    def wait_for_workers(self, n: int) -> None:
        import distributed
        security = None
        if self.tls:
            ca, cert, key = self.tls["client"][1::2]
            security = distributed.Security(tls_ca_file=ca, tls_client_cert=cert, tls_client_key=key,
                                            require_encryption=True)
        with distributed.Client(self.address, timeout="20s", security=security) as client:
            client.wait_for_workers(n, timeout=60)

    def close(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def other_checkout(tmp_path_factory):
    """A second checkout (a clone of this one's commit) with one firmware default changed,
    strike_hip_counts 80 -> 60 counts, installed editable into a venv of its own (its
    packages this venv's, its maxloop the clone's, built by meson-python as make venv does);
    returns (clone, that venv's python)."""
    base = tmp_path_factory.mktemp("other")
    root = base / "maxloop"
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(REPO_ROOT), str(root)], check=True)
    header = root / "firmware" / "src" / "params_list.h"
    text = header.read_text()
    old = "X(strike_hip_counts,     uint16_t, 80u,"
    assert old in text
    header.write_text(text.replace(old, "X(strike_hip_counts,     uint16_t, 60u,"))
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    ours = subprocess.run([sys.executable, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "maxloop-deps.pth").write_text(ours + "\n")   # numpy, pymunk, distributed, meson-python
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    f"-Cbuild-dir={base / 'build'}", "-e", str(root)],
                   env=env, check=True, capture_output=True)
    probe = subprocess.run([str(python), "-c", "import maxloop.firmware.firmware as f; print(f.LIBRARY_PATH)"],
                           env=env, capture_output=True, text=True, check=True)
    assert probe.stdout.strip().startswith(str(base)), probe.stdout
    return root, python, env


def test_a_worker_from_another_checkout_is_refused_before_it_walks(cluster, other_checkout,
                                                                   tmp_path, capsys):
    _, python, env = other_checkout
    cluster.worker(env, python)
    cluster.wait_for_workers(1)
    out = tmp_path / "basin"
    code = main(BASIN + ["--scheduler", cluster.address, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 3, err
    assert "worker tcp://127.0.0.1:" in err and "refused" in err and "firmware library" in err
    assert "Traceback" not in err
    walks = out / "walks.jsonl"
    assert not walks.exists() or len(walks.read_text().splitlines()) <= 1    # nothing walked


def _pool_basin(tmp_path: Path) -> Path:
    """The basin of the process pool: the result every cluster run must give byte for byte."""
    pool = tmp_path / "pool"
    assert main(BASIN + ["--jobs", "2", "--out", str(pool)]) == 0
    return pool


def _assert_same_basin(out: Path, pool: Path) -> None:
    for name in ("basin.csv", "basin.json"):
        assert (out / name).read_bytes() == (pool / name).read_bytes(), name


def test_a_worker_of_this_checkout_is_accepted_and_one_killed_mid_run_changes_nothing(cluster, tmp_path):
    pool = _pool_basin(tmp_path)
    workers = [cluster.worker(), cluster.worker()]
    cluster.wait_for_workers(2)
    out = tmp_path / "dask"
    proc = subprocess.Popen(CLI + BASIN + ["--scheduler", cluster.address, "--out", str(out)],
                            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    walks = out / "walks.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (walks.exists() and len(walks.read_text().splitlines()) > 4):
        time.sleep(0.05)
    workers[0].send_signal(signal.SIGKILL)          # mid-run: its walk under way is lost
    output = proc.communicate(timeout=300)[0].decode()
    assert proc.returncode == 0, output
    _assert_same_basin(out, pool)


def test_a_scheduler_with_no_worker_times_out_with_a_message(cluster, tmp_path, capsys):
    t0 = time.monotonic()
    code = main(BASIN + ["--scheduler", cluster.address, "--worker-timeout", "3",
                         "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert code == 3 and "has no worker" in err and "--worker-timeout" in err, err
    assert time.monotonic() - t0 < 60


def _basin_killed_after_two_walks(cluster, out: Path, worker_timeout_s: int, victim) -> tuple[int, str, Path]:
    """A basin on the cluster whose `victim` (a worker or the scheduler) is SIGKILLed once
    more than two walks are on disk: the command's exit code, whole output and walks file."""
    proc = subprocess.Popen(CLI + BASIN + ["--scheduler", cluster.address, "--worker-timeout",
                                           str(worker_timeout_s), "--out", str(out)],
                            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    walks = out / "walks.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (walks.exists() and len(walks.read_text().splitlines()) > 2):
        time.sleep(0.05)
    victim.send_signal(signal.SIGKILL)
    output = proc.communicate(timeout=180)[0].decode()
    return proc.returncode, output, walks


def test_a_scheduler_that_loses_all_its_workers_ends_with_a_message(cluster, tmp_path):
    worker = cluster.worker()
    cluster.wait_for_workers(1)
    code, output, walks = _basin_killed_after_two_walks(cluster, tmp_path / "lost", 4, worker)
    assert code == 3, output
    assert "lost all its workers" in output and "Traceback" not in output
    assert len(walks.read_text().splitlines()) > 2          # the walks finished are kept


def test_tls_without_certificates_is_one_clear_error(tmp_path, capsys):
    code = main(BASIN + ["--scheduler", "tls://127.0.0.1:1", "--out", str(tmp_path / "t")])
    err = capsys.readouterr().err
    assert code == 2 and "no TLS certificates" in err and "--tls-ca-file" in err, err
    code = main(BASIN + ["--scheduler", "tls://127.0.0.1:1", "--tls-ca-file", str(tmp_path / "no.pem"),
                         "--out", str(tmp_path / "t")])
    err = capsys.readouterr().err
    assert code == 2 and "--tls-cert, --tls-key missing" in err, err
    # pointmass basin takes the same options (host/study_options.py add_scheduler_options)
    code = main(["pointmass", "basin", "--cells", "2", "--scheduler", "tls://127.0.0.1:1"])
    err = capsys.readouterr().err
    assert code == 2 and "no TLS certificates" in err, err
    code = main(["pointmass", "basin", "--cells", "2", "--scheduler", "local", "--worker-timeout", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--worker-timeout 0" in err, err


def test_the_dashboard_link_is_given_only_when_it_answers():
    from maxloop.sim.studies.executor import Executor, _answers
    with Executor(1, "local") as ex:
        assert ex.dashboard_link is None or _answers(ex.dashboard_link)
    assert not _answers(f"http://127.0.0.1:{_free_port()}/status")


def test_a_scheduler_lost_mid_run_or_absent_is_exit_3_with_the_walks_kept(cluster, tmp_path):
    cluster.worker()
    cluster.wait_for_workers(1)
    code, output, walks = _basin_killed_after_two_walks(cluster, tmp_path / "dead", 5, cluster.scheduler)
    assert code == 3, output
    assert "the machine failed the run" in output and "Traceback" not in output
    assert len(walks.read_text().splitlines()) > 2
    # and one that is not there at all
    absent = subprocess.run(CLI + BASIN + ["--scheduler", cluster.address, "--out", str(tmp_path / "x")],
                            cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert absent.returncode == 3 and "cannot reach the Dask scheduler" in absent.stderr, absent.stderr
