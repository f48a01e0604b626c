"""ctypes binding of the host firmware library (`maxloop/firmware/libmaxloop.so`).

The C API is `firmware/bsp/host/maxloop_host.h`. Every function gets `argtypes` and `restype`,
and the structure mirrors are checked field by field against the library's own
`sizeof`/`offsetof` when it is loaded, so a stale library is a clear error rather than memory
corruption; a library older than its sources is refused (core/stale.py) when it is the
package's own or one of the checkout's build/, with the command that rebuilds it.

The firmware parameters are not written here: `FirmwareParams` (its fields, in params_t order)
and its defaults and ranges are built from the table the library exports
(`ml_param_count`/`ml_param_info`, made from `firmware/src/params_list.h`), once per process
from the first library loaded; every later library must export the same table. The signal
bits are `binding/signals.py`, checked against the library's own list (`ml_signal`) at every
load. Either mismatch is a `LibraryMismatch`.

    from maxloop.firmware.firmware import Firmware
    fw = Firmware()
    fw.set_inputs(outer=False, inner=True, start=True)
    fw.run(10_000)                  # one second of fast ticks
    fw.state, fw.valves, fw.read_uart()

The library holds one firmware (its state is static, as on the chip). A second `Firmware`
created while another is alive loads a private copy of the library file, so instances never
share state.
"""
from __future__ import annotations

import ctypes as C
import dataclasses
import enum
import os
import shutil
import tempfile
import threading
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from maxloop.firmware import signals
# The signal bits (docs/architecture.md "Signals"), re-exported here under their usual names.
from maxloop.firmware.signals import (  # noqa: F401
    FLAG_CONTROL_OVERRUN,
    FLAG_PARAM_DEFAULTS,
    FLAG_PARAM_REFUSED,
    FLAG_UART_OVERFLOW,
    IN_INNER,
    IN_OUTER,
    IN_START,
    VALVE_BACK,
    VALVE_FRONT,
    VALVE_LATCH_INNER,
    VALVE_LATCH_OUTER,
    VALVE_NAMES,
)
from maxloop.core.errors import UserError
from maxloop.core.paths import build_dir, package_file
from maxloop.core.stale import refuse_stale

# the package's library (meson.build; in an editable install its build in .venv/meson/), and
# the Makefile's ASan/UBSan build of the same sources. MAXLOOP_FW_SANITIZED=1 (`make
# test-sanitized`, with the sanitizers' runtime preloaded) makes the ASan/UBSan build the
# default library of the process.
PACKAGE_LIBRARY_PATH = package_file("maxloop.firmware", "libmaxloop.so")
SANITIZED_LIBRARY_PATH = build_dir() / "host" / "libmaxloop_san.so"
LIBRARY_PATH = (SANITIZED_LIBRARY_PATH if os.environ.get("MAXLOOP_FW_SANITIZED") == "1"
                else PACKAGE_LIBRARY_PATH)

API_VERSION = 2


class State(enum.IntEnum):
    """Controller state codes (telemetry byte 22); names checked against the library."""

    IDLE = 0
    LAUNCH = 1
    INNER_STANCE = 2
    OUTER_STANCE = 3
    FAULT = 4


class Fault(enum.IntEnum):
    """Fault codes (telemetry byte 23); names checked against the library."""

    NONE = 0
    NO_HEEL_STRIKE = 1
    SWITCHES_STUCK = 2
    CHATTER = 3


class _Outputs(C.Structure):
    _fields_ = [
        ("tick_ms", C.c_uint32),
        ("fast_ticks", C.c_uint32),
        ("uart_rx_dropped", C.c_uint32),
        ("encoder_counts", C.c_int16 * 4),
        ("step_count", C.c_uint16),
        ("ram_bytes", C.c_uint16),
        ("encoder_errors", C.c_uint8 * 4),
        ("valve_switch_ons", C.c_uint8 * 4),
        ("valves", C.c_uint8),
        ("state", C.c_uint8),
        ("fault", C.c_uint8),
        ("flags", C.c_uint8),
        ("inputs", C.c_uint8),
        ("uart_queued", C.c_uint8),
        ("reserved", C.c_uint8 * 2),
    ]


class _ParamInfo(C.Structure):
    """ml_param_info_t: one entry of the library's parameter table."""

    _fields_ = [
        ("name", C.c_char_p),
        ("unit", C.c_char_p),
        ("default_value", C.c_uint32),
        ("min_value", C.c_uint32),
        ("max_value", C.c_uint32),
        ("offset_bytes", C.c_uint16),
        ("size_bytes", C.c_uint8),
        ("power_of_two", C.c_uint8),
    ]


_PARAMS_ID, _PARAM_INFO_ID = 1, 2     # struct ids in the C API (ML_STRUCT_*)
_C_UINT = {1: C.c_uint8, 2: C.c_uint16}


@dataclass(frozen=True)
class ParamSpec:
    """One firmware parameter as the library's table gives it (times in 1 ms control ticks)."""

    name: str
    default: int
    low: int               # inclusive range
    high: int
    unit: str
    size_bytes: int        # 1 or 2: uint8_t or uint16_t
    power_of_two: bool     # the value must also be a power of two
    offset_bytes: int      # in params_t (= in the PIC's EEPROM block)


@dataclass(frozen=True)
class _ParamModel:
    """What the parameter table makes: the specs, the params_t mirror, FirmwareParams."""

    specs: tuple[ParamSpec, ...]
    c_struct: type[C.Structure]
    cls: type


def _build_model(specs: tuple[ParamSpec, ...]) -> _ParamModel:
    c_struct = type("_Params", (C.Structure,), {
        "_fields_": [(s.name, _C_UINT[s.size_bytes]) for s in specs],
        "__module__": __name__,
    })
    names = tuple(s.name for s in specs)

    def _to_c(self: Any) -> C.Structure:
        return c_struct(*(getattr(self, n) for n in names))

    def _from_c(cls: type, p: C.Structure) -> Any:
        return cls(*(getattr(p, n) for n in names))

    cls = dataclasses.make_dataclass(
        "FirmwareParams", [(n, int) for n in names], frozen=True,
        namespace={"_to_c": _to_c, "_from_c": classmethod(_from_c)})
    cls.__module__ = __name__
    cls.__doc__ = ("The firmware's tunable parameters (params_t, fields in struct order); all "
                   "times in 1 ms control ticks. Built from the library's parameter table.")
    return _ParamModel(specs, c_struct, cls)


_model_lock = threading.Lock()
_model: _ParamModel | None = None     # the process's parameter model: from the first library


def _shape(specs: tuple[ParamSpec, ...]) -> tuple:
    """What two libraries in one process must share: the fields of params_t (names, sizes,
    offsets, kinds). Defaults and ranges are each library's own (`Firmware.param_specs`): a
    firmware revision that changes a default is what `maxloop compare --firmware-rev` runs."""
    return tuple((s.name, s.size_bytes, s.offset_bytes, s.power_of_two) for s in specs)


def _param_model(lib: C.CDLL | None = None) -> _ParamModel:
    """The process's parameter model; built from `lib`'s table (or, with no library yet, the
    default library's) the first time, and `lib`'s table checked against it afterwards."""
    global _model
    with _model_lock:
        if lib is None:
            if _model is not None:
                return _model
            if not LIBRARY_PATH.is_file():
                raise UserError(f"firmware library {LIBRARY_PATH} is not built "
                                "(the firmware parameters come from it)", "run: make lib")
            try:
                lib = C.CDLL(str(LIBRARY_PATH))   # only its constant table is read
            except OSError as err:
                raise UserError(f"cannot load {LIBRARY_PATH}: {err}", "run: make lib") from None
            refuse_stale(lib, LIBRARY_PATH, "firmware")
        specs = _read_param_table(lib)
        if _model is None:
            _model = _build_model(specs)
        elif _shape(specs) != _shape(_model.specs):
            theirs = {s.name: s for s in specs}
            diff = [f"{s.name}: {s} here, {theirs.get(s.name)} in {lib._name}"
                    for s in _model.specs if theirs.get(s.name) != s]
            diff += [f"{n} only in {lib._name}" for n in theirs if n not in
                     {s.name for s in _model.specs}]
            raise LibraryMismatch(
                f"{lib._name} has another parameter list than the library this process "
                f"loaded first ({'; '.join(diff)})",
                "rebuild every library from the same firmware/src/params_list.h: make lib")
        return _model


def _read_param_table(lib: C.CDLL) -> tuple[ParamSpec, ...]:
    fix = "rebuild the library: make lib"
    for name, argtypes, restype in (
        ("ml_struct_size", [C.c_uint32], C.c_uint32),
        ("ml_field_offset", [C.c_uint32, C.c_uint32], C.c_int32),
        ("ml_param_count", [], C.c_uint32),
        ("ml_param_info", [C.c_uint32, C.POINTER(_ParamInfo)], C.c_int32),
    ):
        try:
            fn = getattr(lib, name)
        except AttributeError:
            raise LibraryMismatch(f"{lib._name} has no function {name}", fix) from None
        fn.argtypes, fn.restype = argtypes, restype
    _check_struct(lib, _ParamInfo, _PARAM_INFO_ID, "ml_param_info_t")
    specs = []
    for i in range(lib.ml_param_count()):
        info = _ParamInfo()
        if lib.ml_param_info(i, C.byref(info)) != 0:
            raise LibraryMismatch(f"{lib._name}: parameter {i} of {lib.ml_param_count()} "
                                  "has no entry", fix)
        if info.size_bytes not in _C_UINT:
            raise LibraryMismatch(f"{lib._name}: parameter {info.name!r} is "
                                  f"{info.size_bytes} bytes; the binding knows 1 and 2", fix)
        specs.append(ParamSpec(
            name=info.name.decode(), default=info.default_value, low=info.min_value,
            high=info.max_value, unit=info.unit.decode(), size_bytes=info.size_bytes,
            power_of_two=bool(info.power_of_two), offset_bytes=info.offset_bytes))
    if lib.ml_param_info(len(specs), C.byref(_ParamInfo())) != -1:
        raise LibraryMismatch(f"{lib._name} has more parameters than ml_param_count says", fix)
    return tuple(specs)


def _struct_ids() -> dict[type[C.Structure], tuple[int, str]]:
    """mirror -> (struct id in the C API, C type name)."""
    ids = globals().get("_STRUCT_IDS")   # as a test may set it
    if ids is not None:
        return ids
    return {_Outputs: (0, "ml_outputs_t"), _param_model().c_struct: (_PARAMS_ID, "params_t"),
            _ParamInfo: (_PARAM_INFO_ID, "ml_param_info_t")}


def __getattr__(name: str) -> Any:
    """FirmwareParams, its ctypes mirror _Params, PARAMS (the specs) and _STRUCT_IDS exist once
    a library's parameter table has been read (the default library's, if none was loaded)."""
    if name == "FirmwareParams":
        return _param_model().cls
    if name == "_Params":
        return _param_model().c_struct
    if name == "PARAMS":
        return _param_model().specs
    if name == "_STRUCT_IDS":
        return _struct_ids()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class Outputs:
    """A snapshot of everything the firmware exposes after a run."""

    tick_ms: int
    fast_ticks: int
    valves: int
    state: State
    fault: Fault
    flags: int
    inputs: int
    step_count: int
    encoder_counts: tuple[int, int, int, int]
    encoder_errors: tuple[int, int, int, int]
    valve_switch_ons: tuple[int, int, int, int]
    uart_queued: int
    uart_rx_dropped: int
    ram_bytes: int


class LibraryMismatch(UserError):
    """The shared library does not match this binding (stale build)."""


class ParameterRefused(UserError, ValueError):
    """The firmware refused a parameter block; the active parameters are unchanged."""

    def __init__(self, field: str, value: int, low: int, high: int, extra: str = "") -> None:
        self.field, self.value, self.low, self.high = field, value, low, high
        super().__init__(
            f"firmware parameter {field}={value} is outside its range {low}..{high}{extra}",
            f"choose {field} within {low}..{high}{extra}",
        )


# --- loading ------------------------------------------------------------------------------

# re-entrant: the cyclic garbage collector may run a dead Firmware's finalizer (`_release`) in
# the very thread that holds the lock in `Firmware.__init__` (it ran inside mkdtemp once, and
# a plain Lock deadlocked)
_claims_lock = threading.RLock()
_claimed: set[str] = set()  # library files in use by a live Firmware


def _declare(lib: C.CDLL, params_struct: type[C.Structure]) -> None:
    u8, u32, i32 = C.c_uint8, C.c_uint32, C.c_int32
    pp, po = C.POINTER(params_struct), C.POINTER(_Outputs)
    sig: dict[str, tuple[list[Any], Any]] = {
        "ml_api_version": ([], u32),
        "ml_firmware_version": ([], u8),
        "ml_fast_tick_hz": ([], u32),
        "ml_control_tick_hz": ([], u32),
        "ml_struct_size": ([u32], u32),
        "ml_field_offset": ([u32, u32], i32),
        "ml_state_name": ([u32], C.c_char_p),
        "ml_fault_name": ([u32], C.c_char_p),
        "ml_reset": ([pp, u32], None),
        "ml_set_inputs": ([u32, u32, u32], None),
        "ml_run": ([u32], u32),
        "ml_run_pins": ([C.c_void_p, u32], u32),
        "ml_step_pins": ([C.c_void_p, u32, u32, u32], u32),
        "ml_status": ([], u32),
        "ml_get_outputs": ([po], None),
        "ml_read_uart": ([C.c_void_p, u32], u32),
        "ml_uart_hold": ([u32], None),
        "ml_get_params": ([pp], None),
        "ml_default_params": ([pp], None),
        "ml_param_limits": ([pp, pp], None),
        "ml_set_params": ([pp], u32),
        "ml_params_validate": ([pp], u32),
        "ml_params_checksum": ([pp], u32),
        "ml_signal_count": ([], u32),
        "ml_signal": ([u32, C.POINTER(u32)], C.c_char_p),
    }
    for name, (argtypes, restype) in sig.items():
        try:
            fn = getattr(lib, name)
        except AttributeError:
            raise LibraryMismatch(
                f"{lib._name} has no function {name}", "rebuild it: make lib"
            ) from None
        fn.argtypes = argtypes
        fn.restype = restype


_LAYOUT_FIX = "rebuild the library (make lib) and keep binding/firmware.py in step with maxloop_host.h"


def _check_struct(lib: C.CDLL, struct: type[C.Structure], sid: int, cname: str) -> None:
    size = lib.ml_struct_size(sid)
    if size != C.sizeof(struct):
        raise LibraryMismatch(
            f"{cname} is {size} bytes in the library, {C.sizeof(struct)} in the binding",
            _LAYOUT_FIX,
        )
    for index, (name, _) in enumerate(struct._fields_):
        offset = lib.ml_field_offset(sid, index)
        if offset != getattr(struct, name).offset:
            raise LibraryMismatch(
                f"{cname}.{name} is at offset {offset} in the library, "
                f"{getattr(struct, name).offset} in the binding",
                _LAYOUT_FIX,
            )
    if lib.ml_field_offset(sid, len(struct._fields_)) != -1:
        raise LibraryMismatch(f"{cname} has more fields in the library", _LAYOUT_FIX)


def _check_layout(lib: C.CDLL) -> None:
    fix = _LAYOUT_FIX
    api = lib.ml_api_version()
    if api != API_VERSION:
        raise LibraryMismatch(f"{lib._name} has API version {api}, binding expects {API_VERSION}", fix)
    for struct, (sid, cname) in _struct_ids().items():
        _check_struct(lib, struct, sid, cname)
    for enum_type, name_fn in ((State, lib.ml_state_name), (Fault, lib.ml_fault_name)):
        for member in enum_type:
            c_name = name_fn(member.value).decode()
            if c_name != member.name:
                raise LibraryMismatch(
                    f"{enum_type.__name__} code {member.value} is {c_name} in the library, "
                    f"{member.name} in the binding",
                    fix,
                )
        if name_fn(len(enum_type)).decode() != "?":
            raise LibraryMismatch(f"the library has more {enum_type.__name__} codes", fix)


def _check_signals(lib: C.CDLL) -> None:
    """The library's signal list (firmware/src/signals.h) equals binding/signals.py."""
    theirs: dict[str, int] = {}
    mask = C.c_uint32()
    for i in range(lib.ml_signal_count()):
        name = lib.ml_signal(i, C.byref(mask)).decode()
        theirs[name] = mask.value
    ours = signals.C_NAMES
    if theirs != ours:
        diff = [f"{n} is {theirs[n]:#04x} in the library, {ours[n]:#04x} in Python"
                for n in sorted(set(theirs) & set(ours)) if theirs[n] != ours[n]]
        diff += [f"{n} only in the library" for n in sorted(set(theirs) - set(ours))]
        diff += [f"{n} only in binding/signals.py" for n in sorted(set(ours) - set(theirs))]
        raise LibraryMismatch(
            f"the signal bits of {lib._name} and binding/signals.py differ: {'; '.join(diff)}",
            "make binding/signals.py match firmware/src/signals.h, then rebuild: make lib")


def _release(path: str, private_dir: str | None) -> None:
    with _claims_lock:
        _claimed.discard(path)
    if private_dir is not None:
        shutil.rmtree(private_dir, ignore_errors=True)


# --- the driver ---------------------------------------------------------------------------


class StatusWord:
    """What a firmware build's last status word says (ml_status / pil_status: valves in bits
    0-7, state 8-15, fault 16-23, flags 24-31); `_status` is kept by the build's binding."""

    _status: int

    @property
    def valves(self) -> int:
        """Valve byte: VALVE_FRONT | VALVE_BACK | VALVE_LATCH_OUTER | VALVE_LATCH_INNER."""
        return self._status & 0xFF

    @property
    def state(self) -> State:
        return State((self._status >> 8) & 0xFF)

    @property
    def fault(self) -> Fault:
        return Fault((self._status >> 16) & 0xFF)

    @property
    def flags(self) -> int:
        return (self._status >> 24) & 0xFF


def built_here(path: Path) -> bool:
    """Whether `path` is built from this package's sources: the package's library or one of
    the checkout's build/ (the ones whose staleness can be told; another library, e.g. a
    --firmware-rev build, comes from sources of its own)."""
    real = path.resolve()
    return real == LIBRARY_PATH.resolve() or real.is_relative_to(build_dir().resolve())


class Firmware(StatusWord):
    """One firmware instance on the host board, driven tick by tick.

    Fast ticks run at `fast_tick_hz` (the PIC's timer ISR); every `fast_tick_hz //
    control_tick_hz`-th is followed by one 1 kHz control tick. The parameters a reset
    starts from live in this object (the board's "EEPROM"); `set_params` changes the running
    firmware and, if accepted, that stored block too.

    `step_pins_raw(pins, n, inputs, adc_code) -> status` is the library's `ml_step_pins`
    itself, for a caller's hot path (the co-simulation's once-per-physics-step call): no
    argument checks and no Python wrapper, so no cost beyond the ctypes call. `pins` is any
    buffer of at least `n` encoder pin bytes (`bytes` or a C-contiguous uint8 array), `inputs`
    the IN_* byte, `adc_code` 0..1023; the status word packs valves (bits 0-7), state (8-15),
    fault (16-23) and flags (24-31). It bypasses this object's cached status: call
    `refresh_status()` afterwards before reading `valves`, `state`, `fault` or `flags`.
    """

    def __init__(self, sanitized: bool = False, library: str | os.PathLike[str] | None = None) -> None:
        path = Path(library) if library is not None else (
            SANITIZED_LIBRARY_PATH if sanitized else LIBRARY_PATH
        )
        if not path.is_file():
            raise UserError(f"firmware library {path} is not built", "run: make lib")
        real = str(path.resolve())
        private_dir: str | None = None
        with _claims_lock:
            if real in _claimed:
                # dlopen of the same file shares its static state: use a private copy.
                private_dir = tempfile.mkdtemp(prefix="maxloop-fw-")
                load = str(Path(private_dir) / path.name)
                shutil.copyfile(real, load)
            else:
                load = real
            _claimed.add(load)
        self._finalizer = weakref.finalize(self, _release, load, private_dir)
        try:
            self._lib = C.CDLL(load)
            if built_here(path):
                refuse_stale(self._lib, path, "firmware")
            model = _param_model(self._lib)
            _declare(self._lib, model.c_struct)
            _check_layout(self._lib)
            _check_signals(self._lib)
        except OSError as err:
            self._finalizer()
            hint = " (a sanitized library must be loaded with LD_PRELOAD of libasan/libubsan)" if sanitized else ""
            raise UserError(f"cannot load {path}: {err}{hint}", "run: make lib") from None
        except Exception:
            self._finalizer()
            raise
        self.library_path = path
        self.fast_tick_hz: int = self._lib.ml_fast_tick_hz()
        self.control_tick_hz: int = self._lib.ml_control_tick_hz()
        self.firmware_version: int = self._lib.ml_firmware_version()
        self._params_struct = model.c_struct
        self._params_cls = model.cls
        own = _read_param_table(self._lib)      # this library's defaults and ranges
        self.param_specs: tuple[ParamSpec, ...] = own
        self.default_params = model.cls(*(s.default for s in own))
        self.param_limits: dict[str, tuple[int, int]] = {
            s.name: (s.low, s.high) for s in own
        }
        try:
            self._check_params_against_table()
        except Exception:
            self._finalizer()
            raise
        self._stored: FirmwareParams | None = self.default_params
        self._inputs = 0
        self._pins = 0
        self._adc = 512
        self._status = 0
        self._rx = (C.c_uint8 * 4096)()
        self.step_pins_raw = self._lib.ml_step_pins
        self.reset()

    def _check_params_against_table(self) -> None:
        """The library's defaults and limits functions agree with its table."""
        c = self._params_struct()
        self._lib.ml_default_params(C.byref(c))
        lo, hi = self._params_struct(), self._params_struct()
        self._lib.ml_param_limits(C.byref(lo), C.byref(hi))
        if self._params_cls._from_c(c) != self.default_params or any(
                (getattr(lo, n), getattr(hi, n)) != lim for n, lim in self.param_limits.items()):
            raise LibraryMismatch(
                f"{self.library_path}: ml_default_params/ml_param_limits disagree with its "
                "parameter table", "rebuild the library: make lib")

    # -- reset and inputs --

    def reset(
        self,
        *,
        eeprom_blank: bool = False,
        stored: FirmwareParams | None = None,
        encoder_pins: int = 0,
    ) -> None:
        """Power-on reset from the stored parameter block ("EEPROM").

        `stored` replaces the stored block first (as if written by another firmware: an
        out-of-range block is refused at start-up, flags bit0+bit1, defaults in use);
        `eeprom_blank` models a blank or corrupt EEPROM (defaults, flag bit1);
        `encoder_pins` is the pin byte at power-on, the encoders' zero position.
        Switches open, ADC 512.
        """
        if not 0 <= int(encoder_pins) <= 255:
            raise ValueError(f"encoder_pins must be a byte 0..255, got {encoder_pins}")
        if stored is not None:
            self._stored = stored
        if eeprom_blank:
            self._lib.ml_reset(None, int(encoder_pins))
        else:
            assert self._stored is not None
            c = self._stored._to_c()
            self._lib.ml_reset(C.byref(c), int(encoder_pins))
        self._inputs, self._pins, self._adc = 0, int(encoder_pins), 512
        self._status = self._lib.ml_status()

    def set_inputs(
        self,
        *,
        outer: bool | None = None,
        inner: bool | None = None,
        start: bool | None = None,
        encoder_pins: int | None = None,
        gyro_adc: int | None = None,
    ) -> None:
        """Set switch, button, encoder-pin and ADC inputs; an argument left None is kept."""
        bits = self._inputs
        for value, bit in ((outer, IN_OUTER), (inner, IN_INNER), (start, IN_START)):
            if value is not None:
                bits = (bits | bit) if value else (bits & ~bit)
        if encoder_pins is not None:
            if not 0 <= int(encoder_pins) <= 255:
                raise ValueError(f"encoder_pins must be a byte 0..255, got {encoder_pins}")
            self._pins = int(encoder_pins)
        if gyro_adc is not None:
            if not 0 <= int(gyro_adc) <= 1023:
                raise ValueError(f"gyro_adc must be a 10-bit code 0..1023, got {gyro_adc}")
            self._adc = int(gyro_adc)
        self._inputs = bits
        self._lib.ml_set_inputs(bits, self._pins, self._adc)

    @property
    def inputs(self) -> int:
        """The raw input byte last set (IN_OUTER | IN_INNER | IN_START)."""
        return self._inputs

    # -- running --

    def run(self, ticks: int) -> int:
        """Run `ticks` fast ticks with the current inputs; returns the valves byte."""
        if ticks < 0:
            raise ValueError(f"ticks must be >= 0, got {ticks}")
        while ticks > 0:
            n = min(ticks, 0xFFFF_FFFF)
            self._status = self._lib.ml_run(n)
            ticks -= n
        return self._status & 0xFF

    def run_control_ticks(self, ms: int) -> int:
        """Run `ms` control ticks (ms * fast_tick_hz/control_tick_hz fast ticks)."""
        return self.run(ms * (self.fast_tick_hz // self.control_tick_hz))

    def run_pins(
        self,
        pins: np.ndarray,
        *,
        outer: bool | None = None,
        inner: bool | None = None,
        start: bool | None = None,
        gyro_adc: int | None = None,
    ) -> int:
        """One fast tick per element of `pins` (numpy uint8, encoder pin byte per tick).

        The plant's hot path: one C call runs the whole batch. Switch and ADC inputs given
        here are applied first, in the same call. Returns the valves byte after the batch;
        `valves`, `state` and `fault` are then available without another call.
        """
        if not isinstance(pins, np.ndarray) or pins.dtype != np.uint8 or pins.ndim != 1:
            pins = np.asarray(pins)
            if pins.dtype != np.uint8 or pins.ndim != 1:
                raise TypeError(f"pins must be a 1-D numpy uint8 array, got {pins.dtype} {pins.shape}")
        if not pins.flags.c_contiguous:
            pins = np.ascontiguousarray(pins)
        n = pins.shape[0]
        if outer is None and inner is None and start is None and gyro_adc is None:
            self._status = self._lib.ml_run_pins(pins.ctypes.data, n)
        else:
            bits = self._inputs
            for value, bit in ((outer, IN_OUTER), (inner, IN_INNER), (start, IN_START)):
                if value is not None:
                    bits = (bits | bit) if value else (bits & ~bit)
            if gyro_adc is not None:
                if not 0 <= gyro_adc <= 1023:
                    raise ValueError(f"gyro_adc must be a 10-bit code 0..1023, got {gyro_adc}")
                self._adc = int(gyro_adc)
            self._inputs = bits
            self._status = self._lib.ml_step_pins(pins.ctypes.data, n, bits, self._adc)
        if n:
            self._pins = int(pins[-1])
        return self._status & 0xFF

    # -- outputs --

    def refresh_status(self) -> None:
        """Re-read the status word (`valves`, `state`, `fault`, `flags`) after `step_pins_raw`."""
        self._status = self._lib.ml_status()


    def outputs(self) -> Outputs:
        o = _Outputs()
        self._lib.ml_get_outputs(C.byref(o))
        return Outputs(
            tick_ms=o.tick_ms,
            fast_ticks=o.fast_ticks,
            valves=o.valves,
            state=State(o.state),
            fault=Fault(o.fault),
            flags=o.flags,
            inputs=o.inputs,
            step_count=o.step_count,
            encoder_counts=tuple(o.encoder_counts),  # type: ignore[arg-type]
            encoder_errors=tuple(o.encoder_errors),  # type: ignore[arg-type]
            valve_switch_ons=tuple(o.valve_switch_ons),  # type: ignore[arg-type]
            uart_queued=o.uart_queued,
            uart_rx_dropped=o.uart_rx_dropped,
            ram_bytes=o.ram_bytes,
        )

    @property
    def step_count(self) -> int:
        return self.outputs().step_count

    @property
    def encoder_counts(self) -> tuple[int, int, int, int]:
        return self.outputs().encoder_counts

    @property
    def encoder_errors(self) -> tuple[int, int, int, int]:
        return self.outputs().encoder_errors

    @property
    def tick_ms(self) -> int:
        return self.outputs().tick_ms

    def read_uart(self) -> bytes:
        """All bytes that have fully arrived on the host side of the UART since the last call."""
        chunks = []
        while True:
            n = self._lib.ml_read_uart(self._rx, len(self._rx))
            chunks.append(bytes(self._rx[:n]))
            if n < len(self._rx):
                return b"".join(chunks)

    def hold_uart(self, hold: bool) -> None:
        """Hold the UART transmitter (like a deasserted CTS); for tests of queue overflow."""
        self._lib.ml_uart_hold(1 if hold else 0)

    # -- parameters --

    @property
    def params(self) -> FirmwareParams:
        c = self._params_struct()
        self._lib.ml_get_params(C.byref(c))
        return self._params_cls._from_c(c)

    def set_params(self, params: FirmwareParams | None = None, **changes: int) -> FirmwareParams:
        """Change the running parameters (the current ones with `changes` applied).

        An out-of-range value raises ParameterRefused; the firmware then keeps its parameters
        and raises telemetry flag bit0. Returns the parameters now active.
        """
        base = params if params is not None else self.params
        try:
            new = dataclasses.replace(base, **changes)
        except TypeError as err:
            raise ValueError(f"unknown firmware parameter: {err}") from None
        for name, ctype in self._params_struct._fields_:
            value = getattr(new, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise TypeError(f"{name} must be an integer, got {value!r}")
            if not 0 <= value < 1 << (8 * C.sizeof(ctype)):
                low, high = self.param_limits[name]
                raise ParameterRefused(name, int(value), low, high)
        bad = self._lib.ml_set_params(C.byref(new._to_c()))
        self._status = self._lib.ml_status()
        if bad:
            spec = self.param_specs[bad - 1]
            name, low, high = spec.name, spec.low, spec.high
            extra = ", a power of two" if spec.power_of_two else ""
            raise ParameterRefused(name, int(getattr(new, name)), low, high, extra)
        self._stored = new
        return new

    def params_checksum(self, params: FirmwareParams) -> int:
        """The EEPROM block checksum the PIC stores after the parameters (CRC-16/CCITT-FALSE)."""
        return int(self._lib.ml_params_checksum(C.byref(params._to_c())))

    def params_valid(self, params: FirmwareParams) -> bool:
        return self._lib.ml_params_validate(C.byref(params._to_c())) == 0

    @property
    def ram_bytes(self) -> int:
        """Host sizeof of all firmware/src state (the PIC needs about the same)."""
        return self.outputs().ram_bytes

    def close(self) -> None:
        """Release the library file claim (the mapping itself stays until exit). The object
        is unusable afterwards: a later Firmware may reuse the same library state."""
        self._finalizer()
        self._lib = None  # type: ignore[assignment]
        self.step_pins_raw = None  # type: ignore[assignment]
