"""Record a telemetry stream to disk: raw bytes, decoded CSV, metadata JSON.

A recording directory holds (docs/logging.md):

    telemetry.bin    every byte received, in order (decode it again with host.telemetry)
    telemetry.csv    one row per good frame, counts and physical units
    log.json         start and end time, port, baud, firmware version, decoder statistics,
                     why the recording ended, the sizes of the two files above

The files are valid whenever the recording stops, however it stops: bytes are written in
whole rows from in-memory buffers with os.write, the metadata is replaced atomically (written
to a temporary file, synced, renamed over the old one, and the directory synced), and if the
disk fills up each file is cut back to the last size that was completely written. Ctrl-C is
turned into a stop request by the command (host/commands/log.py) so it never lands in the
middle of a write.

Durability (docs/logging.md "What a crash can lose"): the buffers go to the files every
`flush_every_s` (0.25 s), and both files are fsync'ed every `fsync_every_s` (1 s) while bytes
arrive. So a killed logger (SIGKILL: the page cache survives) loses at most the last 0.25 s of
bytes, and a machine that loses power at most the last 1.25 s; `log.json` is then stale (not
`complete`), and `maxloop replay` rebuilds what it reports from the data (host/replay.py).
"""
from __future__ import annotations

import errno
import json
import os
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Protocol

from maxloop.host.telemetry import ENCODER_NAMES, VALVE_NAMES, Decoder, Frame
from maxloop.host.units import Units

RAW_NAME = "telemetry.bin"
CSV_NAME = "telemetry.csv"
META_NAME = "log.json"
# Room kept for the last log.json: a disk that fills while the logger writes leaves no block
# for the final metadata's new file, so the logger holds this much in a file of its own from
# the start and gives it back the moment log.json needs it.
RESERVE_NAME = ".log.json.reserve"
RESERVE_BYTES = 64 * 1024
LOG_FORMAT = "maxloop-log 1"

CSV_COLUMNS: tuple[str, ...] = (
    "host_time_s", "seq", "tick_ms", "time_s", "version",
    *(f"{n}_count" for n in ENCODER_NAMES),
    *(f"{n}_rad" for n in ENCODER_NAMES),
    "gyro_x16", "gyro_adc", "body_rate_rad_s",
    "inputs", "outer", "inner", "start", "outer_raw", "inner_raw",
    "valves", *VALVE_NAMES,
    "state", "fault", "step_count",
    *(f"{n}_errors" for n in ENCODER_NAMES),
    *(f"{n}_switch_ons" for n in VALVE_NAMES),
    "flags",
)

_DISK_ERRNOS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT}


class DiskFull(Exception):
    """Writing failed for lack of space (ENOSPC, EFBIG, EDQUOT)."""


def csv_row(frame: Frame, host_time_s: float, units: Units) -> str:
    c = frame.encoder_counts
    angles = [float(a) for a in units.angles_rad(c)]
    i, v = frame.inputs, frame.valves
    cells: list[object] = [
        f"{host_time_s:.4f}", frame.seq, frame.tick_ms, f"{frame.tick_ms / 1000:.3f}",
        frame.version_str, *c, *(f"{a:.6f}" for a in angles),
        frame.gyro_x16, f"{frame.gyro_x16 / 16:.4f}",
        f"{float(units.gyro.rate_rad_s(frame.gyro_x16)):.5f}",
        i, i & 1, (i >> 1) & 1, (i >> 2) & 1, (i >> 4) & 1, (i >> 5) & 1,
        v, v & 1, (v >> 1) & 1, (v >> 2) & 1, (v >> 3) & 1,
        frame.state, frame.fault, frame.step_count,
        *frame.encoder_errors, *frame.valve_counts, frame.flags,
    ]
    return ",".join(map(str, cells)) + "\n"


class _File:
    """An append-only file written from a buffer.

    `good` is the size known to be complete: everything written (raw bytes), or up to the last
    line end (rows=True: a CSV never ends in half a row). `lines` counts the complete lines."""

    def __init__(self, path: Path, rows: bool = False) -> None:
        self.path = path
        self.rows = rows
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.buf = bytearray()
        self.written = 0
        self.good = 0
        self.lines = 0

    def flush(self) -> None:
        """Write the buffer out; on a full disk cut back to `good` and raise DiskFull."""
        while self.buf:
            try:
                n = os.write(self.fd, self.buf)
            except OSError as err:
                if err.errno not in _DISK_ERRNOS:
                    raise
                self.cut_back()
                raise DiskFull(f"{self.path.name}: {os.strerror(err.errno)}") from None
            self._account(bytes(self.buf[:n]))
            del self.buf[:n]          # trimmed as it goes: an interrupted flush never repeats

    def _account(self, chunk: bytes) -> None:
        base = self.written
        self.written += len(chunk)
        if not self.rows:
            self.good = self.written
            return
        end = chunk.rfind(b"\n")
        if end >= 0:
            self.good = base + end + 1
            self.lines += chunk.count(b"\n")

    def cut_back(self) -> None:
        """Drop whatever did not completely reach the disk: the file ends at `good`."""
        self.buf.clear()
        if self.written != self.good:
            try:
                os.ftruncate(self.fd, self.good)
                os.lseek(self.fd, self.good, os.SEEK_SET)
                self.written = self.good
            except OSError:
                pass

    def sync(self) -> None:
        """What was written reaches the disk (the data survive a power loss)."""
        try:
            os.fsync(self.fd)
        except OSError:
            pass

    def close(self) -> None:
        self.sync()
        os.close(self.fd)


class Reader(Protocol):
    """A pyserial port, or anything with read(n) that waits at most a short timeout."""

    def read(self, size: int = 1) -> bytes: ...


@dataclass
class Recorder:
    """Writes one recording directory; feed it chunks with add(), end it with close()."""

    out_dir: Path
    port: str
    baud: int
    units: Units
    flush_every_s: float = 0.25
    fsync_every_s: float = 1.0
    meta_every_s: float = 2.0
    decoder: Decoder = field(default_factory=Decoder)
    frames: int = 0
    versions: list[str] = field(default_factory=list)
    end_reason: str = ""
    _raw: _File = field(init=False, repr=False)
    _csv: _File = field(init=False, repr=False)
    _t0: float = field(init=False, repr=False)
    _last_flush: float = field(init=False, repr=False)
    _last_sync: float = field(init=False, repr=False)
    _last_meta: float = field(init=False, repr=False)
    _started_utc: str = field(init=False, repr=False)
    _closed: bool = field(default=False, repr=False)

    def __post_init__(self) -> None:
        self.out_dir = Path(self.out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._raw = _File(self.out_dir / RAW_NAME)
        self._csv = _File(self.out_dir / CSV_NAME, rows=True)
        self._csv.buf += (",".join(CSV_COLUMNS) + "\n").encode()
        self._t0 = self._last_flush = self._last_sync = self._last_meta = time.monotonic()
        self._started_utc = _utc_now()
        self._csv.flush()
        _reserve(self.out_dir / RESERVE_NAME)
        self.write_meta()

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self._t0

    def add(self, chunk: bytes) -> list[Frame]:
        """Take a chunk of received bytes; returns the frames it completed. May raise DiskFull."""
        host_s = self.elapsed_s
        self._raw.buf += chunk
        frames = self.decoder.feed(chunk)
        if frames:
            self._add_rows(frames, host_s)
        self.tick()
        return frames

    def _add_rows(self, frames: list[Frame], host_s: float) -> None:
        rows = "".join(csv_row(f, host_s, self.units) for f in frames)
        self._csv.buf += rows.encode()
        self.frames += len(frames)
        for f in frames:
            if f.version_str not in self.versions:
                self.versions.append(f.version_str)

    def tick(self) -> None:
        """Periodic work: flush the buffers, refresh the metadata. May raise DiskFull."""
        now = time.monotonic()
        if now - self._last_flush >= self.flush_every_s:
            self.flush()
        if now - self._last_sync >= self.fsync_every_s:
            self.flush()
            self._last_sync = now
            self._raw.sync()
            self._csv.sync()
        if now - self._last_meta >= self.meta_every_s:
            self._last_meta = now
            self.write_meta()

    def flush(self) -> None:
        """Write both buffers out; DiskFull if either could not be written completely."""
        self._last_flush = time.monotonic()
        failed: list[str] = []
        for f in (self._raw, self._csv):
            try:
                f.flush()
            except DiskFull as err:
                failed.append(str(err))
        if failed:
            raise DiskFull("; ".join(failed))

    def metadata(self, complete: bool) -> dict[str, object]:
        return {
            "format": LOG_FORMAT,
            "complete": complete,
            "end_reason": self.end_reason or None,
            "start_time_utc": self._started_utc,
            "end_time_utc": _utc_now() if complete else None,
            "duration_s": round(self.elapsed_s, 3),
            "port": self.port,
            "baud": self.baud,
            "firmware_version": self.versions[0] if self.versions else None,
            "firmware_versions_seen": list(self.versions),
            "params": self.units.source,
            "files": {
                "raw": RAW_NAME, "raw_bytes": self._raw.good,
                "csv": CSV_NAME, "csv_bytes": self._csv.good,
                "csv_rows": max(self._csv.lines - 1, 0),
                "csv_columns": list(CSV_COLUMNS),
            },
            "stats": self.decoder.stats.as_dict(),
        }

    def write_meta(self, complete: bool = False) -> bool:
        """Replace log.json atomically; False if the disk refused (the old one stays)."""
        path = self.out_dir / META_NAME
        tmp = path.with_suffix(".json.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            try:
                data = (json.dumps(self.metadata(complete), indent=2) + "\n").encode()
                while data:
                    data = data[os.write(fd, data):]
                os.fsync(fd)          # the new file's bytes are on disk before it takes the name
            finally:
                os.close(fd)
            os.replace(tmp, path)
            _sync_dir(self.out_dir)   # and the rename itself
            return True
        except OSError as err:
            if err.errno not in _DISK_ERRNOS:
                raise
            try:
                tmp.unlink()
            except OSError:
                pass
            reserve = self.out_dir / RESERVE_NAME
            if reserve.exists():             # the room kept for this moment: give it back, retry
                reserve.unlink()
                return self.write_meta(complete)
            return False

    def close(self, reason: str) -> dict[str, object]:
        """End the recording: flush what fits, cut back what does not, final metadata."""
        if self._closed:
            return self.metadata(True)
        self._closed = True
        self.end_reason = reason
        try:
            self.flush()
        except DiskFull:
            self.end_reason = f"{reason}; disk full" if "disk full" not in reason else reason
            self._raw.cut_back()
            self._csv.cut_back()
        # the decoder's tail can never become a frame once the stream has ended; the frame
        # it held back for its successor is yielded now, and gets its row
        last = self.decoder.finish()
        if last:
            self._add_rows(last, self.elapsed_s)
            try:
                self._csv.flush()
            except DiskFull:
                self.end_reason = f"{reason}; disk full" if "disk full" not in reason else reason
                self._csv.cut_back()
        self._raw.close()
        self._csv.close()
        meta = self.metadata(True)
        self.write_meta(complete=True)
        (self.out_dir / RESERVE_NAME).unlink(missing_ok=True)
        return meta


def _reserve(path: Path) -> None:
    """RESERVE_BYTES of real blocks under `path` (written, not a sparse file), if they fit."""
    try:
        with open(path, "wb") as fh:
            fh.write(b"\0" * RESERVE_BYTES)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as err:
        path.unlink(missing_ok=True)
        if err.errno not in _DISK_ERRNOS:
            raise


def _sync_dir(directory: Path) -> None:
    """fsync a directory: a rename in it (or a new file) survives a power loss."""
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def record(port: Reader, recorder: Recorder, *, stop: Callable[[], bool] = lambda: False,
           max_s: float | None = None, max_frames: int | None = None,
           on_progress: Callable[[Recorder], None] | None = None,
           disconnect_errors: tuple[type[BaseException], ...] = (OSError,),
           on_frames: Callable[[list[Frame]], None] | None = None) -> str:
    """Read from `port` into `recorder` until told to stop; returns why it stopped.

    Ends on stop() (Ctrl-C), max_s, max_frames, a read error (device unplugged) or a full
    disk. The recorder is closed in every case (files flushed and valid). `on_frames` gets
    each batch of frames decoded."""
    reason = "stopped"
    try:
        while True:
            if stop():
                reason = "interrupted"
                break
            try:
                # read what is there (or wait one timeout for a byte): a larger read would
                # gather bytes inside pyserial, and lose them if the device goes away
                chunk = port.read(getattr(port, "in_waiting", 0) or 1)
            except disconnect_errors:
                reason = "device disconnected"
                break
            if chunk:
                frames = recorder.add(chunk)
                if on_frames is not None and frames:
                    on_frames(frames)        # e.g. the --udp sender (host/udp.py)
            else:
                recorder.tick()
            if on_progress is not None:
                on_progress(recorder)
            if max_frames is not None and recorder.frames >= max_frames:
                reason = f"{max_frames} frames recorded"
                break
            if max_s is not None and recorder.elapsed_s >= max_s:
                reason = f"{max_s:g} s recorded"
                break
    except DiskFull as err:
        reason = f"disk full ({err})"
        recorder._raw.cut_back()
        recorder._csv.cut_back()
    except KeyboardInterrupt:      # callers without a stop flag (the command installs one)
        reason = "interrupted"
    recorder.close(reason)
    return reason
