"""The SDCC build and the gcc build driven with the same calls and the same inputs, compared at
every call (tests/test_pic_differential.py).

`PicHarness` runs the differential harness image (tools/pic/harness/harness.c, built with
`MAXLOOP_PIC_HARNESS=1 MAXLOOP_PIC_OUT=build/pic-harness tools/pic/build_firmware.sh`) in gpsim:
the application compiled by SDCC exactly as for the board, called as the host library's board
calls it. `SdccTwin` has the interface of `maxloop.firmware.firmware.Firmware` that
tests/test_fw_properties.py's `Run` drives; every call goes to the host library and to the
harness, and after it every output (valves, state, fault, flags, inputs, counts, errors,
switch-ons, step count, tick count, fast-tick phase, bytes queued) and every received UART byte
must be equal, or `TwinDiffers` says which and where. One gpsim processor per process: the
harness runs in a process of its own (the test's child).
"""
from __future__ import annotations

import ctypes as C
import dataclasses
import subprocess
from pathlib import Path

import numpy as np

from maxloop.firmware.firmware import Firmware, ParameterRefused
from maxloop.firmware.pic import (
    PARAMS_BYTES,
    SOURCE_DIRS,
    PicUnavailable,
    RamMap,
    check_available,
)

REPO = Path(__file__).resolve().parents[1]
HARNESS_DIR = REPO / "build" / "pic-harness"
HX_INIT_EEPROM, HX_STEP, HX_PARAMS_SET, HX_VALIDATE, HX_RAISE, HX_HOLD, HX_TEAR = 2, 3, 4, 5, 6, 7, 8
HX_PINS, HX_RX_BYTES = 10, 16
EEPROM_BYTES = 256
RUN_CHUNK_TCY = 4000
MAX_COMMAND_TCY = 40_000_000


class TwinDiffers(AssertionError):
    """The SDCC build's output differs from the gcc build's."""


def build_harness(out: Path = HARNESS_DIR, defines: str = "") -> Path:
    env = {"MAXLOOP_PIC_HARNESS": "1", "MAXLOOP_PIC_OUT": str(out), "MAXLOOP_PIC_DEFINES": defines}
    import os
    proc = subprocess.run(["tools/pic/build_firmware.sh"], cwd=REPO, env=dict(os.environ, **env),
                          capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"the harness image did not build: {proc.stderr[-2000:]}")
    return out


class PicHarness:
    """The harness image in gpsim: commands written into its RAM, run until done."""

    def __init__(self, build_dir: Path = HARNESS_DIR) -> None:
        lib = check_available(build_dir)
        if lib.pil_load(str((build_dir / "maxloop.cod").resolve()).encode()) != 0:
            raise PicUnavailable(lib.pil_error().decode(errors="replace"), "make pil")
        self._lib = lib
        ram = RamMap(build_dir / "maxloop.map", SOURCE_DIRS + (REPO / "tools" / "pic" / "harness",))
        self.f = {name: ram[name] for name in (
            "hx.cmd", "hx.n", "hx.reps", "hx.inputs", "hx.adc", "hx.pins", "hx.result", "hx.prm",
            "hx.tear_enc", "hx.tear_after_low", "ho.torn", "ho.counts", "ho.valves", "ho.state", "ho.fault", "ho.flags", "ho.inputs", "ho.queued",
            "hu.rx", "hu.rx_head", "hu.rx_tail", "hu.rx_dropped",
            "enc.errors", "vlv.switch_ons", "ctl.step_count", "app.tick_ms", "app.fast_div")}
        self.write("hx.cmd", 0)
        lib.pil_run(1000)                  # the start-up, into main's loop

    def read(self, name: str, index: int = 0) -> int:
        f = self.f[name]
        base = f.address + index * f.size
        return sum(self._lib.pil_read_ram(base + i) << (8 * i) for i in range(f.size))

    def write(self, name: str, value: int, index: int = 0) -> None:
        f = self.f[name]
        base = f.address + index * f.size
        for i in range(f.size):
            self._lib.pil_write_ram(base + i, (value >> (8 * i)) & 0xFF)

    def write_bytes(self, name: str, data: bytes) -> None:
        base = self.f[name].address
        for i, b in enumerate(data):
            self._lib.pil_write_ram(base + i, b)

    def command(self, code: int) -> None:
        self.write("hx.cmd", code)
        ran = 0
        while self._lib.pil_read_ram(self.f["hx.cmd"].address) != 0:
            if ran > MAX_COMMAND_TCY:
                raise TwinDiffers(f"the harness did not finish command {code} in {ran} cycles")
            self._lib.pil_run(RUN_CHUNK_TCY)
            ran += RUN_CHUNK_TCY

    def eeprom(self, data: bytes) -> None:
        buf = (C.c_uint8 * len(data)).from_buffer_copy(data)
        self._lib.pil_eeprom_write(buf, len(data), 0)

    def take_rx(self) -> bytes:
        head, tail = self.read("hu.rx_head"), self.read("hu.rx_tail")
        n = (head - tail) & 0xFF
        out = bytes(self.read("hu.rx", (tail + k) % HX_RX_BYTES) for k in range(n))
        self.write("hu.rx_tail", head)
        return out


class SdccTwin:
    """Firmware's interface (what tests/test_fw_properties.py's Run uses) over both builds."""

    def __init__(self, harness: PicHarness, host: Firmware | None = None) -> None:
        self.host = host or Firmware()
        self.pic = harness
        self.param_specs = self.host.param_specs
        self.firmware_version = self.host.firmware_version
        self.default_params = self.host.default_params
        self.param_limits = self.host.param_limits
        self.calls = 0
        self.held = False
        self.pic_uart = bytearray()
        self.host.set_params(self.host.default_params)
        self.reset()

    # -- the comparison --
    def _differs(self, what: str, host, pic) -> None:
        raise TwinDiffers(f"after call {self.calls} (tick {self.host.outputs().tick_ms}): {what}: "
                          f"gcc {host!r}, SDCC {pic!r}")

    def compare(self) -> None:
        h, p = self.host.outputs(), self.pic
        rows = (("valves", h.valves, p.read("ho.valves")),
                ("state", int(h.state), p.read("ho.state")),
                ("fault", int(h.fault), p.read("ho.fault")),
                ("flags", h.flags, p.read("ho.flags")),
                ("inputs", h.inputs, p.read("ho.inputs")),
                ("uart_queued", h.uart_queued, p.read("ho.queued")),
                ("tick_ms", h.tick_ms, p.read("app.tick_ms")),
                ("fast-tick phase", h.fast_ticks % 10, p.read("app.fast_div")),
                ("step_count", h.step_count, p.read("ctl.step_count")),
                ("encoder_counts", h.encoder_counts,
                 tuple(c - 0x10000 if c & 0x8000 else c for c in (p.read("ho.counts", i) for i in range(4)))),
                ("encoder_errors", h.encoder_errors, tuple(p.read("enc.errors", i) for i in range(4))),
                ("valve_switch_ons", h.valve_switch_ons, tuple(p.read("vlv.switch_ons", i) for i in range(4))),
                ("uart bytes dropped by the harness", 0, p.read("hu.rx_dropped")))
        for what, a, b in rows:
            if a != b:
                self._differs(what, a, b)

    # -- calls --
    def reset(self, *, eeprom_blank: bool = False, stored=None, encoder_pins: int = 0) -> None:
        self.host.reset(eeprom_blank=eeprom_blank, stored=stored, encoder_pins=encoder_pins)
        if eeprom_blank:
            block = bytes([0xFF]) * EEPROM_BYTES      # eeprom_load_params: no block, defaults
        else:
            params = self.host._stored
            block = (bytes(params._to_c())[:PARAMS_BYTES]
                     + self.host.params_checksum(params).to_bytes(2, "little"))
        self.pic.eeprom(block)
        self.pic.write("hx.pins", int(encoder_pins), 0)
        self.pic.command(HX_INIT_EEPROM)
        self.held = False
        self.host.read_uart()
        self.pic.take_rx()
        self.pic_uart.clear()
        self.calls += 1
        self.compare()

    def set_params(self, params=None, **changes):
        base = params if params is not None else self.host.params
        new = dataclasses.replace(base, **changes)
        refused = None
        try:
            got = self.host.set_params(new)
        except ParameterRefused as err:
            refused = err
        raw = bytes(new._to_c())[:PARAMS_BYTES]
        self.pic.write_bytes("hx.prm", raw)
        self.pic.command(HX_VALIDATE)
        bad = 0 if refused is None else 1 + [s.name for s in self.param_specs].index(refused.field)
        if self.pic.read("hx.result") != bad:
            self._differs("params_validate", bad, self.pic.read("hx.result"))
        self.pic.write_bytes("hx.prm", raw)
        self.pic.command(HX_PARAMS_SET)
        if self.pic.read("hx.result") != bad:
            self._differs("params_set", bad, self.pic.read("hx.result"))
        self.calls += 1
        self.compare()
        if refused is not None:
            raise refused
        return got

    def run_pins(self, pins, *, outer=None, inner=None, start=None, gyro_adc=None) -> int:
        v = self.host.run_pins(pins, outer=outer, inner=inner, start=start, gyro_adc=gyro_adc)
        pins = np.asarray(pins, dtype=np.uint8)
        p = self.pic
        p.write("hx.inputs", self.host.inputs)
        p.write("hx.adc", self.host._adc)
        for k in range(0, len(pins), HX_PINS):
            chunk = pins[k:k + HX_PINS]
            p.write_bytes("hx.pins", bytes(chunk))
            p.write("hx.n", len(chunk))
            p.write("hx.reps", 1)
            p.command(HX_STEP)
            self.pic_uart += p.take_rx()
        self.calls += 1
        self.compare()
        return v

    def run(self, ticks: int) -> int:
        """`ticks` fast ticks (a multiple of 10) with the inputs as they are and the host's
        pins held, several control ticks per harness command: 2 (at most 12 characters, the
        harness's ring holds 16), or 255 while the UART is held (nothing is received)."""
        assert ticks % HX_PINS == 0
        v = self.host.run(ticks)
        p = self.pic
        p.write("hx.inputs", self.host.inputs)
        p.write("hx.adc", self.host._adc)
        p.write_bytes("hx.pins", bytes([self.host._pins]) * HX_PINS)
        p.write("hx.n", HX_PINS)
        left = ticks // HX_PINS
        while left:
            reps = min(left, 255 if self.held else 2)
            p.write("hx.reps", reps)
            p.command(HX_STEP)
            self.pic_uart += p.take_rx()
            left -= reps
        self.calls += 1
        self.compare()
        return v

    def run_pin_torn(self, pin: int, encoder: int, after_low: bool) -> int:
        """One fast tick on `pin`: on the gcc build before a read of `encoder`'s count (the
        host has no interrupt), on the SDCC build inside that read, after its high byte's load
        (or its low byte's), where the board's interrupt can land (docs/firmware.md "The entry
        points": the retry). The count the read returns must be the count after the tick."""
        self.host.run_pins(np.array([pin], np.uint8))
        want = self.host.outputs().encoder_counts[encoder]
        p = self.pic
        p.write("hx.inputs", self.host.inputs)
        p.write("hx.adc", self.host._adc)
        p.write("hx.pins", int(pin), 0)
        p.write("hx.tear_enc", encoder)
        p.write("hx.tear_after_low", int(after_low))
        p.command(HX_TEAR)
        self.pic_uart += p.take_rx()
        if p.read("hx.result") != 0:
            raise RuntimeError("the harness's encoder read never reached the tear point")
        got = p.read("ho.torn")
        got = got - 0x10000 if got & 0x8000 else got
        self.calls += 1
        if got != want:
            self._differs(f"encoder {encoder}'s count read across a fast tick "
                          f"(after its {'low' if after_low else 'high'} byte)", want, got)
        self.compare()
        return got

    def hold_uart(self, hold: bool) -> None:
        self.host.hold_uart(hold)
        self.held = bool(hold)
        self.pic.write("hx.result", 1 if hold else 0)
        self.pic.command(HX_HOLD)
        self.calls += 1
        self.compare()

    def raise_flag_on_pic(self, flag: int) -> None:
        """telemetry_raise on the SDCC build alone (the host library has no entry for it)."""
        self.pic.write("hx.result", flag)
        self.pic.command(HX_RAISE)

    def read_uart(self) -> bytes:
        got = self.host.read_uart()
        pic = bytes(self.pic_uart)
        self.pic_uart.clear()
        if got != pic:
            n = next((i for i, (a, b) in enumerate(zip(got, pic)) if a != b), min(len(got), len(pic)))
            self._differs(f"UART bytes (first difference at byte {n} of {len(got)})",
                          got[n:n + 8].hex(), pic[n:n + 8].hex())
        return got

    def outputs(self):
        return self.host.outputs()

    @property
    def state(self):
        return self.host.state

    @property
    def fault(self):
        return self.host.fault

    @property
    def flags(self):
        return self.host.flags

    @property
    def params(self):
        return self.host.params
