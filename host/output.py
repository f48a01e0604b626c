"""Where a command's output goes: results on stdout, progress and status on stderr, JSON.

Every command takes `--json PATH` (write its JSON result there) or `--json -` (the JSON on
stdout and nothing else there: the table then goes to stderr too). Progress bars and status
lines always go to stderr, so `maxloop sim > out.txt` captures the table alone.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from rich.console import Console

from maxloop.core.errors import UserError

JSON_HELP = "write the results as JSON to PATH, or to stdout with '-' (then nothing else goes to stdout)"


def add_json_option(p: argparse.ArgumentParser, what: str = "the results") -> None:
    p.add_argument("--json", dest="json", default=None, metavar="PATH|-",
                   help=JSON_HELP.replace("the results", what))


def json_to_stdout(args: argparse.Namespace) -> bool:
    return getattr(args, "json", None) == "-"


def _console(stderr: bool, width: int | None) -> Console:
    console = Console(stderr=stderr)
    if not console.is_terminal and width:     # a log file or a pipe: room for every column
        console = Console(stderr=stderr, width=width)
    return console


def result_console(args: argparse.Namespace, width: int | None = 160) -> Console:
    """The console for results (tables): stdout, or stderr when the JSON goes to stdout."""
    return _console(json_to_stdout(args), width)


def status_console(width: int | None = 160) -> Console:
    """The console for progress bars and status lines: always stderr."""
    return _console(True, width)


def to_json(doc: Any) -> str:
    return json.dumps(doc, indent=2, default=_default) + "\n"


def emit_json(args: argparse.Namespace, doc: Any) -> Path | None:
    """Write `doc` where `--json` says (nothing without it); returns the file written, if any."""
    target = getattr(args, "json", None)
    if target is None:
        return None
    text = to_json(doc)
    if target == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return None
    path = Path(target)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as err:
        raise UserError(f"cannot write --json {path}: {err.strerror}",
                        "give a writable path, or --json - for stdout") from None
    return path


def _default(value: Any) -> Any:
    if hasattr(value, "item"):          # numpy scalars
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (set, tuple)):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, complex):
        return {"re": value.real, "im": value.imag}
    raise TypeError(f"not JSON serialisable: {value!r}")
