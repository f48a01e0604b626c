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
  the workers. `tls://` uses Dask's own security settings (the `distributed.comm.tls.*`
  configuration: CA, certificate and key files). Needs the `cluster` extra
  (`pip install .[cluster]`). `dashboard_link` is the Dask dashboard's address.
- Every task first checks, on its worker, that the worker sees the same firmware library and
  parameter file as the client (`Identity`, sha256 of both files); a worker that does not is
  refused with a `UserError` naming the file, both digests and the fix.
- `stream` writes each result to a `ResultStore` (JSON lines, flushed and synced per walk) the
  moment it arrives and skips the keys the store already holds: a Ctrl-C or a crash loses
  no finished walk, and the same command run again resumes.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence, TypeVar

from maxloop.core.errors import UserError

A = TypeVar("A")
R = TypeVar("R")

SCHEDULER_FIX = ("give --scheduler local (a Dask cluster on this machine) or "
                 "--scheduler tcp://HOST:PORT (a running Dask scheduler); leave it out for the process pool")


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
class Identity:
    """What every worker must share with the client: the firmware library and the parameter
    file, by absolute path and sha256 (None: not checked)."""

    library: str | None
    library_sha256: str | None
    params: str | None
    params_sha256: str | None

    @classmethod
    def of(cls, params: str | os.PathLike[str] | None,
           library: str | os.PathLike[str] | None = "default") -> "Identity":
        """The client's identity; `library="default"` is the binding's default (the package's own) library."""
        if library == "default":
            from maxloop.firmware.firmware import LIBRARY_PATH
            library = LIBRARY_PATH
        lib = str(Path(library).resolve()) if library is not None else None
        par = str(Path(params).resolve()) if params is not None else None
        for what, path, fix in (("firmware library", lib, "run: make lib"),
                                ("parameter file", par, "give --params an existing file")):
            if path is not None and not Path(path).is_file():
                raise UserError(f"{what} {path} does not exist", fix)
        return cls(lib, sha256_of(lib) if lib else None, par, sha256_of(par) if par else None)

    def mismatch(self) -> tuple[str, str] | None:
        """(cause, fix) if this process does not see the same files, else None."""
        host = socket.gethostname()
        for what, path, digest, fix in (
                ("firmware library", self.library, self.library_sha256,
                 "build the same firmware on every worker (make lib from the same commit) "
                 "or run the study without --scheduler"),
                ("parameter file", self.params, self.params_sha256,
                 "copy the client's parameter file to the same path on every worker")):
            if path is None:
                continue
            mine = _cached_sha(path)
            if mine != digest:
                seen = f"sha256 {mine[:12]}" if mine else "no such file"
                return (f"worker on {host} refused: its {what} {path} ({seen}) is not the "
                        f"client's (sha256 {str(digest)[:12]})", fix)
        return None


_sha_cache: dict[tuple[str, int, int], str] = {}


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
        raise UserError(packed[1], packed[2])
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
                 identity: Identity | None = None) -> None:
        if jobs is not None and jobs < 1:
            raise UserError(f"--jobs {jobs}: needs at least one worker", "give --jobs 1 or more")
        self.jobs = jobs or default_jobs()
        self.scheduler = scheduler
        self.identity = identity
        self.dashboard_link: str | None = None
        self._pool: Any = None
        self._client: Any = None
        self._cluster: Any = None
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
                kwargs: dict[str, Any] = {"timeout": "10s"}
                if self.scheduler.startswith("tls://"):
                    kwargs["security"] = distributed.Security()   # from Dask's configuration
                self._client = distributed.Client(self.scheduler, **kwargs)
        except (OSError, TimeoutError) as err:
            self.__exit__(None, None, None)
            raise UserError(f"cannot reach the Dask scheduler {self.scheduler}: {err}",
                            "start it (dask scheduler; dask worker ADDRESS on each machine) "
                            "or check the address") from None
        if self._cluster is None or self._cluster.scheduler_info.get("services", {}).get("dashboard"):
            self.dashboard_link = self._client.dashboard_link
        self._pool = self._client.get_executor()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._pool is not None and self._client is None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._pool = self._client = self._cluster = None

    # ---- work -----------------------------------------------------------------------
    def _submit(self, fn: Callable[[A], R], item: A) -> Future:
        if self._pool is None:
            raise RuntimeError("use the Executor in a with-block")
        return self._pool.submit(_checked_call, fn, item, self.identity)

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
        futures: list[Future] = []
        try:
            futures = [self._submit(fn, it) for it in items]
            for done, fut in enumerate(futures, start=1):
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
        # one walk per task on the pool (a Ctrl-C loses only what runs); batches on Dask
        size = dask_batch_size(len(todo), self.jobs) if self._client is not None else 1
        pending: dict[Future, list[str]] = {}
        try:
            for start in range(0, len(todo), size):
                batch = todo[start:start + size]
                fut = self._pool.submit(_checked_batch, fn, [it for _, it in batch], self.identity)
                pending[fut] = [k for k, _ in batch]
            while pending:
                finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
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
    return asdict(identity) if identity is not None else None
