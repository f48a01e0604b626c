"""Reading a TOML parameter file, with the one set of clear errors every loader shares.

`read_toml(path)` returns the parsed document; a missing or unreadable file and a syntax error
each raise `UserError` naming the file and the fix. The sections are checked by the loaders
that own them (`sim/params.py`, `sim/loop_config.py`, `host/units.py`, ...).
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from host.errors import UserError

DEFAULT_PARAMS_PATH = Path(__file__).resolve().parent.parent / "sim" / "config" / "max.toml"


def read_toml(path: Path | str, *, what: str = "parameter file",
              example: Path | str = "sim/config/max.toml") -> dict[str, Any]:
    """The TOML document at `path`; `what` names it in errors, `example` is a file that exists."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"cannot read {what} {path}: file not found",
                        f"pass an existing file, e.g. --params {example}") from None
    except OSError as err:
        raise UserError(f"cannot read {what} {path}: {err.strerror}",
                        f"pass a readable file, e.g. --params {example}") from None
    except UnicodeDecodeError:
        raise UserError(f"{what} {path} is not UTF-8 text",
                        f"pass a TOML file, e.g. --params {example}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise UserError(f"{what} {path} is not valid TOML: {err}",
                        "fix the syntax at the line named") from None
