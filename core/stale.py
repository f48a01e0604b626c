"""Refusing a C library older than its sources (core/source_hash.py makes the hash it carries).

`refuse_stale(lib, path, name)` compares the hash a loaded library returns with the hash of the
sources beside this package now (`core/paths.py` `source_root()`: the checkout, or the copy an
installed wheel carries). A difference is a `UserError` that names the rebuild. Where those
sources are not all there, the library is trusted as shipped.
"""
from __future__ import annotations

import ctypes as C
import os
from pathlib import Path

from maxloop.core.errors import UserError
from maxloop.core.paths import checkout, source_root
from maxloop.core.source_hash import LIBRARIES, digest, sources

_digests: dict[tuple, str] = {}     # (name, each file's path, mtime, size) -> digest


def current_hash(name: str, root: Path | None = None) -> str | None:
    """The hash of library `name`'s sources under `root` now; None where they are not there."""
    found = sources(name, root or source_root())
    try:
        key = (name, *((str(p), (st := os.stat(p)).st_mtime_ns, st.st_size) for p in found))
    except OSError:
        return None
    if key not in _digests:
        _digests[key] = digest(found)
    return _digests[key]


def built_hash(lib: C.CDLL, name: str) -> str | None:
    """The hash library `lib` was built with, None if it carries none."""
    try:
        fn = getattr(lib, LIBRARIES[name]["symbol"])
    except AttributeError:
        return None
    fn.argtypes, fn.restype = [], C.c_char_p
    return fn().decode()


def refuse_stale(lib: C.CDLL, path: Path, name: str, root: Path | None = None) -> None:
    """UserError if `lib` (loaded from `path`) was built from other sources than today's
    (those under `root`, default `source_root()`)."""
    root = root or source_root()
    now = current_hash(name, root)
    if now is None:
        return
    built = built_hash(lib, name)
    if built == now:
        return
    where = checkout()
    folders = ", ".join(LIBRARIES[name]["folders"])
    cause = (f"{path} carries no source hash: it was built before the hash was added"
             if built is None else
             f"{path} is older than its sources: it was built from sources hashing {built}, "
             f"{folders} of {root} hash to {now} now")
    raise UserError(cause, f"rebuild it: make lib (in {where})" if where else
                    "reinstall maxloop (pip install --force-reinstall <checkout>)")
