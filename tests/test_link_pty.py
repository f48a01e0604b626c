"""The serial link: pyserial URLs, the pseudo-terminal server and the UART pacer."""
from __future__ import annotations

import os
import threading
import time

import pytest
import serial

from maxloop.core.errors import UserError
from maxloop.host.link import BITS_PER_BYTE, PtyServer, UartPacer, open_port
from maxloop.host.telemetry import Decoder, encode, make_frame


def _stream(n: int) -> tuple[list, bytes]:
    frames = [make_frame(seq=k & 0xFF, tick_ms=20 * k, encoder_counts=(k, -k, 3 * k, 0xA55A - 0x10000))
              for k in range(n)]
    return frames, b"".join(map(encode, frames))


def _read_exactly(port: serial.SerialBase, n: int, timeout_s: float = 10.0) -> bytes:
    got = bytearray()
    deadline = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        got += port.read(n - len(got))
    return bytes(got)


def test_loop_url_round_trip_decodes():
    frames, raw = _stream(20)
    port = open_port("loop://", timeout_s=0.5)
    port.write(raw)
    d = Decoder()
    # the last frame comes with finish(): it waits for a successor (docs/telemetry.md)
    assert d.feed(_read_exactly(port, len(raw))) + d.finish() == frames
    port.close()


def test_a_port_that_cannot_be_opened_is_one_user_error():
    with pytest.raises(UserError) as err:
        open_port("/dev/does-not-exist-ttyUSB9")
    assert "cannot open serial port" in err.value.cause and "ttyUSB" in err.value.fix


def test_pty_round_trip_is_byte_exact_in_fast_mode():
    # 4000 frames (148 kB) is more than the kernel's pty buffers (~68 kB): the writer must
    # wait for the reader (flow control), and not one byte may be lost, changed or reordered.
    frames, raw = _stream(4000)
    with PtyServer() as pty:
        port = serial.Serial(pty.path, 57600, timeout=0.2)
        got = bytearray()
        reader = threading.Thread(target=lambda: got.extend(_read_exactly(port, len(raw))))
        reader.start()
        pacer = UartPacer(pty, realtime=False)
        for k in range(0, len(raw), 37):
            pacer.send(raw[k:k + 37], t_s=0.02 * k / 37)
        reader.join(15)
        port.close()
    assert bytes(got) == raw
    d = Decoder()
    assert d.feed(bytes(got)) + d.finish() == frames
    assert pty.bytes_written == len(raw) and pty.bytes_dropped == 0


def test_pty_line_is_raw_even_before_the_reader_configures_it():
    # bytes that a cooked terminal would translate (CR, NL, ^C, ^D, XON/XOFF, DEL, 0xFF)
    special = bytes([0x0D, 0x0A, 0x03, 0x04, 0x11, 0x13, 0x7F, 0xFF, 0x00, 0x1A]) * 5
    with PtyServer() as pty:
        pty.write_some(special, block=True)
        fd = os.open(pty.path, os.O_RDONLY | os.O_NOCTTY)
        try:
            got = b""
            while len(got) < len(special):
                got += os.read(fd, 1024)
        finally:
            os.close(fd)
    assert got == special


def test_realtime_writes_never_block_when_nobody_reads():
    # like a real UART with no listener: the kernel buffer fills, the rest is dropped
    _, raw = _stream(6000)                    # 222 kB, more than the kernel's buffers
    with PtyServer() as pty:
        pacer = UartPacer(pty, realtime=True, speed=1e6)
        t0 = time.monotonic()
        for k in range(0, len(raw), 37):
            pacer.send(raw[k:k + 37], t_s=0.02 * k / 37)
        assert time.monotonic() - t0 < 5.0
    assert pty.bytes_dropped > 0
    assert pty.bytes_written + pty.bytes_dropped == len(raw)


class _Sink:
    def __init__(self) -> None:
        self.log: list[tuple[float, int]] = []
        self.t0 = time.monotonic()

    def write_some(self, data: bytes, block: bool) -> int:
        self.log.append((time.monotonic() - self.t0, len(data)))
        return len(data)


def test_pacer_line_occupancy_follows_the_baud_rate():
    p = UartPacer(_Sink(), baud=57600, realtime=False)
    byte_s = BITS_PER_BYTE / 57600
    p.send(b"x" * 37, t_s=0.0)
    assert p.line_free_s == pytest.approx(37 * byte_s)
    p.send(b"y" * 10, t_s=0.001)          # queued while the line is still busy: waits
    assert p.line_free_s == pytest.approx(47 * byte_s)
    p.send(b"z", t_s=0.5)                 # line idle: starts when queued
    assert p.line_free_s == pytest.approx(0.5 + byte_s)


def test_realtime_pacer_does_not_send_before_the_bytes_are_due():
    # 20 frames queued every 20 ms of simulated time, replayed at 4x: the last byte cannot
    # leave before (19 x 20 ms + 37 bytes) / 4 of wall time
    sink = _Sink()
    p = UartPacer(sink, realtime=True, speed=4.0)
    _, raw = _stream(20)
    for k in range(20):
        p.send(raw[37 * k:37 * (k + 1)], t_s=0.02 * k)
    last_due_s = (19 * 0.02 + 37 * BITS_PER_BYTE / 57600) / 4.0
    assert sum(n for _, n in sink.log) == len(raw)
    assert sink.log[-1][0] >= last_due_s - p.burst_s / 4.0


def test_the_server_knows_when_a_reader_has_the_line_open():
    with PtyServer() as pty:
        assert not pty.reader_connected
        with pytest.raises(UserError, match="nobody opened"):
            pty.wait_for_reader(timeout_s=0.1)
        port = serial.Serial(pty.path, 57600, timeout=0.2)
        assert pty.reader_connected
        pty.wait_for_reader(timeout_s=1.0)       # returns at once (plus the set-up pause)
        port.close()
        assert not pty.reader_connected
        # a second reader gets the bytes written after it opened
        port = serial.Serial(pty.path, 57600, timeout=0.5)
        pty.write_some(b"\xa5\x5a after", block=True)
        assert _read_exactly(port, 8, timeout_s=2) == b"\xa5\x5a after"
        port.close()


def test_a_second_reader_of_one_line_is_refused_clearly():
    with PtyServer() as pty:
        first = open_port(pty.path)
        try:
            with pytest.raises(UserError, match="cannot open serial port"):
                open_port(pty.path)
        finally:
            first.close()
