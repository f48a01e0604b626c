"""`maxloop log` and `maxloop replay`: recordings stay valid however they end."""
from __future__ import annotations

import csv
import json
import os
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from maxloop.core.errors import UserError
from maxloop.host.link import PtyServer
from maxloop.host.recorder import CSV_COLUMNS
from maxloop.host.telemetry import decode_all, encode, make_frame

REPO = Path(__file__).resolve().parents[1]


def _frame_bytes(k: int) -> bytes:
    return encode(make_frame(seq=k & 0xFF, tick_ms=20 * k, encoder_counts=(k, -k, 2 * k, 7),
                             gyro_x16=8000 + k % 300, inputs=(k // 30) % 2 + 2 * ((k // 30 + 1) % 2),
                             step_count=k // 30))


def _start_log(out: Path, port: str, *extra: str, preexec=None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "maxloop.host.cli", "log", "--port", port, "--out", str(out), "--quiet",
         *extra],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=preexec)


def _wait_for(path: Path, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.02)


class _Feeder:
    """Writes frames to a pty from a thread, `speed` times the robot's 50 frames/s, until
    stopped or until nobody reads. Writes wait for the reader (never drop), so `sent` is
    exactly what went onto the line, however loaded the machine is."""

    def __init__(self, pty: PtyServer, speed: float = 1.0) -> None:
        self.pty, self.sent, self._stop = pty, bytearray(), threading.Event()
        self._period_s = 0.02 / speed
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        k = 0
        while not self._stop.is_set():
            b = _frame_bytes(k)
            try:
                n = self.pty.write_some(b, block=True, timeout_s=0.5)
            except UserError:                 # the reader has gone (disk full, stopped)
                return
            self.sent += b[:n]
            k += 1
            time.sleep(self._period_s)

    def __enter__(self) -> "_Feeder":
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self.thread.join(5)


def _check_valid_recording(out: Path, sent: bytes, csv_may_be_short: bool = False) -> dict:
    """The three files are complete and agree with each other and with what was sent."""
    meta = json.loads((out / "log.json").read_text())
    raw = (out / "telemetry.bin").read_bytes()
    assert meta["complete"] is True
    assert meta["files"]["raw_bytes"] == len(raw)
    assert sent.startswith(raw)               # the stream from the start, unaltered
    frames, stats = decode_all(raw)
    with (out / "telemetry.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0].keys()) == list(CSV_COLUMNS)
    assert meta["files"]["csv_rows"] == len(rows)
    if not csv_may_be_short:
        assert len(rows) == len(frames)
    assert [int(r["seq"]) for r in rows] == [f.seq for f in frames[:len(rows)]]
    assert [int(r["hip_count"]) for r in rows] == [f.encoder_counts[0] for f in frames[:len(rows)]]
    assert meta["stats"]["frames"] == len(frames) == stats.frames
    assert meta["stats"]["crc_failures"] == 0
    assert meta["firmware_version"] == "1.0"
    return meta


def test_sigint_mid_run_leaves_valid_files(tmp_path):
    out = tmp_path / "rec"
    with PtyServer() as pty:
        proc = _start_log(out, pty.path)
        _wait_for(out / "log.json")
        with _Feeder(pty, speed=4.0) as feeder:
            time.sleep(1.0)
            proc.send_signal(signal.SIGINT)   # while frames keep arriving
            _, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
        meta = _check_valid_recording(out, bytes(feeder.sent))
    assert meta["end_reason"] == "interrupted"
    assert meta["stats"]["frames"] > 20
    assert meta["stats"]["sequence_gaps"] == 0


def test_unplugged_device_ends_the_recording_with_valid_files(tmp_path):
    out = tmp_path / "rec"
    pty = PtyServer()
    proc = _start_log(out, pty.path)
    _wait_for(out / "log.json")
    with _Feeder(pty, speed=4.0) as feeder:
        time.sleep(0.8)
    assert pty.drain()                        # the logger has read every byte sent
    pty.close()                               # the cable is pulled
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    meta = _check_valid_recording(out, bytes(feeder.sent))
    assert meta["end_reason"] == "device disconnected"
    # nothing received is lost at the disconnect
    assert (out / "telemetry.bin").read_bytes() == bytes(feeder.sent)


def _limit_file_size() -> None:
    # a disk that is full after 20000 bytes of any one file
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))


def test_full_disk_ends_the_recording_with_whole_rows(tmp_path):
    out = tmp_path / "rec"
    with PtyServer() as pty:
        proc = _start_log(out, pty.path, preexec=_limit_file_size)
        _wait_for(out / "log.json")
        with _Feeder(pty, speed=20.0) as feeder:
            _, err = proc.communicate(timeout=30)
        assert proc.returncode == 3, err           # the machine failed the run (docs/gate.md)
        assert "disk full" in err and "kept:" in err and "Traceback" not in err
        meta = _check_valid_recording(out, bytes(feeder.sent), csv_may_be_short=True)
    assert meta["end_reason"].startswith("disk full")
    assert (out / "telemetry.csv").read_bytes().endswith(b"\n")
    assert os.path.getsize(out / "telemetry.csv") <= 20000
    assert meta["stats"]["frames"] > 10 and meta["files"]["csv_rows"] > 10


def test_a_really_full_disk_still_ends_with_a_complete_log_json(tmp_path):
    """On a file system that fills (a 256 KiB tmpfs), log.json's last version needs new
    blocks: the logger gives back the room it reserved and writes it complete."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    small = tmp_path / "small"
    small.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(small)]).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        out = small / "rec"
        with PtyServer() as pty:
            proc = _start_log(out, pty.path)
            _wait_for(out / "log.json")
            with _Feeder(pty, speed=20.0):
                _, err = proc.communicate(timeout=60)
        assert proc.returncode == 3, err
        meta = json.loads((out / "log.json").read_text())
        assert meta["complete"] is True and meta["end_reason"].startswith("disk full")
        assert meta["files"]["raw_bytes"] == os.path.getsize(out / "telemetry.bin")
        assert not (out / ".log.json.reserve").exists()
    finally:
        subprocess.run(["umount", str(small)], check=True)


def test_a_port_that_cannot_be_opened_is_one_clear_message(tmp_path):
    proc = _start_log(tmp_path / "rec", "/dev/ttyUSB-not-there")
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert "cannot open serial port" in err and "Traceback" not in err
    assert not (tmp_path / "rec").exists()


def test_an_existing_recording_is_never_overwritten(tmp_path):
    (tmp_path / "telemetry.bin").write_bytes(b"keep")
    proc = _start_log(tmp_path, "loop://")
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 2 and "already holds a recording" in err
    assert (tmp_path / "telemetry.bin").read_bytes() == b"keep"


def test_replay_counts_steps_and_losses_of_a_known_stream(tmp_path):
    # 600 frames (12 s): the switch pattern alternates every 30 frames -> one heel strike
    # every 0.6 s; frames 100..104 are lost, one frame is corrupted
    raw = bytearray()
    for k in range(600):
        if 100 <= k < 105:
            continue
        b = bytearray(_frame_bytes(k))
        if k == 300:
            b[12] ^= 0x10
        raw += b
    (tmp_path / "telemetry.bin").write_bytes(bytes(raw))
    proc = subprocess.run([sys.executable, "-m", "maxloop.host.cli", "replay", str(tmp_path)],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "replay.json").read_text())
    assert s["frames"] == 594
    assert s["frames_lost_by_time"] == 6 and s["frames_lost_by_sequence"] == 6
    assert s["decoder"]["crc_failures"] == 1
    # switches change at k = 30, 60, ... 570: 19 heel strikes, 0.6 s apart
    assert s["heel_strikes"]["total"] == 19
    assert s["step_frequency_hz"] == pytest.approx(1 / 0.6, rel=1e-9)
    assert (tmp_path / "telemetry.png").stat().st_size > 10_000


def test_frames_limit_ends_the_recording(tmp_path):
    out = tmp_path / "rec"
    with PtyServer() as pty:
        proc = _start_log(out, pty.path, "--frames", "40")
        _wait_for(out / "log.json")
        with _Feeder(pty, speed=10.0) as feeder:
            _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        meta = _check_valid_recording(out, bytes(feeder.sent))
    assert meta["end_reason"] == "40 frames recorded"
    assert meta["stats"]["frames"] >= 40


def test_replay_of_a_one_frame_recording_still_summarises(tmp_path):
    (tmp_path / "telemetry.bin").write_bytes(b"junk" + _frame_bytes(5) + b"\xa5\x5a")
    proc = subprocess.run([sys.executable, "-m", "maxloop.host.cli", "replay", str(tmp_path)],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "replay.json").read_text())
    assert s["frames"] == 1 and s["decoder"]["bytes_skipped"] == 6
    assert s["heel_strikes"]["total"] == 0 and s["step_frequency_hz"] is None


def test_replay_of_garbage_is_one_clear_message(tmp_path):
    (tmp_path / "telemetry.bin").write_bytes(bytes(range(256)) * 4)
    proc = subprocess.run([sys.executable, "-m", "maxloop.host.cli", "replay", str(tmp_path)],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "not one good telemetry frame" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("run_json,words", [("[1]", "run.json is not a JSON object"),
                                            ('{"encoder_zero_rad": {}}', "encoder_counts_per_rev")])
def test_replay_of_a_run_with_a_damaged_run_json_is_one_clear_message(tmp_path, run_json, words):
    import numpy as np
    cols = ("tick_ms", "interleg_rad", "inner_knee_rad", "outer_knee_rad", "body_rate_rad_s")
    np.savez(tmp_path / "truth.npz", **{c: np.zeros(3) for c in cols})
    (tmp_path / "run.json").write_text(run_json)
    (tmp_path / "telemetry.bin").write_bytes(_frame_bytes(1))
    proc = subprocess.run([sys.executable, "-m", "maxloop.host.cli", "replay", str(tmp_path)],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert words in proc.stderr and "Traceback" not in proc.stderr
