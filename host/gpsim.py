"""Drive the gpsim instruction-set simulator headless with the PIC16F877 image.

A `GpsimScript` collects what a run needs - pin waveforms at exact instruction cycles, an
analog voltage, EEPROM bytes, registers whose writes are logged, the USART receiver on RC6 -
and a sequence of steps (run to a cycle, reset, write EEPROM). `execute()` writes one gpsim
command file, runs `gpsim -i -c` on it (no GUI, no interaction: about 5x faster than real
time), and returns what happened: every logged register write with its cycle and program
counter, and the bytes the USART module received.

Standard library only: `make firmware` uses this module without the project's venv.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

TCY_HZ = 5_000_000  # 20 MHz crystal / 4: instruction cycles per second
UART_BAUD = 57600

_LOG_HEAD = re.compile(r"^0x([0-9A-Fa-f]+)\s+\S+\s+0x([0-9A-Fa-f]+)\s+0x[0-9A-Fa-f]+\s")
_LOG_WROTE = re.compile(r"^(?:\d+:)?\s+Wrote:\s+0x([0-9A-Fa-f]+)\s+to\s+\S*\(0x([0-9A-Fa-f]+)\)")
_UART_BYTE = re.compile(r"<([0-9A-F]{2})>")
# An execution breakpoint's report: which address, then the last executed instruction's cycle.
_BREAK_AT = re.compile(r"Execution at \S*\(0x([0-9A-Fa-f]+)\)")
_LAST_INSN = re.compile(r"^0x([0-9A-Fa-f]+)\s+p16f877\s+0x[0-9A-Fa-f]+\s", re.M)


class GpsimError(RuntimeError):
    """gpsim is missing, timed out or rejected the script."""


@dataclass(frozen=True)
class Write:
    """One logged register write: at instruction cycle `cycle`, by the instruction at `pc`."""

    cycle: int
    pc: int
    address: int
    value: int


@dataclass(frozen=True)
class Stop:
    """An execution breakpoint at `address` was reached; `cycle` is the cycle of the last
    instruction executed before it (the instruction at `address` runs next)."""

    address: int
    cycle: int


@dataclass(frozen=True)
class GpsimResult:
    writes: tuple[Write, ...]
    uart_bytes: bytes
    stops: tuple[Stop, ...]
    text: str  # gpsim's console output, for diagnosis

    def writes_to(self, address: int) -> list[Write]:
        return [w for w in self.writes if w.address == address]


def find_gpsim() -> str | None:
    return shutil.which("gpsim")


@dataclass
class GpsimScript:
    """Builder of one headless gpsim run of `cod_path` (a .cod file from gplink)."""

    cod_path: Path
    _setup: list[str] = field(default_factory=list)
    _steps: list[str] = field(default_factory=list)
    _log_addresses: list[int] = field(default_factory=list)
    _names: int = 0
    _uart: bool = False
    _last_cycle: int = 0

    def _name(self, prefix: str) -> str:
        self._names += 1
        return f"{prefix}{self._names}"

    def uart(self, baud: int = UART_BAUD) -> "GpsimScript":
        """Attach gpsim's USART module to RC6/TX; received bytes end up in uart_bytes."""
        self._uart = True
        net = self._name("ml_uart_net")
        self._setup += [
            "module load usart ML_U1",
            f"node {net}",
            f"attach {net} portc6 ML_U1.RXPIN",
            f"ML_U1.rxbaud = {int(baud)}",
            "ML_U1.console = true",
            "ML_U1.hex = true",
        ]
        return self

    def analog(self, pin: str, volts: float) -> "GpsimScript":
        """Hold an analog input (e.g. 'porta0' = AN0) at a fixed voltage."""
        src = self._name("ML_A")
        net = self._name("ml_anet")
        self._setup += [
            f"module load pullup {src}",
            f"node {net}",
            f"attach {net} {pin} {src}.pin",
            f"{src}.voltage = {float(volts):.4f}",
        ]
        return self

    def wave(self, pin: str, initial: int, edges: list[tuple[int, int]]) -> "GpsimScript":
        """Drive a digital input pin: `initial` level, then (cycle, level) pairs in order."""
        stim = self._name("ml_stim")
        net = self._name("ml_net")
        data: list[str] = []
        last = -1
        for cycle, level in edges:
            if cycle <= last:
                raise ValueError(f"{pin}: edge cycles must increase ({cycle} after {last})")
            last = cycle
            data.append(f"{int(cycle)}, {1 if level else 0}")
        if not data:
            # A stimulus with no data drives 0 whatever its initial state: give it one point.
            data.append(f"1, {1 if initial else 0}")
        lines = ["stimulus asynchronous_stimulus", f"initial_state {1 if initial else 0}",
                 "start_cycle 0"]
        # gpsim reads a long data list fine when it is spread over several lines.
        chunks = [", ".join(data[i:i + 16]) for i in range(0, len(data), 16)]
        lines.append("{ " + ",\n".join(chunks) + " }")
        lines += [f"name {stim}", "end", f"node {net}", f"attach {net} {pin} {stim}"]
        self._setup += lines
        return self

    def log_writes(self, *addresses: int) -> "GpsimScript":
        """Log every write to these file-register addresses (with cycle and pc).

        gpsim watches one bank's address: for 0x70-0x7F, which every bank mirrors, give all
        four (0x70 | 0x80 * bank) to see each write, whatever bank was selected."""
        self._log_addresses += [int(a) for a in addresses]
        return self

    def eeprom(self, data: bytes, start: int = 0) -> "GpsimScript":
        """Write bytes into the data EEPROM now (before the next run step)."""
        for i, b in enumerate(data):
            self._steps.append(f"p16f877.eeData[{start + i}] = {int(b)}")
        return self

    def run_to(self, cycle: int) -> "GpsimScript":
        if cycle <= self._last_cycle:
            raise ValueError(f"run_to({cycle}) is not after cycle {self._last_cycle}")
        self._last_cycle = cycle
        self._steps += [f"break c {int(cycle)}", "run"]
        return self

    def break_at(self, *addresses: int) -> "GpsimScript":
        """Execution breakpoints (program addresses); each `run_stops` stop is reported."""
        self._steps += [f"break e {int(a):#x}" for a in addresses]
        return self

    def run_stops(self, count: int) -> "GpsimScript":
        """Run on `count` times, each run ending at the next breakpoint."""
        self._steps += ["run"] * int(count)
        return self

    def reset(self) -> "GpsimScript":
        """Reset the processor (as the MCLR pin would); EEPROM and the cycle counter stay."""
        self._steps.append("reset")
        return self

    def text(self, log_file: Path) -> str:
        lines = ["processor p16f877", f"load s {Path(self.cod_path).resolve()}",
                 "module lib libgpsim_modules.so"]
        lines += self._setup
        if self._log_addresses:
            lines.append(f"log on {log_file}")
            lines += [f"log w {a:#x}" for a in sorted(set(self._log_addresses))]
        lines += self._steps
        if self._log_addresses:
            lines.append("log off")
        lines.append("quit")  # without it gpsim spins on the end of its input
        return "\n".join(lines) + "\n"

    def execute(self, timeout_s: float = 300.0) -> GpsimResult:
        exe = find_gpsim()
        if exe is None:
            raise GpsimError("gpsim is not installed (make firmware installs it: apt-get install gpsim)")
        if not Path(self.cod_path).is_file():
            raise GpsimError(f"no PIC image at {self.cod_path} (run make firmware)")
        with tempfile.TemporaryDirectory(prefix="maxloop-gpsim-") as tmp:
            log_file = Path(tmp) / "writes.log"
            stc = Path(tmp) / "run.stc"
            stc.write_text(self.text(log_file))
            try:
                proc = subprocess.run([exe, "-i", "-c", str(stc)], stdin=subprocess.DEVNULL,
                                      capture_output=True, timeout=timeout_s)
            except subprocess.TimeoutExpired as exc:
                raise GpsimError(f"gpsim did not finish within {timeout_s:.0f} s") from exc
            out = proc.stdout.decode("latin-1") + proc.stderr.decode("latin-1")
            if "***ERROR" in out:
                bad = [ln for ln in out.splitlines() if "ERROR" in ln][:3]
                raise GpsimError("gpsim rejected the script: " + " | ".join(bad))
            writes = parse_log(log_file.read_text("latin-1")) if log_file.exists() else []
        wanted = set(self._log_addresses)
        uart = bytes(int(h, 16) for h in _UART_BYTE.findall(out)) if self._uart else b""
        return GpsimResult(tuple(w for w in writes if w.address in wanted), uart,
                           tuple(parse_stops(out)), out)


def parse_stops(text: str) -> list[Stop]:
    stops = []
    for m in _BREAK_AT.finditer(text):
        insn = _LAST_INSN.search(text, m.end())
        if insn:
            stops.append(Stop(int(m.group(1), 16), int(insn.group(1), 16)))
    return stops


def parse_log(text: str) -> list[Write]:
    """gpsim's register-write log: an instruction line (cycle, cpu, pc, opcode, mnemonic)
    followed by one 'Wrote:' line per register the instruction changed."""
    out: list[Write] = []
    cycle = pc = -1
    for line in text.splitlines():
        m = _LOG_HEAD.match(line)
        if m:
            cycle, pc = int(m.group(1), 16), int(m.group(2), 16)
            continue
        m = _LOG_WROTE.match(line)
        if m and cycle >= 0:
            out.append(Write(cycle, pc, int(m.group(2), 16), int(m.group(1), 16)))
    return out
