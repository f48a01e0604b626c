"""The logger's durability (docs/logging.md "What a crash can lose"): the files are synced at
least once a second, log.json is replaced by a synced rename, a SIGKILLed logger loses at
most flush_every_s of bytes and `maxloop replay` rebuilds what the stale log.json lacks; the
pty server counts the bytes its reader never took."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from maxloop.host import recorder as rec
from maxloop.host.link import PtyServer, PtySink
from maxloop.host.telemetry import FRAME_LEN, decode_all, encode, make_frame
from maxloop.host.units import load_units

REPO = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "maxloop.host.cli"]


def _frames(n: int) -> bytes:
    return b"".join(encode(make_frame(seq=k & 0xFF, tick_ms=20 * (k + 1))) for k in range(n))


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    monkeypatch.setattr(rec.time, "monotonic", c)
    return c


def test_files_are_synced_at_least_once_a_second_and_flushed_every_quarter(tmp_path, clock,
                                                                           monkeypatch):
    """10 s of a 50 Hz stream in 10 ms chunks on a simulated clock: every fsync of the data
    files at most 1 s (plus one chunk) after the last; at every instant the raw file on disk
    holds every byte that arrived up to flush_every_s (plus one chunk) before."""
    syncs: list[tuple[float, int]] = []
    real_fsync = os.fsync
    monkeypatch.setattr(rec.os, "fsync", lambda fd: (syncs.append((clock.t, fd)), real_fsync(fd)))
    r = rec.Recorder(tmp_path / "log", "test", 57600, load_units(None))
    data = _frames(500)
    arrived: list[tuple[float, int]] = []
    step = 0.01
    for k in range(1000):
        clock.t += step
        chunk = data[k * len(data) // 1000:(k + 1) * len(data) // 1000]
        r.add(chunk)
        arrived.append((clock.t, (k + 1) * len(data) // 1000))
        on_disk = (tmp_path / "log" / rec.RAW_NAME).stat().st_size
        due = max((n for t, n in arrived if t <= clock.t - r.flush_every_s - step), default=0)
        assert on_disk >= due
    raw_fd = r._raw.fd
    times = [t for t, fd in syncs if fd == raw_fd]
    assert len(times) >= 9
    assert max(b - a for a, b in zip([1000.0] + times, times)) <= r.fsync_every_s + step + 1e-9
    r.close("test")


def test_log_json_is_replaced_by_a_synced_rename_and_the_directory_synced(tmp_path, monkeypatch):
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        target = os.readlink(f"/proc/self/fd/{fd}")
        events.append(f"fsync {Path(target).name}")
        real_fsync(fd)

    def replace(a, b) -> None:
        events.append(f"replace {Path(a).name} -> {Path(b).name}")
        real_replace(a, b)

    monkeypatch.setattr(rec.os, "fsync", fsync)
    monkeypatch.setattr(rec.os, "replace", replace)
    out = tmp_path / "log"
    r = rec.Recorder(out, "test", 57600, load_units(None))
    assert events[-3:] == ["fsync log.json.tmp", "replace log.json.tmp -> log.json", "fsync log"]
    events.clear()
    r.close("test")
    assert events[-3:] == ["fsync log.json.tmp", "replace log.json.tmp -> log.json", "fsync log"]
    assert "fsync telemetry.bin" in events and "fsync telemetry.csv" in events
    assert json.loads((out / "log.json").read_text())["complete"] is True


def _serve(data: bytes, pty: PtyServer, stop: threading.Event) -> None:
    """Write `data` to the pty at about 5x the UART's rate, as long as someone reads."""
    pty.wait_for_reader(20)
    for k in range(0, len(data), FRAME_LEN):
        if stop.is_set():
            return
        pty.write_some(data[k:k + FRAME_LEN], block=False)
        time.sleep(0.004)


def test_a_sigkilled_logger_leaves_data_replay_rebuilds_from(tmp_path):
    data = _frames(3000)
    pty = PtyServer()
    stop = threading.Event()
    writer = threading.Thread(target=_serve, args=(data, pty, stop), daemon=True)
    writer.start()
    out = tmp_path / "log"
    log = subprocess.Popen([*CLI, "log", "--port", pty.path, "--out", str(out), "--quiet"],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        # wait (not time) for the state to test: log.json written and 300 frames on disk
        deadline = time.monotonic() + 60
        raw = out / rec.RAW_NAME
        while not (raw.is_file() and raw.stat().st_size >= 300 * FRAME_LEN
                   and (out / rec.META_NAME).is_file()):
            assert log.poll() is None and time.monotonic() < deadline, log.stderr
            time.sleep(0.05)
        log.send_signal(signal.SIGKILL)
        log.wait(30)
    finally:
        stop.set()
        writer.join(30)
        pty.close()
    stale = json.loads((out / rec.META_NAME).read_text())
    assert stale["complete"] is False
    got = raw.read_bytes()
    assert data.startswith(got)                                   # a prefix, byte for byte
    frames, stats = decode_all(got)
    rows = (out / rec.CSV_NAME).read_text().splitlines()[1:]
    # the CSV holds the raw file's frames but the last flush's worth (and the one held back)
    assert len(frames) - (rec.Recorder.flush_every_s * 50 + 2) <= len(rows) <= len(frames)
    assert [int(r.split(",")[1]) for r in rows] == [f.seq for f in frames[:len(rows)]]

    rep = subprocess.run([*CLI, "replay", str(out)], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert rep.returncode == 0, rep.stderr
    assert "Traceback" not in rep.stderr and "stale" in rep.stdout
    summary = json.loads((out / "replay.json").read_text())
    recording = summary["recording"]
    assert "complete" in recording["stale"] and recording["complete"] is False
    assert recording["files"]["raw_bytes"] == len(got)
    assert recording["files"]["csv_rows"] == len(rows)
    assert recording["stats"] == stats.as_dict() == summary["decoder"]
    assert recording["log_json"]["stats"] == stale["stats"]       # the old values kept
    assert summary["frames"] == len(frames)


def test_a_complete_recording_is_not_called_stale(tmp_path):
    out = tmp_path / "log"
    r = rec.Recorder(out, "test", 57600, load_units(None))
    r.add(_frames(100))
    r.close("test done")
    rep = subprocess.run([*CLI, "replay", str(out)], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert rep.returncode == 0, rep.stderr
    recording = json.loads((out / "replay.json").read_text())["recording"]
    assert "stale" not in recording and recording["complete"] is True
    assert recording == json.loads((out / rec.META_NAME).read_text())


READER = """
import serial, sys, time
p = serial.Serial(sys.argv[1], 57600, timeout=1)
got = b""
while len(got) < int(sys.argv[2]):
    got += p.read(int(sys.argv[2]) - len(got))
print(len(got), flush=True)
time.sleep(600)          # stops reading; killed by the test
"""


def test_the_pty_server_counts_the_bytes_its_killed_reader_never_took():
    """The issue's case: the reader takes 1000 bytes, stops, is killed; the server writes
    15.8 kB more. Before, summary.json said bytes_dropped 0; now every byte the reader did
    not take is counted: refused by the full buffer, or left in it unread."""
    sink = PtySink(realtime=True, speed=1.0)
    reader = subprocess.Popen([sys.executable, "-c", READER, sink.path, "1000"],
                              stdout=subprocess.PIPE, text=True)
    try:
        sink.wait_for_reader(20)
        pty = sink.pty
        data = bytes((7 * k) % 251 for k in range(16_800))
        pty.write_some(data[:1000], block=False)
        assert reader.stdout.readline().strip() == "1000"     # taken: exactly these
        pty.write_some(data[1000:], block=False)              # 15.8 kB into the void
        reader.send_signal(signal.SIGKILL)
        reader.wait(30)
        s = sink.summary()["telemetry_pty"]
    finally:
        if reader.poll() is None:
            reader.kill()
        sink.close()
    assert s["bytes_written"] + s["bytes_refused"] == len(data)
    assert s["bytes_dropped"] == s["bytes_refused"] + s["bytes_unread"] == len(data) - 1000
    assert s["bytes_unread"] > 4096          # more than FIONREAD's view of the buffer


def test_a_reader_that_takes_everything_leaves_nothing_dropped():
    sink = PtySink(realtime=True, speed=1.0)
    reader = subprocess.Popen([sys.executable, "-c", READER, sink.path, "5000"],
                              stdout=subprocess.PIPE, text=True)
    try:
        sink.wait_for_reader(20)
        sink.pty.write_some(bytes(range(250)) * 20, block=False)
        assert reader.stdout.readline().strip() == "5000"
        s = sink.summary()["telemetry_pty"]
    finally:
        reader.kill()
        reader.wait(30)
        sink.close()
    assert s["bytes_written"] == 5000 and s["bytes_dropped"] == 0 and s["bytes_unread"] == 0


@pytest.mark.parametrize("text", ["[1, 2]", '{"complete": false, "files": [1]}'])
def test_a_damaged_log_json_is_one_clear_message_or_rebuilt(tmp_path, text):
    out = tmp_path / "log"
    r = rec.Recorder(out, "test", 57600, load_units(None))
    r.add(_frames(60))
    r.close("test done")
    (out / rec.META_NAME).write_text(text)
    rep = subprocess.run([*CLI, "replay", str(out)], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert "Traceback" not in rep.stderr
    if text.startswith("["):
        assert rep.returncode == 2 and "not a JSON object" in rep.stderr
    else:
        assert rep.returncode == 0, rep.stderr
        recording = json.loads((out / "replay.json").read_text())["recording"]
        assert recording["files"]["raw_bytes"] == 60 * FRAME_LEN and "complete" in recording["stale"]
