"""A command's output directory, made before the work that fills it.

A study that walks for minutes and then finds it cannot write has lost those minutes:
`make_out_dir` creates the directory up front and turns an unwritable place into one clear
error (`UserError`) before anything runs.
"""
from __future__ import annotations

from pathlib import Path

from maxloop.core.errors import UserError


def make_out_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot write to {out_dir}: {err.strerror}",
                        "give a writable --out directory") from None


def new_run_dir(base: Path, prefix: str = "") -> Path:
    """A fresh directory `base/<prefix><YYYYmmdd-HHMMSS>`, made now; never one that exists.

    Two runs started in the same second get `...-HHMMSS` and `...-HHMMSS-2` (then -3, ...):
    `mkdir` without exist_ok is atomic, so two processes cannot both get the same name."""
    import time

    stamp = prefix + time.strftime("%Y%m%d-%H%M%S")
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot write to {base}: {err.strerror}",
                        "give a writable --out directory") from None
    for n in range(1, 10_000):
        path = base / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
        except OSError as err:
            raise UserError(f"cannot write to {path}: {err.strerror}",
                            "give a writable --out directory") from None
    raise UserError(f"{base} has 10000 runs named {stamp}", "clean up runs/ or give --out")
