"""Where a command's output goes: results on stdout, progress and status on stderr, JSON.

Every command takes `--json PATH` (write its JSON result there) or `--json -` (the JSON on
stdout and nothing else there: the table then goes to stderr too). Progress bars and status
lines always go to stderr, so `maxloop sim > out.txt` captures the table alone.

Every command whose result is a table takes `--format table|csv|markdown` (how its tables
print; docs/output.md) and `--quiet` (no tables, no progress, no notes: the verdict line and
errors only). Tables are laid out for the terminal's width, `COLUMNS` when it is set, and 80
columns for a pipe or a file, and every command's tables fit 80 columns with no cell cut
(tests/test_tables_fit.py).
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from maxloop.core.errors import UserError

JSON_HELP = "write the results as JSON to PATH, or to stdout with '-' (then nothing else goes to stdout)"


def add_json_option(p: argparse.ArgumentParser, what: str = "the results") -> None:
    p.add_argument("--json", dest="json", default=None, metavar="PATH|-",
                   help=JSON_HELP.replace("the results", what))


def json_to_stdout(args: argparse.Namespace) -> bool:
    return getattr(args, "json", None) == "-"


FORMATS = ("table", "csv", "markdown")
PIPE_WIDTH = 80          # a pipe or a log file without COLUMNS: the width every table fits


def add_format_options(p: argparse.ArgumentParser) -> None:
    """--format table|csv|markdown and --quiet."""
    p.add_argument("--format", dest="format", choices=FORMATS, default="table",
                   help="how the result tables print: boxed for a terminal (default), CSV, or "
                        "Markdown (docs/output.md)")
    p.add_argument("--quiet", action="store_true",
                   help="print the verdict line and errors only (no tables, progress or notes)")


def quiet(args: argparse.Namespace | None) -> bool:
    return bool(getattr(args, "quiet", False))


def _console(stderr: bool, silent: bool = False) -> Console:
    console = Console(stderr=stderr, quiet=silent)
    if not console.is_terminal and "COLUMNS" not in os.environ:
        console = Console(stderr=stderr, quiet=silent, width=PIPE_WIDTH)
    return console


def result_console(args: argparse.Namespace) -> Console:
    """The console for results (tables): stdout, or stderr when the JSON goes to stdout;
    silent under --quiet."""
    return _console(json_to_stdout(args), quiet(args))


def status_console(args: argparse.Namespace | None = None) -> Console:
    """The console for progress bars, notes and status lines: always stderr; silent under
    --quiet (the verdict goes through verdict_console)."""
    return _console(True, quiet(args))


def verdict_console() -> Console:
    """The console of the verdict line and of errors: stderr, printed even under --quiet."""
    return _console(True)


def print_table(console: Console, table: Table, args: argparse.Namespace | None = None) -> None:
    """A rich Table as --format asks: boxed (the default), CSV or Markdown (docs/output.md)."""
    fmt = getattr(args, "format", "table") if args is not None else "table"
    if fmt == "table":
        console.print(table)
        return
    console.print(table_text(table, fmt), markup=False, highlight=False, soft_wrap=True, end="")


def _plain(value: object) -> str:
    if isinstance(value, Text):
        return value.plain
    return Text.from_markup(str(value)).plain if value is not None else ""


def table_text(table: Table, fmt: str) -> str:
    """The table's title, header and cells as CSV (a `# title` line first) or Markdown."""
    header = [_plain(c.header).replace("\n", " ") for c in table.columns]
    rows = [[_plain(cell).replace("\n", " ") for cell in row]
            for row in zip(*(list(c.cells) for c in table.columns))]
    title = _plain(table.title) if table.title else ""
    caption = _plain(table.caption) if table.caption else ""
    if fmt == "csv":
        buf = io.StringIO()
        if title:
            buf.write(f"# {title}\n")
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(rows)
        if caption:
            buf.write(f"# {caption}\n")
        return buf.getvalue() + "\n"
    if fmt == "markdown":
        def line(cells: list[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |\n"
        out = (f"**{title}**\n\n" if title else "") + line(header)
        out += "|" + "|".join("---:" if c.justify == "right" else "---" for c in table.columns) + "|\n"
        out += "".join(line(r) for r in rows)
        return out + (f"\n{caption}\n" if caption else "") + "\n"
    raise UserError(f"--format {fmt} is not a format", "give --format table, csv or markdown")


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


def _cell_width(text: object) -> int:
    if text is None:
        return 0
    return max(Text.from_markup(line).cell_len for line in str(text).split("\n"))


def _word_width(text: str) -> int:
    return max((len(w) for w in str(text).split()), default=0)


def _wrap(heading: str, width: int) -> str:
    lines: list[str] = []
    for word in heading.split():
        if lines and len(lines[-1]) + 1 + len(word) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return "\n".join(lines)


def fit_tables(title: str, headers: list[tuple[str, str]], rows: list[tuple[list[str], str | None]],
               keys: int = 1, width: int = PIPE_WIDTH, caption: str | None = None,
               key_width: int | None = None) -> list[Table]:
    """One table of `rows`, or several side by side in the reading order when its columns
    would not fit `width`: every part repeats the first `keys` columns (what names the row)
    and takes as many of the others as fit, so no number is ever cut or squeezed.
    `headers`: (heading, justify) per column (a heading wraps at its spaces); `rows`: (cells,
    style or None); `key_width`: wrap the first column's cells at their spaces to this width
    (a label may take two lines; a number is never broken)."""
    if key_width is not None:
        rows = [([_wrap(r[0][0], key_width)] + list(r[0][1:]), r[1]) if "[" not in str(r[0][0])
                 else r for r in rows]

    def need(j: int) -> int:       # a column's width: its longest cell, its heading's longest word
        return max([_word_width(headers[j][0])] + [_cell_width(r[0][j]) for r in rows]) + 3

    key_w = 1 + sum(need(j) for j in range(keys))
    parts: list[list[int]] = [[]]
    used = key_w
    for j in range(keys, len(headers)):
        w = need(j)
        if parts[-1] and used + w > width:
            parts.append([])
            used = key_w
        parts[-1].append(j)
        used += w
    out = []
    for n, part in enumerate(parts):
        cols = list(range(keys)) + part
        t = Table(title=title if len(parts) == 1 else f"{title} ({n + 1}/{len(parts)})")
        for j in cols:
            # the heading broken into lines as wide as the column: rich then never shrinks it
            t.add_column(_wrap(headers[j][0], need(j) - 3), justify=headers[j][1], overflow="fold")
        for cells, style in rows:
            t.add_row(*(cells[j] for j in cols), style=style)
        if n == len(parts) - 1 and caption:
            t.caption = caption
        out.append(t)
    return out


def print_fitted(console: Console, args: argparse.Namespace | None, title: str,
                 headers: list[tuple[str, str]], rows: list[tuple[list[str], str | None]],
                 keys: int = 1, caption: str | None = None, key_width: int | None = None) -> None:
    """fit_tables printed: split to fit the console (at most PIPE_WIDTH) as a boxed table,
    whole as CSV or Markdown (a program reads those, not a terminal)."""
    boxed = getattr(args, "format", "table") == "table"
    width = min(console.width, PIPE_WIDTH) if boxed else 10 ** 6
    for table in fit_tables(title, headers, rows, keys, width, caption,
                            key_width if boxed else None):
        print_table(console, table, args)
