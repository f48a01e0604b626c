"""The serial link: one way for host tools to read telemetry from the robot or the simulation.

- `open_port(url, baud)`: a real port (`/dev/ttyUSB0`), a pseudo-terminal (`/dev/pts/7`) or
  any pyserial URL (`loop://` for tests). A port that cannot be opened is a UserError.
- `PtyServer`: a pseudo-terminal whose device path any serial program can open (pyserial,
  miniterm, `maxloop log`); the simulation writes the firmware's UART bytes to it.
- `UartPacer`: writes bytes the way the UART sends them: one byte per 10 bit times (8N1), no
  earlier than the simulated instant the firmware queued them, and - in real-time mode - at
  that instant on the wall clock; or as fast as the reader takes them.
"""
from __future__ import annotations

import array
import errno
import fcntl
import os
import select
import termios
import time
import tty
from dataclasses import dataclass, field
from typing import Protocol

import serial

from maxloop.core.errors import UserError

DEFAULT_BAUD = 57600
BITS_PER_BYTE = 10          # 8N1: start bit, 8 data bits, stop bit


def open_port(url: str, baud: int = DEFAULT_BAUD, timeout_s: float = 0.1) -> serial.SerialBase:
    """Open a serial port or pyserial URL for reading; a failure is one clear UserError.

    The port is locked for this process (two readers of one line would each get only part of
    the bytes)."""
    try:
        return serial.serial_for_url(url, baudrate=baud, timeout=timeout_s, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as err:
        raise UserError(
            f"cannot open serial port {url!r} at {baud} baud: {err}",
            "check the device path (ls /dev/ttyUSB* /dev/ttyACM*), that the robot is plugged "
            "in and that you may use it (group 'dialout'); for the simulation start "
            "`maxloop sim --serve-pty` and pass the path it prints",
        ) from None


class ByteSink(Protocol):
    """Where the pacer puts bytes: write as many as possible now, return how many."""

    def write_some(self, data: bytes, block: bool) -> int: ...


class PtyServer:
    """The master side of a pseudo-terminal; readers open `path` (the slave side).

    The slave is put in raw mode at once, so no byte is translated or echoed even before a
    reader has configured the line, and then closed: the kernel reports a hang-up on the
    master while no reader has the slave open, which is how `reader_connected` knows. Bytes
    written while nobody reads wait in the kernel's buffer (a few kB; a reader that opens the
    line with pyserial discards them); once it is full, non-blocking writes are dropped
    (counted in `bytes_dropped`), as a real UART keeps sending whether or not anyone listens.
    """

    READER_SETUP_S = 0.25       # time a new reader gets to configure and flush its line

    def __init__(self) -> None:
        self._master, slave = os.openpty()
        tty.setraw(slave)
        self.path: str = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(self._master, False)
        self._poll = select.poll()
        self._poll.register(self._master, select.POLLOUT)
        self.bytes_written = 0
        self.bytes_dropped = 0          # refused by a full buffer (non-blocking writes)
        self.bytes_unread: int | None = None   # written but never read (count_unread)

    @property
    def reader_connected(self) -> bool:
        """True while some process has the slave side open."""
        return not any(ev & select.POLLHUP for _, ev in self._poll.poll(0))

    def wait_for_reader(self, timeout_s: float | None = None) -> None:
        """Block until a reader opens the line (then give it READER_SETUP_S to set it up)."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self.reader_connected:
            if deadline is not None and time.monotonic() > deadline:
                raise UserError(f"nobody opened the pseudo-terminal {self.path} within "
                                f"{timeout_s:g} s",
                                f"start the reader, e.g. `maxloop log --port {self.path} "
                                "--out DIR`, while the simulation waits")
            time.sleep(0.02)
        time.sleep(self.READER_SETUP_S)

    def fileno(self) -> int:
        return self._master

    def write_some(self, data: bytes, block: bool, timeout_s: float = 5.0) -> int:
        """Write `data`; with block=False drop what the buffer cannot take now; with block=True
        wait (up to timeout_s without progress) for a reader to make room."""
        done = 0
        while done < len(data):
            try:
                n = os.write(self._master, data[done:])
            except BlockingIOError:
                n = 0
            except OSError as err:
                if err.errno == errno.EIO:          # line hung up
                    n = 0
                else:
                    raise
            done += n
            self.bytes_written += n
            if done == len(data):
                break
            if not block:
                self.bytes_dropped += len(data) - done
                break
            if n == 0:
                _, ready, _ = select.select([], [self._master], [], timeout_s)
                if not ready:
                    raise UserError(
                        f"nobody is reading the pseudo-terminal {self.path} "
                        f"({len(data) - done} bytes waiting for {timeout_s:g} s)",
                        "start the reader (for example `maxloop log --port "
                        f"{self.path} --out DIR`) or run without --fast so bytes are paced "
                        "in real time and dropped when nobody listens",
                    )
        return done

    def drain(self, timeout_s: float = 2.0) -> bool:
        """Wait until a connected reader has read everything written (closing the master
        side throws away what the reader has not read yet). True if drained."""
        if not self.reader_connected:
            return True
        try:
            fd = os.open(self.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return False
        try:
            deadline = time.monotonic() + timeout_s
            waiting = array.array("i", [0])
            while time.monotonic() < deadline:
                fcntl.ioctl(fd, termios.FIONREAD, waiting, True)
                if waiting[0] == 0:
                    time.sleep(0.05)            # bytes still in the kernel's flip buffer
                    fcntl.ioctl(fd, termios.FIONREAD, waiting, True)
                    if waiting[0] == 0:
                        return True
                time.sleep(0.01)
            return False
        finally:
            os.close(fd)

    def count_unread(self, drain_timeout_s: float = 2.0) -> int:
        """Bytes written that no reader took: after the reader has had `drain_timeout_s` to
        take the rest (or has gone away: killed, unplugged), read what is left out of the
        line and count it. FIONREAD sees only the line discipline's 4 kB, not the kernel's
        buffers behind it (15.8 kB of a killed reader's showed as 4095), so the bytes are
        read, not asked for. They would be thrown away when the line closes anyway. Call it
        once, at the end; the count stays in `bytes_unread`."""
        if self.bytes_unread is not None:
            return self.bytes_unread
        self.drain(drain_timeout_s)
        total = 0
        try:
            fd = os.open(self.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            self.bytes_unread = 0
            return 0
        try:
            idle = 0
            while idle < 5:                 # 50 ms without a byte: the buffers are empty
                try:
                    chunk = os.read(fd, 65536)
                except (BlockingIOError, OSError):
                    chunk = b""
                if chunk:
                    total += len(chunk)
                    idle = 0
                else:
                    idle += 1
                    time.sleep(0.01)
        finally:
            os.close(fd)
        self.bytes_unread = total
        return total

    def close(self) -> None:
        try:
            os.close(self._master)
        except OSError:
            pass

    def __enter__(self) -> "PtyServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class UartPacer:
    """Send firmware UART bytes to a sink with the UART's timing.

    `send(data, t_s)`: `data` was queued by the firmware at simulated time `t_s`. Byte k leaves
    at max(t_s, end of the previous byte) + 10 bit times. In real-time mode the call sleeps
    until the wall clock (scaled by `speed`) reaches each byte's departure, writing in bursts
    of at most `burst_s`; with realtime=False it writes at once and waits for the reader.
    """

    sink: ByteSink
    baud: int = DEFAULT_BAUD
    realtime: bool = True
    speed: float = 1.0                      # simulated seconds per wall second
    burst_s: float = 0.002
    line_free_s: float = 0.0                # simulated time the line is free again
    _wall0: float | None = field(default=None, repr=False)
    _t0_s: float = field(default=0.0, repr=False)

    @property
    def byte_time_s(self) -> float:
        return BITS_PER_BYTE / self.baud

    def send(self, data: bytes, t_s: float) -> None:
        if not data:
            return
        start_s = max(t_s, self.line_free_s)
        self.line_free_s = start_s + len(data) * self.byte_time_s
        if not self.realtime:
            self.sink.write_some(data, block=True)
            return
        if self._wall0 is None:
            self._wall0, self._t0_s = time.monotonic(), start_s
        byte_s = self.byte_time_s
        i = 0
        while i < len(data):
            # bytes whose transmission is complete by now + burst_s go out in one write
            now_sim = self._t0_s + (time.monotonic() - self._wall0) * self.speed
            due = int((now_sim + self.burst_s - start_s) / byte_s)
            if due <= i:
                wait_sim = start_s + (i + 1) * byte_s - now_sim
                time.sleep(max(wait_sim / self.speed, 0.0))
                continue
            j = min(due, len(data))
            self.sink.write_some(data[i:j], block=False)
            i = j


class PtySink:
    """A co-simulation observer (sim/loop/cosim.py) that serves the firmware's UART on a pty.

    `maxloop sim --serve-pty` creates one, prints `path`, waits for a reader, and runs; every
    chunk the loop drains from the firmware's UART (`on_uart(data, t_s)`: bytes that had fully
    arrived by simulated time t_s) is sent through a UartPacer: in real time (the simulation
    then runs no faster than the robot would), or, with realtime=False, as fast as the reader
    takes it (a slow reader slows the simulation; no byte is lost).
    """

    def __init__(self, *, realtime: bool = True, speed: float = 1.0,
                 baud: int = DEFAULT_BAUD) -> None:
        self.pty = PtyServer()
        self.path = self.pty.path
        self.pacer = UartPacer(self.pty, baud=baud, realtime=realtime, speed=speed)

    def wait_for_reader(self, timeout_s: float | None = None) -> None:
        self.pty.wait_for_reader(timeout_s)

    def on_uart(self, data: bytes, t_s: float) -> None:
        # the bytes arrived back to back, the last one complete at t_s
        self.pacer.send(data, t_s - len(data) * self.pacer.byte_time_s)

    def summary(self, result: object = None) -> dict:
        """The walk is over: the reader gets 2 s to take the last bytes, then what it never
        took (its buffer's content after it was killed or stopped reading) is counted."""
        unread = self.pty.count_unread()
        return {"telemetry_pty": {
            "path": self.path, "realtime": self.pacer.realtime, "speed": self.pacer.speed,
            "bytes_written": self.pty.bytes_written,
            "bytes_dropped": self.pty.bytes_dropped + unread,
            "bytes_refused": self.pty.bytes_dropped, "bytes_unread": unread}}

    def close(self) -> None:
        """Let the reader take the last bytes, then hang up (the reader sees a disconnect)."""
        if self.pty.bytes_unread is None:
            self.pty.drain()
        self.pty.close()
