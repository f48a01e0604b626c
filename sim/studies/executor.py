"""The one place the studies' walks run: a local process pool, or a Dask cluster.

Sweeps, the stability estimate, the basin section, the survival curves, the point-mass basin
and the muscle fit each run one picklable function over many independent items. They all go
through `Executor`:

    with Executor(jobs=None, scheduler=None, identity=Identity.of(params_path)) as ex:
        rows = list(ex.map(walk, items, progress))          # in order
        done = ex.stream(walk, keyed, store, progress)      # as they finish, each to disk

- `scheduler=None`: a `ProcessPoolExecutor` of `jobs` processes (default: one per core this
  process may use; `jobs=1` runs in this process). Workers ignore Ctrl-C; the parent gets the
  KeyboardInterrupt, cancels the walks not started, waits for those under way and re-raises.
- `scheduler="local"`: a Dask `LocalCluster` of `jobs` single-threaded worker processes bound
  to 127.0.0.1 only; `scheduler="tcp://HOST:PORT"` (or `tls://...`) a running scheduler.
  Plain TCP has no authentication or encryption: anyone who reaches the port can run code on
  the workers. `tls://` takes its CA, certificate and key from `ClusterOptions` (the studies'
  `--tls-ca-file/--tls-cert/--tls-key`) or else from Dask's own `distributed.comm.tls.*`
  configuration; with neither it is a UserError. Needs the `cluster` extra
  (`pip install .[cluster]`). `dashboard_link` is the Dask dashboard's address, set only
  when the dashboard answers.
- No worker within `worker_timeout_s` of connecting, or none left for that long while walks
  wait, is a MachineError (the machine failed the run), never a silent wait.
- Before a worker's first walk it proves what it will run (`Identity`, computed on the
  worker): the sha256 of the firmware library it will load, of the engine library, of the
  Python sources of its maxloop package, and of the parameter file. Every worker present is
  asked when the client connects, and every task asks again on its worker (cached per
  process), so a worker that joins later is caught too. A worker that differs refuses the run:
  a MachineError naming the worker and what differs.
- `stream` writes each result to a `ResultStore` (JSON lines, flushed and synced per walk) the
  moment it arrives and skips the keys the store already holds: a Ctrl-C or a crash loses
  no finished walk, and the same command run again resumes.
"""
from __future__ import annotations

import hashlib
import json
import os
import pickle
import signal
import socket
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence, TypeVar

from maxloop.core.errors import MachineError, UserError

A = TypeVar("A")
R = TypeVar("R")

SCHEDULER_FIX = ("give --scheduler local (a Dask cluster on this machine) or "
                 "--scheduler tcp://HOST:PORT (a running Dask scheduler); leave it out for the process pool")


TLS_FIX = ("give --tls-ca-file, --tls-cert and --tls-key, or set Dask's distributed.comm.tls.ca-file "
           "and distributed.comm.tls.client.cert/key (docs/basin.md, \"Where the walks run\")")
WATCH_S = 1.0       # how often a wait on a cluster looks for its workers


def _answers(url: str) -> bool:
    """Whether the dashboard's page answers (HTTP 2xx/3xx within 2 s)."""
    import urllib.error
    import urllib.request
    try:
        with urllib.request.urlopen(url, timeout=2.0) as response:
            return 200 <= response.status < 400
    except (urllib.error.URLError, OSError, ValueError):
        return False


def default_jobs() -> int:
    """All cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def check_scheduler(scheduler: str | None) -> None:
    """Refuse a --scheduler that is neither `local` nor a Dask address."""
    if scheduler is not None and scheduler != "local" and not (
            scheduler.startswith(("tcp://", "tls://")) and len(scheduler) > 6):
        raise UserError(f"--scheduler {scheduler!r} is not a scheduler", SCHEDULER_FIX)


def sha256_of(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class ClusterOptions:
    """How a Dask client reaches its workers: how long to wait for one, and TLS files (None:
    Dask's own configuration). Set once from the command line (`set_cluster_options`)."""

    worker_timeout_s: float = 60.0
    tls_ca_file: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None


DEFAULT_WORKER_TIMEOUT_S = ClusterOptions().worker_timeout_s
_options = ClusterOptions()


def set_cluster_options(options: ClusterOptions) -> None:
    """The command line's --worker-timeout and --tls-* for every Executor made after it."""
    global _options
    _options = options


def python_sources_sha256() -> str:
    """sha256 over the Python sources of the maxloop package this process imported (each
    file's path inside its folder and its bytes, in order)."""
    import importlib
    h = hashlib.sha256()
    for package in ("maxloop", "maxloop.core", "maxloop.firmware", "maxloop.sim", "maxloop.host"):
        root = Path(importlib.import_module(package).__file__).parent
        files = sorted(root.glob("*.py")) if package == "maxloop" else sorted(root.rglob("*.py"))
        for path in files:
            h.update(f"{package}:{path.relative_to(root).as_posix()}\0".encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _library_paths(library: str | None) -> dict[str, str | None]:
    """The files this process's walks load: the firmware library (`library`, or this
    checkout's build when None) and the engine library of the native loop."""
    from maxloop.firmware.firmware import LIBRARY_PATH
    from maxloop.sim.plant.engine import LIBRARY_PATH as ENGINE_PATH
    return {"firmware library": library or str(LIBRARY_PATH), "engine library": str(ENGINE_PATH)}


@dataclass(frozen=True)
class Identity:
    """What a worker runs, as the client runs it: sha256 per part (`digests`, names in the
    order of PARTS), with the paths the client read them at. `library` is None when the walks
    load their own checkout's firmware build (then each worker hashes its own), or the path
    every walk loads."""

    library: str | None
    params: str | None
    digests: tuple[tuple[str, str | None], ...]

    PARTS = ("firmware library", "engine library", "Python sources", "parameter file")

    @property
    def library_sha256(self) -> str | None:
        return dict(self.digests).get("firmware library")

    @property
    def params_sha256(self) -> str | None:
        return dict(self.digests).get("parameter file")

    @classmethod
    def of(cls, params: str | os.PathLike[str] | None,
           library: str | os.PathLike[str] | None = "default") -> "Identity":
        """The client's identity; `library="default"` is the walks' own build/host library."""
        from maxloop.firmware.firmware import LIBRARY_PATH
        lib = None if library in ("default", None) or Path(library).resolve() == LIBRARY_PATH.resolve() \
            else str(Path(library).resolve())
        par = str(Path(params).resolve()) if params is not None else None
        for what, path, fix in (("firmware library", lib or str(LIBRARY_PATH), "run: make lib"),
                                ("parameter file", par, "give --params an existing file")):
            if path is not None and not Path(path).is_file():
                raise UserError(f"{what} {path} does not exist", fix)
        ident = cls(lib, par, ())
        return cls(lib, par, tuple(ident.measure().items()))

    def measure(self) -> dict[str, str | None]:
        """What this process would run: the digests of PARTS, computed here (cached)."""
        paths = _library_paths(self.library)
        out = {what: _cached_sha(path) for what, path in paths.items()}
        out["Python sources"] = _sources_sha()
        out["parameter file"] = _cached_sha(self.params) if self.params is not None else None
        return out

    def mismatch(self, worker: str | None = None) -> tuple[str, str] | None:
        """(cause, fix) if this process would not run what the client runs, else None."""
        mine = self.measure()
        differs = [what for what, digest in self.digests if mine.get(what) != digest]
        if not differs:
            return None
        worker = worker or _worker_name()
        shown = "; ".join(f"its {what} {_short(mine.get(what))}, the client's "
                          f"{_short(dict(self.digests)[what])}" for what in differs)
        return (f"worker {worker} refused: it would not run what the client runs ({shown})",
                "start every worker from the client's checkout and build (make lib at the same "
                "commit), with the client's parameter file at the same path; or run the study "
                "without --scheduler")


def _short(digest: str | None) -> str:
    return f"sha256 {digest[:12]}" if digest else "missing"


def _worker_name() -> str:
    """This worker's Dask address, or host:pid outside Dask."""
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


_sha_cache: dict[tuple[str, int, int], str] = {}
_sources: list[str] = []


def _sources_sha() -> str:
    """python_sources_sha256 of this process, once: the modules it loaded do not change."""
    if not _sources:
        _sources.append(python_sources_sha256())
    return _sources[0]


def _cached_sha(path: str) -> str | None:
    """sha256 of a file, cached per (path, size, mtime) in this worker process."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _sha_cache:
        _sha_cache[key] = sha256_of(path)
    return _sha_cache[key]


def _prove(identity: Identity, dask_worker: Any = None) -> tuple[str, str] | None:
    """On a worker, at the client's connect (`Client.run`, which hands it `dask_worker`): its
    refusal, or None."""
    return identity.mismatch(dask_worker.address if dask_worker is not None else None)


def _checked_call(fn: Callable[[A], R], item: A, identity: Identity | None) -> tuple:
    """On the worker: ("ok", fn(item)), or ("refused", cause, fix) when it is not the
    client's firmware or parameter file (a tuple: a refusal must travel back pickled)."""
    if identity is not None:
        bad = identity.mismatch()
        if bad is not None:
            return ("refused",) + bad
    return ("ok", fn(item))


def _checked_batch(fn: Callable[[A], R], items: Sequence[A], identity: Identity | None) -> list:
    """On a worker: _checked_call for each item of a batch, in order."""
    return [_checked_call(fn, item, identity) for item in items]


def dask_batch_size(todo: int, jobs: int) -> int:
    """Walks per Dask task: on a LocalCluster the scheduler runs in the client's process and
    costs a few ms of CPU per task, taken from the workers on a machine with as many cores as
    workers; batches of up to BATCH_MAX cut that while leaving every worker at least 8 tasks,
    so a slow walk does not hold the study's end and Ctrl-C loses at most a batch per worker."""
    return max(1, min(BATCH_MAX, todo // (8 * jobs)))


BATCH_MAX = 4


def _unwrap(packed: tuple) -> Any:
    if packed[0] == "refused":
        raise MachineError(f"{packed[1]}; fix: {packed[2]}", "the walks finished before it")
    return packed[1]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# What a LocalCluster's workers do besides walking, cut to what a study of walks needs: the
# statistical profiler samples every thread's stack every 10 ms (the dashboard's profile page),
# the memory, event-loop and system monitors wake 10, 50 and 2 times a second, and work
# stealing moves tasks that all cost about the same. Each wake-up takes the GIL from the walk.
LOCAL_WORKER_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.scheduler.work-stealing": False,
}


class _InProcess:
    """jobs=1: the calls run here, one after the other, when their result is asked for."""

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


class Executor:
    """A process pool or a Dask cluster, used as a context manager (see the module's text)."""

    def __init__(self, jobs: int | None = None, scheduler: str | None = None,
                 identity: Identity | None = None, options: ClusterOptions | None = None) -> None:
        if jobs is not None and jobs < 1:
            raise UserError(f"--jobs {jobs}: needs at least one worker", "give --jobs 1 or more")
        self.jobs = jobs or default_jobs()
        self.scheduler = scheduler
        self.identity = identity
        self.options = options or _options
        self.dashboard_link: str | None = None
        self._pool: Any = None
        self._client: Any = None
        self._cluster: Any = None
        self._quiet: list[tuple[str, int]] = []
        check_scheduler(scheduler)

    @property
    def kind(self) -> str:
        if self.scheduler is None:
            return "in-process" if self.jobs == 1 else f"process pool ({self.jobs} workers)"
        return "Dask LocalCluster" if self.scheduler == "local" else f"Dask at {self.scheduler}"

    # ---- life -----------------------------------------------------------------------
    def __enter__(self) -> "Executor":
        if self.scheduler is None:
            self._pool = _InProcess() if self.jobs == 1 else ProcessPoolExecutor(
                max_workers=self.jobs, initializer=_ignore_sigint)
            return self
        try:
            import distributed
        except ImportError:
            raise UserError(f"--scheduler {self.scheduler} needs Dask distributed, which is not installed",
                            "pip install '.[cluster]' (make venv installs it)") from None
        try:
            if self.scheduler == "local":
                import importlib.util
                dash = "127.0.0.1:0" if importlib.util.find_spec("bokeh") else None
                import dask

                with dask.config.set(LOCAL_WORKER_CONFIG):    # the nannies hand it to the workers
                    self._cluster = distributed.LocalCluster(
                        n_workers=self.jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=dash, silence_logs=40)
                self._client = distributed.Client(self._cluster)
            else:
                # the client logs each lost connection with its traceback; the run's end says
                # what happened in one line instead (host/cli.py)
                import logging
                self._quiet = [(name, logging.getLogger(name).level)
                               for name in ("distributed", "distributed.client", "tornado", "tornado.application")]
                for name, _ in self._quiet:
                    logging.getLogger(name).setLevel(logging.CRITICAL)
                kwargs: dict[str, Any] = {"timeout": "10s"}
                if self.scheduler.startswith("tls://"):
                    kwargs["security"] = self._security(distributed)
                self._client = distributed.Client(self.scheduler, **kwargs)
        except (OSError, TimeoutError) as err:
            self.__exit__(None, None, None)
            # a scheduler that does not answer is the machine's failure (it died, or the
            # network): exit 3, with the fix for the other cause, a wrong address
            raise MachineError(f"cannot reach the Dask scheduler {self.scheduler} "
                               f"({type(err).__name__}: {str(err).splitlines()[0][:160] if str(err) else ''}); "
                               "start it (dask scheduler; dask worker ADDRESS on each machine) "
                               "or check the address", "nothing walked yet") from None
        try:
            self._wait_for_workers()
            self._prove_workers()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        link = self._client.dashboard_link
        if link and _answers(link):
            self.dashboard_link = link
        self._pool = self._client.get_executor()
        return self

    def _security(self, distributed: Any) -> Any:
        """TLS files from the options, else Dask's configuration; neither is a UserError."""
        o = self.options
        if o.tls_ca_file or o.tls_cert or o.tls_key:
            missing = [n for n, v in (("--tls-ca-file", o.tls_ca_file), ("--tls-cert", o.tls_cert),
                                      ("--tls-key", o.tls_key)) if not v]
            if missing:
                raise UserError(f"--scheduler {self.scheduler} needs all three TLS files; "
                                f"{', '.join(missing)} missing", TLS_FIX)
            for path in (o.tls_ca_file, o.tls_cert, o.tls_key):
                if not Path(path).is_file():
                    raise UserError(f"TLS file {path} does not exist", TLS_FIX)
            return distributed.Security(tls_ca_file=o.tls_ca_file, tls_client_cert=o.tls_cert,
                                        tls_client_key=o.tls_key, require_encryption=True)
        security = distributed.Security()          # from Dask's configuration
        if not security.tls_ca_file or not (security.tls_client_cert or security.tls_cert):
            raise UserError(f"--scheduler {self.scheduler}: no TLS certificates are given", TLS_FIX)
        return security

    def _wait_for_workers(self) -> None:
        """At least one worker within the timeout (a LocalCluster's are there already)."""
        if self._cluster is not None:
            return
        timeout = self.options.worker_timeout_s
        try:
            self._client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise MachineError(f"the Dask scheduler {self.scheduler} has no worker: none joined "
                               f"in {timeout:g} s (--worker-timeout)", "nothing walked yet") from None

    def _prove_workers(self) -> None:
        """Every worker present proves what it will run before its first walk."""
        if self.identity is None:
            return
        answers = self._client.run(_prove, self.identity, on_error="return")
        refusals = [(w, a if not isinstance(a, BaseException) else (
            f"worker {w} refused: it cannot run the client's code ({type(a).__name__}: "
            f"{str(a).splitlines()[0][:160] if str(a) else ''}), another maxloop than the client's",
            "start every worker from the client's checkout and build"))
            for w, a in sorted(answers.items()) if a is not None]
        if refusals:
            worker, (cause, fix) = refusals[0]
            more = f" (and {len(refusals) - 1} more workers)" if len(refusals) > 1 else ""
            raise MachineError(f"{cause}{more}; fix: {fix}", "nothing walked yet")

    def _workers(self) -> int:
        """Workers the scheduler has now (a lost scheduler is a MachineError)."""
        try:
            return len(self._client.nthreads())
        except Exception as err:      # noqa: BLE001 -- any failure to ask is the scheduler lost
            raise MachineError(f"lost the Dask scheduler {self.scheduler}: {type(err).__name__}",
                               "the walks finished before it") from None

    def _wait(self, futures: list[Future]) -> set[Future]:
        """wait(FIRST_COMPLETED), but a cluster that has had no worker for worker_timeout_s
        while walks wait is a MachineError, not a wait for ever."""
        if self._client is None:
            return wait(futures, return_when=FIRST_COMPLETED)[0]
        empty_since: float | None = None
        while True:
            done = wait(futures, timeout=WATCH_S, return_when=FIRST_COMPLETED)[0]
            if done:
                return done
            if self._workers():
                empty_since = None
                continue
            now = time.monotonic()
            empty_since = empty_since or now
            if now - empty_since >= self.options.worker_timeout_s:
                raise MachineError(f"the Dask scheduler {self.scheduler} lost all its workers "
                                   f"({self.options.worker_timeout_s:g} s without one, "
                                   "--worker-timeout)", "the walks finished before it")

    def __exit__(self, *exc: Any) -> None:
        if self._pool is not None and self._client is None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._pool = self._client = self._cluster = None
        if self._quiet:
            import logging
            for name, level in self._quiet:
                logging.getLogger(name).setLevel(level)
            self._quiet = []

    # ---- work -----------------------------------------------------------------------
    def _submit(self, fn: Callable[[A], R], item: A) -> Future:
        if self._pool is None:
            raise RuntimeError("use the Executor in a with-block")
        return self._pool.submit(_checked_call, fn, item, self.identity)

    def _check_sendable(self, fn: Callable, items: Sequence[Any]) -> None:
        """A walk the pool's workers cannot be sent is one clear error before anything is
        sent: a process pool whose queue fails to pickle a task hangs in its shutdown (CPython
        3.11). Dask pickles with cloudpickle and reports its own failures: the pool only."""
        if self._client is not None:
            return
        for what, obj in (("function", fn), ("first item", items[0] if items else None)):
            try:
                pickle.dumps(obj)
            except Exception as err:             # PicklingError, AttributeError, TypeError ...
                raise UserError(f"the walks' {what} {getattr(obj, '__qualname__', type(obj).__name__)} "
                                f"cannot be sent to the worker processes ({type(err).__name__}: "
                                f"{str(err).splitlines()[0][:160] if str(err) else ''})",
                                "define it at the top level of an importable module, or walk with "
                                "--jobs 1 (in this process)") from None

    def _cancel(self, futures: Iterable[Future]) -> None:
        for f in futures:
            f.cancel()

    def map(self, fn: Callable[[A], R], items: Sequence[A],
            progress: Callable[[int, int], None] | None = None) -> Iterator[R]:
        """fn(item) for each item, yielded in order."""
        items = list(items)
        if isinstance(self._pool, _InProcess):         # here, lazily: a Ctrl-C keeps what was yielded
            for done, it in enumerate(items, start=1):
                result = _unwrap(_checked_call(fn, it, self.identity))
                if progress:
                    progress(done, len(items))
                yield result
            return
        self._check_sendable(fn, items)
        futures: list[Future] = []
        try:
            futures = [self._submit(fn, it) for it in items]
            for done, fut in enumerate(futures, start=1):
                while not fut.done():
                    self._wait([fut])
                result = _unwrap(fut.result())
                if progress:
                    progress(done, len(items))
                yield result
        finally:
            self._cancel(futures)

    def stream(self, fn: Callable[[A], R], keyed: Sequence[tuple[str, A]],
               store: "ResultStore | None" = None,
               progress: Callable[[int, int], None] | None = None) -> dict[str, R]:
        """fn(item) for every (key, item) whose key `store` does not hold yet, each result
        written to `store` as it finishes; returns key -> result for all keys asked for."""
        have = store.results if store is not None else {}
        out: dict[str, R] = {k: have[k] for k, _ in keyed if k in have}
        todo = [(k, it) for k, it in keyed if k not in out]
        total, done = len(keyed), len(out)
        if progress:
            progress(done, total)
        if isinstance(self._pool, _InProcess):
            for k, it in todo:
                out[k] = _unwrap(_checked_call(fn, it, self.identity))
                if store is not None:
                    store.append(k, out[k])
                done += 1
                if progress:
                    progress(done, total)
            return out
        self._check_sendable(fn, [it for _, it in todo])
        # one walk per task on the pool (a Ctrl-C loses only what runs); batches on Dask
        size = dask_batch_size(len(todo), self.jobs) if self._client is not None else 1
        pending: dict[Future, list[str]] = {}
        try:
            for start in range(0, len(todo), size):
                batch = todo[start:start + size]
                fut = self._pool.submit(_checked_batch, fn, [it for _, it in batch], self.identity)
                pending[fut] = [k for k, _ in batch]
            while pending:
                finished = self._wait(list(pending))
                for fut in finished:
                    keys = pending.pop(fut)
                    for key, one in zip(keys, fut.result()):
                        result = _unwrap(one)
                        out[key] = result
                        if store is not None:
                            store.append(key, result)
                        done += 1
                        if progress:
                            progress(done, total)
        finally:
            self._cancel(pending)
        return out


class ResultStore:
    """Results on disk as they arrive: a JSON-lines file whose first line is the study's
    header (its settings); every further line `{"key": ..., "result": ...}`, flushed and
    synced. Opening an existing file with another header is refused: it belongs to another
    study. A last line cut short by a crash is dropped."""

    def __init__(self, path: Path, header: Mapping[str, Any]) -> None:
        self.path = Path(path)
        self.header = json.loads(json.dumps(dict(header)))
        self.results: dict[str, Any] = {}
        if self.path.exists() and self.path.stat().st_size > 0:
            self._load()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self.path.open("w") as fh:
                fh.write(json.dumps({"header": self.header}) + "\n")
        self._fh = self.path.open("a")

    def _load(self) -> None:
        good = 0
        with self.path.open("rb") as fh:
            lines = fh.read().split(b"\n")
        try:
            first = json.loads(lines[0])["header"]
        except (ValueError, KeyError, TypeError):
            raise UserError(f"{self.path} is not a walk store of maxloop",
                            "give another --out directory") from None
        if first != self.header:
            diff = sorted(k for k in set(first) | set(self.header) if first.get(k) != self.header.get(k))
            raise UserError(f"{self.path} holds walks of other settings ({', '.join(diff)} differ)",
                            "run with the same settings to resume, or give another --out directory")
        good = len(lines[0]) + 1
        # lines[-1] follows the last newline: empty, or a record cut short by a crash
        for raw in lines[1:-1]:
            try:
                rec = json.loads(raw)
            except ValueError:
                break                           # damaged: this and what follows walk again
            self.results[rec["key"]] = rec["result"]
            good += len(raw) + 1
        if good < self.path.stat().st_size:
            with self.path.open("r+b") as fh:
                fh.truncate(good)

    def append(self, key: str, result: Any) -> None:
        self.results[key] = result
        self._fh.write(json.dumps({"key": key, "result": result}) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def map_walks(fn: Callable[[A], R], items: Sequence[A], jobs: int | None = None,
              progress: Callable[[int, int], None] | None = None, *, scheduler: str | None = None,
              identity: Identity | None = None) -> Iterator[R]:
    """fn(item) for each item, in order, on a fresh Executor (the studies' short form)."""
    items = list(items)
    jobs = max(1, min(jobs or default_jobs(), len(items) or 1)) if scheduler is None else jobs
    with Executor(jobs, scheduler, identity) as ex:
        yield from ex.map(fn, items, progress)


def identity_dict(identity: Identity | None) -> dict[str, Any] | None:
    if identity is None:
        return None
    return {"library": identity.library, "params": identity.params,
            "sha256": dict(identity.digests)}
