"""The engine's library (`maxloop/sim/native/libmaxloop_sim.so`, from sim/native/) and its binding,
read from sim/native/native.h itself: cffi parses the header's declarations (its `#define`
constants, structs and functions), so the `ml_loop` struct's layout is written once, there.
At load the library's own `sizeof(ml_loop)` must be the binding's (a header newer than the
library is then one clear error, not wrong figures).

The struct is the walk's state (native.h): the plant (sim/plant/robot.py) allocates it and
writes its part, the loop (sim/loop/native.py) the rest, and the Python objects read it back
through views.
"""
from __future__ import annotations

import ctypes as C
import os
import re

import cffi

from maxloop.core.errors import UserError
from maxloop.core.paths import build_dir, package_file
from maxloop.core.stale import refuse_stale
from maxloop.sim.plant.blocks import Draws

HEADER = package_file("maxloop.sim", "native", "native.h")
# MAXLOOP_NATIVE_SANITIZED=1: the ASan/UBSan build instead (tests/test_loop_native.py runs
# its walks on it, in a process with the sanitizers' runtime preloaded); else the package's
LIBRARY_PATH = (build_dir() / "sim" / "libmaxloop_sim_san.so"
                if os.environ.get("MAXLOOP_NATIVE_SANITIZED") == "1"
                else package_file("maxloop.sim", "native", "libmaxloop_sim.so"))
EVENT_KINDS = ("fill", "vent", "latch_release", "latch_return")
EVENT_WHICH = ("front", "back", "outer", "inner")
EVENT_CAP = 4096
UART_CAP = 1 << 18


def declarations(header_text: str) -> tuple[str, dict[str, int]]:
    """The header as cffi's `cdef` reads it (comments, the include guard and `#include`s
    dropped, `#define ML_NAME NUMBER` constants kept), and those constants."""
    text = re.sub(r"/\*.*?\*/", "", header_text, flags=re.S)
    keep, constants = [], {}
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("#"):
            m = re.fullmatch(r"#define\s+(ML_\w+)\s+(0x[0-9A-Fa-f]+|\d+)u?", s)
            if m:
                constants[m.group(1)] = int(m.group(2), 0)
                keep.append(f"#define {m.group(1)} {m.group(2)}")
            continue
        keep.append(line)
    return "\n".join(keep), constants


_declared, CONSTANTS = declarations(HEADER.read_text())
ffi = cffi.FFI()
ffi.cdef(_declared)
# why ml_loop_run returned, and the struct's capacities (native.h)
(ML_LIMIT, ML_WATCH, ML_UART, ML_REFILL, ML_INSTANT, ML_ERROR, ML_MAX_TICKS, ML_MAX_PENDING, ML_MAX_FAULTS,
 ML_MAX_LATCH_EDGES) = (
    CONSTANTS[name] for name in ("ML_LIMIT", "ML_WATCH", "ML_UART", "ML_REFILL", "ML_INSTANT", "ML_ERROR",
                                 "ML_MAX_TICKS", "ML_MAX_PENDING", "ML_MAX_FAULTS", "ML_MAX_LATCH_EDGES"))

_library = None


def library():
    """The engine's library (built by `make lib`), checked against the header's layout."""
    global _library
    if _library is None:
        if not LIBRARY_PATH.is_file():
            raise UserError(f"the native loop's library {LIBRARY_PATH} is not built", "run: make lib")
        refuse_stale(C.CDLL(str(LIBRARY_PATH)), LIBRARY_PATH, "engine")   # its source hash (ctypes)
        lib = ffi.dlopen(str(LIBRARY_PATH))
        if lib.ml_loop_size() != ffi.sizeof("ml_loop"):
            raise UserError(f"{LIBRARY_PATH} was built from another sim/native/native.h "
                            f"(its ml_loop is {lib.ml_loop_size()} bytes, the header's "
                            f"{ffi.sizeof('ml_loop')})", "rebuild it: make lib")
        _library = lib
    return _library


ref = ffi.addressof         # a pointer to a part's struct inside the walk's


def new_loop():
    """A zeroed engine struct (an `ml_loop *`, freed with its last reference)."""
    library()
    return ffi.new("ml_loop *")


def address(cdata) -> int:
    """A cdata pointer's address as an int (to hand to another library's binding)."""
    return int(ffi.cast("uintptr_t", cdata))


def set_function(struct, field: str, address_: int) -> None:
    """A function-pointer field of a struct set from a bare address."""
    setattr(struct, field, ffi.cast(ffi.typeof(getattr(struct, field)), address_))


def point(c_side, draws: Draws, need: int) -> None:
    """The C side of a stream's draws (an `ml_draws`) at its current block (which `draws`
    keeps alive), at the same place, a step taking at most `need`."""
    block = draws.block
    c_side.values = ffi.cast("double *", block.ctypes.data) if len(block) else ffi.NULL
    c_side.n, c_side.next, c_side.need = len(block), draws.next, need
