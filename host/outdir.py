"""A command's output directory, made before the work that fills it.

A study that walks for minutes and then finds it cannot write has lost those minutes:
`make_out_dir` creates the directory up front and turns an unwritable place into one clear
error (`UserError`) before anything runs.
"""
from __future__ import annotations

from pathlib import Path

from core.errors import UserError


def make_out_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot write to {out_dir}: {err.strerror}",
                        "give a writable --out directory") from None
