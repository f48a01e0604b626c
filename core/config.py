"""Reading a TOML parameter file, with the one set of clear errors every loader shares.

`read_toml(path)` returns the parsed document; a missing or unreadable file and a syntax error
each raise `UserError` naming the file and the fix. The sections are checked by the loaders
that own them (`sim/plant/params.py`, `sim/loop/config.py`, `host/units.py`, ...).
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import os
import stat
import tomllib
from dataclasses import field
from pathlib import Path
from typing import Any, Mapping, TypeVar, get_type_hints

from maxloop.core.errors import UserError
from maxloop.core.paths import package_file

DEFAULT_PARAMS_PATH = package_file("maxloop.sim", "config", "max.toml")   # the default robot
CONFIG_DIR = DEFAULT_PARAMS_PATH.parent            # the parameter files that ship with maxloop


# Every section a maxloop parameter file may hold, and the module that reads it. A section
# not listed here is refused (a typo would otherwise change nothing and say nothing); each
# reader refuses a key its section does not have. Add a section here and in its reader.
FILE_SECTIONS: dict[str, str] = {
    **{name: "sim/plant/params.py" for name in (
        "body", "thigh", "shank", "foot", "muscles", "pneumatics", "gait", "end_state_sim",
        "muscle_fit", "muscle_model", "foot_arc", "knee", "latch", "chain", "contact", "physics",
        "launch_push", "launch_standing", "calibrated")},
    **{name: "sim/plant/params.py (published, for reference)" for name in (
        "overall", "sensors", "mcu", "end_state_prototype", "energy")},
    "gas": "sim/plant/gas.py",
    "sensors_model": "sim/loop/config.py",
    "cosim": "sim/loop/config.py",
    "gait_metrics": "sim/loop/config.py",
    "spread": "sim/loop/config.py",
    "telemetry_units": "host/units.py",
}


# No number of a parameter file is this large in its SI unit (the largest, the crystal, is 2e7 Hz):
# a 1e300 kg body is a typo, refused here; fields with a physical range carry it (`between`).
MAGNITUDE_LIMIT = 1e9


def check_keys(given: Any, known: Any, where: str, source: str) -> None:
    """Refuse keys of `given` that are not in `known`, suggesting the nearest known name."""
    unknown = sorted(set(given) - set(known))
    if unknown:
        hints = [f"{key!r} -> {near[0]!r}" for key in unknown
                 if (near := difflib.get_close_matches(key, list(known), n=1))]
        raise UserError(f"{source}: {where} has unknown key(s) {unknown}"
                        + (f"; did you mean {', '.join(hints)}?" if hints else ""),
                        "remove or correct them (the file's keys: sim/config/max.toml, docs/plant.md, docs/sim.md)")


def check_sections(doc: Mapping[str, Any], source: str) -> None:
    """Refuse a top-level section that no maxloop module reads (FILE_SECTIONS)."""
    check_keys(doc, FILE_SECTIONS, "the file", source)


# A parameter file is a page of text (max.toml: 14 kB); anything larger is not one, and is
# refused before it is read (`--params /dev/zero` once grew to 24 GB).
MAX_FILE_BYTES = 1 << 20


def read_bounded(path: Path, what: str, example: Path | str, max_bytes: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most `max_bytes`: a FIFO, a device, a directory or
    a larger file is a UserError, and nothing ever waits on a writer (O_NONBLOCK)."""
    fix = f"pass a parameter file (a regular file of at most {max_bytes // 1024} KiB), e.g. --params {example}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise UserError(f"cannot read {what} {path}: file not found",
                        f"pass an existing file, e.g. --params {example}") from None
    except OSError as err:
        raise UserError(f"cannot read {what} {path}: {err.strerror}", fix) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a directory" if stat.S_ISDIR(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                    else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise UserError(f"{what} {path} is {kind}, not a file", fix)
        if st.st_size > max_bytes:
            raise UserError(f"{what} {path} is {st.st_size} bytes, more than a parameter file "
                            f"({max_bytes} at most)", fix)
        chunks, total = [], 0
        while total <= max_bytes:
            chunk = os.read(fd, max_bytes + 1 - total)
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > max_bytes:               # it grew while we read it
            raise UserError(f"{what} {path} is more than {max_bytes} bytes", fix)
        return b"".join(chunks)
    except OSError as err:
        raise UserError(f"cannot read {what} {path}: {err.strerror}", fix) from None
    finally:
        os.close(fd)


def read_toml(path: Path | str, *, what: str = "parameter file",
              example: Path | str = "sim/config/max.toml") -> dict[str, Any]:
    """The TOML document at `path` (a regular file of at most MAX_FILE_BYTES); `what` names
    it in errors, `example` is a file that exists."""
    path = Path(path)
    try:
        text = read_bounded(path, what, example).decode("utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{what} {path} is not UTF-8 text",
                        f"pass a TOML file, e.g. --params {example}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise UserError(f"{what} {path} is not valid TOML: {err}",
                        "fix the syntax at the line named") from None


# ---- admissible ranges, carried in field metadata -------------------------------------------
def positive(hi: float | None = None) -> Any:
    """> 0 (and <= `hi` where a physical bound is known)."""
    return field(metadata={"min": 0.0, "strict": True, **({"max": hi} if hi is not None else {})})


def nonneg() -> Any:
    return field(metadata={"min": 0.0, "strict": False})


def at_least(lo: float) -> Any:
    return field(metadata={"min": lo, "strict": False})


def anyval() -> Any:
    return field(metadata={})


def between(lo: float, hi: float) -> Any:
    return field(metadata={"min": lo, "max": hi, "strict": False})


T = TypeVar("T")


def _check_value(value: Any, typ: Any, meta: Mapping[str, Any], where: str) -> Any:
    fix = "edit the parameter file (units and ranges: docs/plant.md, docs/sim.md)"
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"{where} must be a number, got {value!r}", fix)
        value = float(value)
        if not math.isfinite(value):
            raise UserError(f"{where} must be finite, got {value!r}", fix)
        if abs(value) > MAGNITUDE_LIMIT:
            raise UserError(f"{where} = {value!r} is not a figure of a walking robot "
                            f"(beyond +-{MAGNITUDE_LIMIT:g} in SI units)", fix)
    elif typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise UserError(f"{where} must be an integer, got {value!r}", fix)
        if abs(value) > MAGNITUDE_LIMIT:
            raise UserError(f"{where} = {value!r} is not a figure of a walking robot "
                            f"(beyond +-{MAGNITUDE_LIMIT:g})", fix)
    elif typ is str:
        if not isinstance(value, str):
            raise UserError(f"{where} must be a string, got {value!r}", fix)
        return value
    lo, hi, strict = meta.get("min"), meta.get("max"), meta.get("strict")
    below = lo is not None and (not value > lo if strict else not value >= lo)
    above = hi is not None and not value <= hi
    if below or above:
        if lo is not None and hi is not None:
            rule = f"in {'(' if strict else '['}{lo:g}, {hi:g}]"
        elif lo is not None:
            rule = f"{'>' if strict else '>='} {lo:g}"
        else:
            rule = f"<= {hi:g}"
        raise UserError(f"{where} must be {rule}, got {value!r}", fix)
    return value


def parse_section(raw: Mapping[str, Any], name: str, cls: type[T], source: str = "params", *,
                  reject_unknown: bool = True) -> T:
    """Build dataclass `cls` from table `[name]` of `raw` (a dotted name for a sub-table, e.g.
    "sensors_model.gyro"), checking every key; a key `cls` lacks is an error (with the nearest
    name), unless `reject_unknown` is False."""
    table: Any = raw
    for part in name.split("."):
        table = table.get(part) if isinstance(table, Mapping) else None
    if not isinstance(table, Mapping):
        raise UserError(f"{source}: section [{name}] is missing",
                        f"add [{name}] to {source} (copy it from sim/config/max.toml)")
    if reject_unknown:
        check_keys(table, [f.name for f in dataclasses.fields(cls)], f"[{name}]", source)  # type: ignore[arg-type]
    hints = get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        where = f"{source}: [{name}] {f.name}"
        if f.name not in table:
            raise UserError(f"{where} is missing",
                            f"add `{f.name} = ...` to [{name}] (see sim/config/max.toml)")
        values[f.name] = _check_value(table[f.name], hints[f.name], f.metadata, where)
    return cls(**values)
