"""The PIC image itself in the loop: ctypes binding of the gpsim shim (`build/pil/`).

`PicFirmware` runs `build/pic16f877/maxloop.cod` (the image a programmer puts on the chip) in
gpsim through `host/pil/pil_shim.cc`, with the interface of `binding.firmware.Firmware` that the
co-simulation uses: `reset()`, `set_params(**kw)`, `params`, `fast_tick_hz`, `control_tick_hz`,
`firmware_version`, `step_pins_raw(pins, n, inputs, adc) -> status`, `refresh_status()`,
`read_uart()`, `outputs()`.

    from maxloop.firmware.pic import PicFirmware
    fw = PicFirmware()
    Cosim(params, loop, firmware=fw).run(max_time_s=5.0)

How it couples (docs/pic.md, "Processor in the loop"): one `step_pins_raw` call is one 1 ms
control period of 5000 instruction cycles. The switch pins (RB0-RB2, active low) and the
gyro's voltage on AN0 are set at the period's start; encoder pin byte k goes onto RD0-RD7 at
cycle k * 500 of the period, so each Timer2 interrupt samples one byte; the status word is the
valve pins RC0-RC3 at the period's end with the controller state and fault read from RAM.
Periods are placed so that each starts 50 cycles before the control tick's interrupt: the tick
reads this period's switches and writes its valves before the period ends. The telemetry is
what RC6/TX carried, decoded as 8N1 from the pin's edges.

The PIC has no live parameter change: `set_params` checks the values with the firmware's own
rules (the host library) and writes the EEPROM block, which the image reads at the next
`reset()`, as the chip does after programming.

RAM is read by symbol: the `.map` gives each module's static struct (`_ctl`, `_app`, `_enc`,
...) its address, the struct's declaration in the firmware source its fields (SDCC's pic14
port packs structs without padding), and the `.map`'s section size checks the two agree.

gpsim's state is global: one processor per process, loaded once, reset to reuse. A second
`PicFirmware` in the same process reuses it (the first one must not be used any more);
parallel walks run in separate processes (sweeps and stability do: one per worker).
"""
from __future__ import annotations

import ctypes as C
import dataclasses
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from maxloop.core.errors import UserError
from maxloop.core.paths import build_dir, source_root
from maxloop.firmware.firmware import PARAMS, Fault, Firmware, FirmwareParams, Outputs, State, StatusWord, _Params
from maxloop.firmware.signals import IN_INNER, IN_OUTER, IN_OUTER_RAW, INPUTS, VALVES

# the Makefile's builds (make firmware, make pil), and the sources the image's map names
PIL_LIBRARY_PATH = build_dir() / "pil" / "libmaxloop_pil.so"
PIC_BUILD_DIR = build_dir() / "pic16f877"
SOURCE_DIRS = (source_root() / "firmware" / "src", source_root() / "firmware" / "bsp" / "pic16f877")

PIL_API_VERSION = 2
GPSIM_PINNED = "0.31"
TCY_HZ = 5_000_000          # 20 MHz crystal / 4
# The control period starts this many cycles before the interrupt that makes its control tick
# due: after the pins of its first fast tick are set, and with 4950 cycles left for the tick.
LEAD_TCY = 50
EEPROM_BYTES = 256
COD_BLOCK_BYTES = 512       # a .cod file is made of 512-byte blocks


class PicUnavailable(UserError):
    """The PIC image or the shim that runs it cannot be had."""


HIST_BINS = 8192
_LST_LINE = re.compile(r"^([0-9a-fA-F]{6})\s+[0-9a-fA-F]{4}\s.*\t(\w+)\t([^\s;]+)\s*$")
_MAP_CODE_SYMBOL = re.compile(r"^\s*(\w+)\s+0x([0-9a-fA-F]+)\s+program\s", re.M)


@dataclass(frozen=True)
class TimingMarks:
    """Program addresses that bracket the interrupt and the control tick in the image, as
    tools/pic/resources.py brackets them: the vector and the ISR's RETFIE (END_OF_INTERRUPT);
    the control tick's first act (the ADC's GO: `BSF _ADCON0,2`) and its last (`MOVWF
    _PORTC`), found in gplink's listing."""

    isr_vector: int
    isr_retfie: int
    tick_go: int
    tick_portc: int

    @classmethod
    def of(cls, build_dir: Path) -> "TimingMarks":
        lst, map_path = build_dir / "maxloop.lst", build_dir / "maxloop.map"
        fix = "rebuild the image (make firmware); the board's control tick must start with the ADC's GO and end with its PORTC write"
        symbols = {n: int(a, 16) for n, a in _MAP_CODE_SYMBOL.findall(map_path.read_text("latin-1"))}
        if "END_OF_INTERRUPT" not in symbols:
            raise PicUnavailable(f"{map_path} has no END_OF_INTERRUPT: cannot find the ISR's RETFIE", fix)
        go, portc = [], []
        for line in lst.read_text("latin-1").splitlines():
            m = _LST_LINE.match(line)
            if not m:
                continue
            addr, op, arg = int(m.group(1), 16), m.group(2).upper(), m.group(3)
            if op == "BSF" and arg == "_ADCON0,2":
                go.append(addr)
            elif op == "MOVWF" and arg == "_PORTC":
                portc.append(addr)
        if not portc or not [g for g in go if g < portc[-1]]:
            raise PicUnavailable(f"no ADC GO before a PORTC write in {lst}", fix)
        return cls(0x0004, symbols["END_OF_INTERRUPT"], max(g for g in go if g < portc[-1]), portc[-1])


# --- RAM by symbol ------------------------------------------------------------------------

# params_t's bytes on the PIC: SDCC adds no padding, while the ctypes mirror (like gcc) pads the
# struct to its 16-bit alignment (16 bytes for 15 with an odd count of 8-bit fields), so the
# EEPROM block and the RAM read take the fields' bytes alone (docs/pic.md, "EEPROM").
PARAMS_BYTES = sum(s.size_bytes for s in PARAMS)

_C_SIZES = {"uint8_t": 1, "int8_t": 1, "uint16_t": 2, "int16_t": 2, "uint32_t": 4,
            "int32_t": 4, "params_t": PARAMS_BYTES}
_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_DEFINE = re.compile(r"^\s*#define\s+(\w+)\s+\(?\s*(\d+)u?\s*\)?\s*(?:/\*.*)?$", re.M)
_STRUCT = re.compile(r"\bstatic\s+struct\s*\{(?P<body>[^{}]*)\}\s*(?P<name>\w+)\s*;")
_FIELD = re.compile(r"^(?:volatile\s+)?(?P<type>\w+)\s+(?P<name>\w+)\s*(?:\[\s*(?P<n>\w+)\s*\])?$")
_MAP_SECTION = re.compile(r"^\s*(\S+)\s+udata\s+0x([0-9a-fA-F]+)\s+data\s+0x([0-9a-fA-F]+)\s*$", re.M)
_MAP_SYMBOL = re.compile(r"^\s*(\w+)\s+0x([0-9a-fA-F]+)\s+data\s+(static|extern)\s+(\S+)\s*$", re.M)


@dataclass(frozen=True)
class RamField:
    address: int
    size: int       # bytes per element
    count: int      # elements (1 for a scalar)


def _struct_layouts(sources: list[Path], defines: dict[str, int]) -> dict[tuple[str, str], dict]:
    """(source stem, variable) -> {field: (offset, size, count)} of every `static struct {...}
    name;` in the sources, packed (SDCC pic14 pads nothing)."""
    out: dict[tuple[str, str], dict] = {}
    for src in sources:
        text = _COMMENT.sub(" ", src.read_text(encoding="utf-8"))
        for m in _STRUCT.finditer(text):
            fields, offset = {}, 0
            for decl in (d.strip() for d in m.group("body").split(";")):
                if not decl:
                    continue
                f = _FIELD.match(" ".join(decl.split()))
                if not f or f.group("type") not in _C_SIZES:
                    fields = None
                    break
                n = f.group("n")
                count = 1 if n is None else int(n) if n.isdigit() else defines.get(n, -1)
                if count < 1:
                    fields = None
                    break
                size = _C_SIZES[f.group("type")]
                fields[f.group("name")] = (offset, size, count)
                offset += size * count
            if fields is not None:
                fields["__size__"] = (offset, 0, 0)
                out[(src.stem, m.group("name"))] = fields
    return out


def hex_program_words(hex_path: Path) -> dict[int, int]:
    """Program memory words of an Intel hex image (PIC16: byte address = 2 x word address,
    words little-endian), below the configuration word's 0x2000."""
    words: dict[int, int] = {}
    base = 0
    for line in hex_path.read_text("latin-1").split():
        if not line.startswith(":"):
            continue
        raw = bytes.fromhex(line[1:])
        count, addr, kind, data = raw[0], (raw[1] << 8) | raw[2], raw[3], raw[4:4 + raw[0]]
        if kind == 4:
            base = ((data[0] << 8) | data[1]) << 16
        elif kind == 0:
            for i in range(0, count - 1, 2):
                word_addr = (base + addr + i) // 2
                if word_addr < 0x2000:
                    words[word_addr] = data[i] | (data[i + 1] << 8)
    return words


class RamMap:
    """Addresses of the firmware's variables in the linked image: `ram["ctl.state"]`."""

    def __init__(self, map_path: Path, source_dirs: tuple[Path, ...] = SOURCE_DIRS) -> None:
        text = map_path.read_text(encoding="latin-1")
        sections = {int(a, 16): int(s, 16) for _, a, s in _MAP_SECTION.findall(text)}
        symbols: dict[str, tuple[int, str]] = {}
        for name, addr, _, asm in _MAP_SYMBOL.findall(text):
            symbols[name] = (int(addr, 16), Path(asm).stem)
        sources = [p for d in source_dirs for p in sorted(d.glob("*.c"))]
        defines: dict[str, int] = {}
        for d in source_dirs:
            for h in sorted(d.glob("*.h")):
                defines.update({k: int(v) for k, v in _DEFINE.findall(h.read_text(encoding="utf-8"))})
        # counts made by signals.h's X-macro lists (#define VALVE_COUNT (0u SIGNALS_VALVES(...)))
        defines.setdefault("VALVE_COUNT", len(VALVES))
        defines.setdefault("INPUT_COUNT", len(INPUTS))
        self._layouts = _struct_layouts(sources, defines)
        self._symbols, self._sections, self._map = symbols, sections, map_path

    def __getitem__(self, path: str) -> RamField:
        var, _, field = path.partition(".")
        sym = self._symbols.get("_" + var)
        fix = ("rebuild the image (make firmware); if the firmware's static state was renamed, "
               "update the names binding/pic.py reads")
        if sym is None:
            raise PicUnavailable(f"{self._map} has no RAM symbol _{var}", fix)
        address, asm = sym
        if not field:
            size = _C_SIZES.get("params_t") if var == "params_active" else 1
            return RamField(address, size or 1, 1)
        stem = asm[4:] if asm.startswith("bsp_") else asm[3:] if asm.startswith("hx_") else asm
        layout = self._layouts.get((stem, var))
        if layout is None or field not in layout:
            raise PicUnavailable(f"no field {var}.{field} in a `static struct {{...}} {var};` of "
                                 f"{stem}.c", fix)
        struct_size = layout["__size__"][0]
        if self._sections.get(address) != struct_size:
            raise PicUnavailable(
                f"{var} is {struct_size} bytes in {stem}.c but the image's section at "
                f"{address:#x} is {self._sections.get(address)} bytes: the source changed "
                "since the image was built", "rebuild the image: make firmware")
        offset, size, count = layout[field]
        return RamField(address + offset, size, count)


# --- the shim -----------------------------------------------------------------------------

_loaded: dict[str, object] = {}   # the one processor of this process: its library and .cod


def _declare(lib: C.CDLL) -> None:
    u8p, u32, u64 = C.POINTER(C.c_uint8), C.c_uint32, C.c_uint64
    sig = {
        "pil_api_version": ([], u32),
        "pil_gpsim_version": ([], C.c_char_p),
        "pil_error": ([], C.c_char_p),
        "pil_messages": ([], C.c_char_p),
        "pil_load": ([C.c_char_p], C.c_int),
        "pil_set_status_addresses": ([u32, u32, u32], None),
        "pil_reset": ([u32, u32, u32, u32], None),
        "pil_reset_ok": ([], C.c_int),
        "pil_period_start": ([], u64),
        "pil_cycles": ([], u64),
        "pil_eeprom_write": ([C.c_void_p, u32, u32], None),
        "pil_read_ram": ([u32], u32),
        "pil_write_ram": ([u32, u32], None),
        "pil_run": ([u32], None),
        "pil_program_word": ([u32], u32),
        "pil_status": ([], u32),
        "pil_set_overrun_address": ([u32], None),
        "pil_overruns": ([], u32),
        "pil_step_pins": ([C.c_void_p, u32, u32, u32], u32),
        "pil_read_uart": ([u8p, u32], u32),
        "pil_uart_framing_errors": ([], u32),
        "pil_profile": ([u32, u32, u32, u32], C.c_int),
        "pil_profile_clear": ([], None),
        "pil_clock": ([C.c_int], None),
        "pil_clock_read": ([C.c_void_p], None),
        "pil_profile_hist": ([u32, C.c_void_p, u32, C.c_void_p], u32),
    }
    for name, (argtypes, restype) in sig.items():
        try:
            fn = getattr(lib, name)
        except AttributeError:
            raise PicUnavailable(f"{lib._name} has no function {name}", "rebuild it: make pil") from None
        fn.argtypes, fn.restype = argtypes, restype


def installed_gpsim_version() -> str | None:
    """The installed gpsim package's version (Debian), or None if it cannot be asked."""
    try:
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "gpsim"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _open_shim(library: Path) -> C.CDLL:
    if not library.is_file():
        raise PicUnavailable(f"the processor-in-the-loop shim {library} is not built",
                             "run: make pil   (it installs gpsim-dev when run as root)")
    try:
        lib = C.CDLL(str(library))
    except OSError as err:
        raise PicUnavailable(f"cannot load {library}: {err}",
                             "install gpsim and rebuild the shim: make pil") from None
    _declare(lib)
    if lib.pil_api_version() != PIL_API_VERSION:
        raise PicUnavailable(f"{library} has API version {lib.pil_api_version()}, "
                             f"binding/pic.py expects {PIL_API_VERSION}", "rebuild it: make pil")
    built = lib.pil_gpsim_version().decode()
    if not built.startswith(GPSIM_PINNED + "."):
        raise PicUnavailable(f"the shim was built against gpsim {built}; it supports gpsim "
                             f"{GPSIM_PINNED} only", f"install gpsim {GPSIM_PINNED} and run: make pil")
    installed = installed_gpsim_version()
    if installed is not None and installed != built:
        raise PicUnavailable(f"gpsim {installed} is installed but the shim was built against "
                             f"gpsim {built}", "rebuild the shim against it: make pil (gpsim "
                             f"{GPSIM_PINNED} only)")
    return lib


def check_available(build_dir: str | Path = PIC_BUILD_DIR,
                    library: str | Path = PIL_LIBRARY_PATH) -> C.CDLL:
    """Raise PicUnavailable (a UserError naming the fix) unless a PicFirmware can be made:
    the image, its map and the shim built, the shim matching the installed gpsim. Returns the
    shim; loads no processor (a study checks this before it starts its worker processes)."""
    for path in (Path(build_dir) / "maxloop.cod", Path(build_dir) / "maxloop.map"):
        if not path.is_file():
            raise PicUnavailable(f"no PIC image at {path}", "build it: make firmware")
    return _open_shim(Path(library))


class PicFirmware(StatusWord):
    """The PIC16F877 image in gpsim, driven like `binding.firmware.Firmware`."""

    target = "pic"

    def __init__(self, build_dir: str | Path = PIC_BUILD_DIR,
                 library: str | Path = PIL_LIBRARY_PATH) -> None:
        build_dir = Path(build_dir)
        cod, map_path = build_dir / "maxloop.cod", build_dir / "maxloop.map"
        lib = check_available(build_dir, library)
        self.ram = RamMap(map_path)
        # The firmware's own rules (ranges, checksum, tick rates, version) from its host build:
        # the same C source.
        self._host = Firmware()
        self.fast_tick_hz: int = self._host.fast_tick_hz
        self.control_tick_hz: int = self._host.control_tick_hz
        self.firmware_version: int = self._host.firmware_version
        self.default_params = self._host.default_params
        self.param_limits = self._host.param_limits
        self.ticks_per_control = self.fast_tick_hz // self.control_tick_hz
        self.tick_tcy = TCY_HZ // self.fast_tick_hz
        key = str(cod.resolve())
        cod_bytes = cod.stat().st_size
        if cod_bytes < 1024 or cod_bytes % COD_BLOCK_BYTES:
            # gpsim reads past the end of a cut .cod (seen: a hang, or a program of garbage)
            raise PicUnavailable(f"{cod} is damaged: {cod_bytes} bytes, not whole "
                                 f"{COD_BLOCK_BYTES}-byte blocks", "rebuild the image: make firmware")
        if not _loaded:
            if lib.pil_load(key.encode()) != 0:
                raise PicUnavailable(lib.pil_error().decode(errors="replace").strip(),
                                     "rebuild the image (make firmware) and the shim (make pil)")
            # gpsim accepts a damaged .cod without a word: the program it loaded must be the
            # image a programmer gets (the .hex of the same build). A refused one stays
            # loaded (no unload): this process can run no other.
            hex_path = build_dir / "maxloop.hex"
            if hex_path.is_file():
                words = hex_program_words(hex_path)
                bad = [a for a, w in words.items() if lib.pil_program_word(a) != w]
                if not words or bad:
                    _loaded.update(cod=key, lib=lib, refused=True)
                    raise PicUnavailable(
                        f"the program gpsim loaded from {cod} is not the image in {hex_path} "
                        f"({len(bad)} of {len(words)} words differ): the .cod is damaged or stale",
                        "rebuild the image: make firmware")
            _loaded.update(cod=key, lib=lib)
        elif _loaded.get("refused"):
            raise PicUnavailable(f"this process loaded a damaged image ({_loaded['cod']})",
                                 "rebuild the image (make firmware) and start a new process")
        elif _loaded["cod"] != key:
            raise PicUnavailable(f"this process already runs {_loaded['cod']} in gpsim (one "
                                 "processor per process, no unload)",
                                 "run the other image in another process")
        self._lib = lib
        self._build_dir = build_dir
        self._fields = {name: self.ram[name] for name in (
            "ctl.state", "ctl.fault", "ctl.step_count", "app.tick_ms",
            "app.fast_div", "vlv.switch_ons", "sw.raw", "sw.level", "enc.lo", "enc.hi",
            "enc.errors", "tel.flags", "prm.flags", "app.overruns", "params_active")}
        lib.pil_set_status_addresses(self._fields["ctl.state"].address,
                                     self._fields["ctl.fault"].address, 0)
        lib.pil_set_overrun_address(self._fields["app.overruns"].address)
        self._stored: FirmwareParams | None = self.default_params
        self._rx = (C.c_uint8 * 4096)()
        self._status = 0
        self.step_pins_raw = lib.pil_step_pins
        self.reset()

    # -- reset and parameters --

    def reset(self, *, eeprom_blank: bool = False, stored: FirmwareParams | None = None,
              encoder_pins: int = 0) -> None:
        """Power-on reset with the stored parameter block in the data EEPROM (a blank chip:
        all 0xFF, the defaults and flag bit 1), then power-up until period 1 (see the module
        docstring). `stored` replaces the stored block first (an out-of-range block is
        written as it is and refused by the firmware at start-up)."""
        if not 0 <= int(encoder_pins) <= 255:
            raise ValueError(f"encoder_pins must be a byte 0..255, got {encoder_pins}")
        if stored is not None:
            self._stored = stored
        data = bytes([0xFF]) * EEPROM_BYTES if eeprom_blank else self.eeprom_block(self._stored)
        self.write_eeprom(data)
        self._lib.pil_reset(int(encoder_pins), self.tick_tcy, self.ticks_per_control, LEAD_TCY)
        if not self._lib.pil_reset_ok():
            raise PicUnavailable("the PIC in gpsim took no timer interrupt within 100 ms of a reset",
                                 "rebuild the image and the shim (make firmware pil) and run make "
                                 "test; the shim's reset is described in docs/pic.md")
        self._status = self._lib.pil_status()

    def eeprom_block(self, params: FirmwareParams | None) -> bytes:
        """The EEPROM bytes of a parameter block (params_t in struct order, then its
        CRC-16/CCITT-FALSE low byte first: docs/pic.md)."""
        assert params is not None
        body = bytes(params._to_c())[:PARAMS_BYTES]
        return body + self._host.params_checksum(params).to_bytes(2, "little")

    def write_eeprom(self, data: bytes, start: int = 0) -> None:
        """Write data EEPROM bytes (the firmware reads its block at the next reset)."""
        if start < 0 or start + len(data) > EEPROM_BYTES:
            raise ValueError(f"EEPROM bytes {start}..{start + len(data) - 1} outside 0..255")
        buf = (C.c_uint8 * len(data)).from_buffer_copy(data)
        self._lib.pil_eeprom_write(buf, len(data), start)

    def set_params(self, params: FirmwareParams | None = None, **changes: int) -> FirmwareParams:
        """Store a parameter block for the next `reset()` (the PIC reads its EEPROM only at
        reset). Values are checked by the firmware's own rules first: an out-of-range one
        raises `ParameterRefused` and nothing is stored."""
        base = params if params is not None else (self._stored or self.default_params)
        try:
            new = dataclasses.replace(base, **changes)
        except TypeError as err:
            raise ValueError(f"unknown firmware parameter: {err}") from None
        self._host.reset()
        self._host.set_params(new)          # raises ParameterRefused on a bad value
        self._stored = new
        return new

    @property
    def params(self) -> FirmwareParams:
        """The parameters the PIC runs on (params_active in its RAM)."""
        f = self._fields["params_active"]
        raw = bytes(self._lib.pil_read_ram(f.address + i) for i in range(PARAMS_BYTES))
        raw += bytes(C.sizeof(_Params) - PARAMS_BYTES)       # the mirror's tail padding
        return FirmwareParams._from_c(_Params.from_buffer_copy(raw))

    # -- running and outputs --

    def refresh_status(self) -> None:
        self._status = self._lib.pil_status()

    @property
    def flags(self) -> int:
        """The flags byte as telemetry_flags() makes it: the parameters' and telemetry's own
        (which holds what others raised: the scheduler's FLAG_CONTROL_OVERRUN); the shim's
        status word has no room for two bytes."""
        return self._read("prm.flags") | self._read("tel.flags")

    @property
    def cycles(self) -> int:
        """gpsim's cycle counter (instruction cycles since it was loaded)."""
        return int(self._lib.pil_cycles())

    def _read(self, name: str, index: int = 0) -> int:
        f = self._fields[name]
        base = f.address + index * f.size
        return sum(self._lib.pil_read_ram(base + i) << (8 * i) for i in range(f.size))

    def outputs(self) -> Outputs:
        tick_ms = self._read("app.tick_ms")
        counts = []
        for i in range(4):
            c = self._read("enc.lo", i) | (self._read("enc.hi", i) << 8)
            counts.append(c - 0x10000 if c & 0x8000 else c)
        status = self._lib.pil_status()
        return Outputs(
            tick_ms=tick_ms,
            fast_ticks=tick_ms * self.ticks_per_control + self._read("app.fast_div"),
            valves=status & 0xFF,
            state=State(self._read("ctl.state")),
            fault=Fault(self._read("ctl.fault")),
            flags=self.flags,
            # switches_inputs_byte(): the debounced level and the raw OUTER/INNER copies
            inputs=self._read("sw.level") | ((self._read("sw.raw") & (IN_OUTER | IN_INNER))
                                             * (IN_OUTER_RAW // IN_OUTER)),
            step_count=self._read("ctl.step_count"),
            encoder_counts=tuple(counts),  # type: ignore[arg-type]
            encoder_errors=tuple(self._read("enc.errors", i) for i in range(4)),  # type: ignore[arg-type]
            valve_switch_ons=tuple(self._read("vlv.switch_ons", i) for i in range(4)),  # type: ignore[arg-type]
            uart_queued=0,
            uart_rx_dropped=0,
            ram_bytes=0,
        )

    @property
    def step_count(self) -> int:
        return self._read("ctl.step_count")

    @property
    def tick_ms(self) -> int:
        return self._read("app.tick_ms")

    @property
    def overruns(self) -> int:
        """Control ticks that ended after the next one was due (saturating at 255); the
        first one raises telemetry flag bit 3 and stops the watchdog being fed."""
        return self._read("app.overruns")

    def read_uart(self) -> bytes:
        """The bytes decoded from RC6/TX since the last call (those whose stop bit is past)."""
        chunks = []
        while True:
            n = self._lib.pil_read_uart(self._rx, len(self._rx))
            chunks.append(bytes(self._rx[:n]))
            if n < len(self._rx):
                return b"".join(chunks)

    @property
    def uart_framing_errors(self) -> int:
        return int(self._lib.pil_uart_framing_errors())

    def messages(self) -> str:
        """What gpsim reported since the last call (e.g. "Reset on Watch Dog Timer expire")."""
        return self._lib.pil_messages().decode(errors="replace")

    def clock(self, on: bool = True, cpu: bool = False) -> None:
        """Count the time of each step call and of gpsim's run inside it (make bench): by the
        wall clock, or with `cpu` by this thread's CPU clock."""
        self._lib.pil_clock((2 if cpu else 1) if on else 0)

    def clock_read(self) -> tuple[int, float, float]:
        """(step calls, seconds inside the calls, seconds of those inside gpsim's run), by
        the clock `clock` chose."""
        out = (C.c_uint64 * 3)()
        self._lib.pil_clock_read(out)
        return int(out[0]), out[1] * 1e-9, out[2] * 1e-9

    def call_overhead_s(self, calls: int = 100_000) -> float:
        """Seconds a ctypes call into the shim costs (a call that does nearly nothing)."""
        import time
        fn = self._lib.pil_status
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        return (time.perf_counter() - t0) / calls

    # -- timing under the real load --

    def start_timing(self) -> TimingMarks:
        """Count the cycles of every interrupt and control tick from now on (docs/pic.md,
        "Timing under the real load"); `timing()` reads them."""
        marks = TimingMarks.of(self._build_dir)
        if self._lib.pil_profile(marks.isr_vector, marks.isr_retfie, marks.tick_go,
                                 marks.tick_portc) != 0:
            raise PicUnavailable(self._lib.pil_error().decode(errors="replace"),
                                 "rebuild the image and the shim: make firmware pil")
        self._lib.pil_profile_clear()
        return marks

    @property
    def overruns_since_power_on(self) -> int:
        """Control ticks that overran their millisecond since the last `reset()`, the
        watchdog's resets included (the firmware's own count, app.overruns, starts again at
        each of them: the shim adds them up after every period)."""
        return int(self._lib.pil_overruns())

    def timing(self) -> dict[str, dict]:
        """{"isr", "control_tick", "busy_per_period", "response"}: count, worst, mean (cycles)
        and the histogram as {cycles: count}; "response" is each control tick from its
        release (the interrupt that made it due) to its PORTC write. Also "overruns": the
        control ticks that overran (`overruns_since_power_on`)."""
        out: dict = {}
        for which, name in enumerate(("isr", "control_tick", "busy_per_period", "response")):
            bins = (C.c_uint32 * HIST_BINS)()
            stats = (C.c_uint32 * 3)()
            self._lib.pil_profile_hist(which, bins, HIST_BINS, stats)
            hist = {i: int(n) for i, n in enumerate(bins) if n}
            out[name] = {"count": int(stats[0]), "worst": int(stats[1]), "mean": int(stats[2]),
                         "histogram": hist}
        out["overruns"] = self.overruns_since_power_on
        return out


def build_bounds(build_dir: Path = PIC_BUILD_DIR) -> dict[str, int]:
    """The image's bounds from its build's report (resources.json, docs/pic.md "Bounds"), by
    the names of `PicFirmware.timing()`: "isr" (the path bound) and "response" (the control
    tick's response-time bound from the path-bounded work at the rated encoder speed); {}
    when the report has none."""
    import json
    try:
        rep = json.loads((Path(build_dir) / "resources.json").read_text())
    except (OSError, ValueError):
        return {}
    out = {}
    if "isr_cycles_bound" in rep:
        out["isr"] = int(rep["isr_cycles_bound"])
    rated = rep.get("control_response_cycles", {}).get(str(rep.get("rated_edges_every_fast_ticks")))
    if rated:
        out["response"] = int(rated["bound"])
    return out


TARGETS = ("host", "pic")


_shared: list[PicFirmware] = []


def firmware_for(target: str, library: str | None = None) -> Firmware | PicFirmware:
    """The firmware build a walk runs on: "host" (a new instance of the host library, or of
    `library`: --firmware-lib / --firmware-rev) or "pic" (the image in gpsim: this process's
    one PicFirmware, its stored parameters back at the defaults, as a new chip's would be)."""
    if target == "host":
        return Firmware(library=library) if library is not None else Firmware()
    if library is not None:
        raise UserError("--firmware-lib/--firmware-rev build a host library; --target pic runs "
                        "the PIC image", "give one of them")
    if target == "pic":
        if not _shared:
            # MAXLOOP_PIC_BUILD: another image's build directory (a test image, docs/pic.md)
            import os
            _shared.append(PicFirmware(os.environ.get("MAXLOOP_PIC_BUILD", PIC_BUILD_DIR)))
        fw = _shared[0]
        fw.set_params(fw.default_params)
        return fw
    raise UserError(f"no firmware target {target!r}", "use --target host or --target pic")
