"""The `maxloop` command line: parse arguments, hand over to a command module, print."""
from __future__ import annotations

import argparse
import errno
import importlib
import sys

from maxloop.core.errors import MACHINE_ERRNOS, MachineError, UserError
from maxloop.host.gate import EXIT_INTERRUPTED, EXIT_MACHINE, EXIT_USER_ERROR

# Exit codes (docs/gate.md, host/gate.py): 0 passed, 1 the walk failed its gate (fell, stopped,
# a --require, an unstable cycle, runs differing beyond the tolerance), 2 user error, 3 the
# machine failed the run, 130 interrupted. main() maps every exception class to one of them.
# Each command lives in its own module under host/commands/ and exposes
# register(subparsers) -> None, which adds its sub-parser and sets `func`.
COMMAND_MODULES: tuple[str, ...] = ("log", "replay", "pointmass", "sim", "sweep", "stability", "basin",
                                     "survival", "sensitivity", "compare", "export", "pic", "fit")


class _VersionAction(argparse.Action):
    """--version, computed only when asked (it runs git)."""

    def __init__(self, option_strings, dest, **kw) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from maxloop.host.provenance import version_line
        print(version_line())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="maxloop",
        description="Firmware-in-the-loop testbed for the walking robot Max.",
    )
    parser.add_argument("--version", action=_VersionAction,
                        help="print the maxloop version and the git commit of this checkout")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"maxloop.host.commands.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)    # the provenance's command line
    try:
        return int(args.func(args) or 0)
    except UserError as err:
        print(f"maxloop {args.command}: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"maxloop {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BaseException as err:     # noqa: BLE001 -- every other way a run ends has a code
        if isinstance(err, SystemExit):
            raise
        code, line = classify(err)
        kept = getattr(err, "kept", "") or _kept(args)
        print(f"maxloop {args.command}: {line}" + (f"; kept: {kept}" if kept else ""), file=sys.stderr)
        return code


# Exception classes of a machine that failed the run, by module and name: they are raised by
# packages that are imported only when used (concurrent.futures' pool, Dask).
_MACHINE_CLASSES: dict[str, str] = {
    "BrokenProcessPool": "a worker process of the pool died (killed, e.g. by the out-of-memory killer)",
    "KilledWorker": "a Dask worker died running a walk (killed, e.g. by the out-of-memory killer)",
    "CommClosedError": "the connection to the Dask scheduler or a worker was lost",
    "FutureCancelledError": "the Dask scheduler cancelled the walks (it or its workers were lost)",
    "CancelledError": "the walks were cancelled (the scheduler or its workers were lost)",
    "CalledProcessError": "a tool the run started failed",
}
_USER_OS_ERRORS = (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError,
                   FileExistsError)


def classify(err: BaseException) -> tuple[int, str]:
    """(exit code, one-line reason) of an exception that is no UserError or Ctrl-C."""
    if isinstance(err, MachineError):
        return EXIT_MACHINE, f"the machine failed the run: {err.cause}"
    if isinstance(err, MemoryError):
        return EXIT_MACHINE, "the machine failed the run: out of memory"
    if isinstance(err, TimeoutError):       # an OSError too
        return EXIT_MACHINE, f"the machine failed the run: timed out ({err})"
    if isinstance(err, OSError) and err.errno not in MACHINE_ERRNOS and isinstance(err, _USER_OS_ERRORS):
        return EXIT_USER_ERROR, f"{err}\n  fix: check the path and its permissions"
    if isinstance(err, OSError):
        full = "disk full: " if err.errno in (errno.ENOSPC, errno.EDQUOT) else ""
        return EXIT_MACHINE, f"the machine failed the run: {full}{err.strerror or err}" + (
            f" ({err.filename})" if err.filename else "")
    for cls in type(err).__mro__:
        if cls.__name__ in _MACHINE_CLASSES:
            detail = _first_line(err)
            return EXIT_MACHINE, (f"the machine failed the run: {_MACHINE_CLASSES[cls.__name__]}"
                                  + (f" ({detail})" if detail else ""))
    return EXIT_MACHINE, (f"internal error, not the walker's nor yours: {type(err).__name__}: "
                          f"{_first_line(err)}; traceback in "
                          f"{_save_traceback(err)}")


def _first_line(err: BaseException) -> str:
    """The first line of an exception's text, cut at 200 characters ('' when it has none or
    its __str__ fails, as some raised without their arguments do)."""
    try:
        text = str(err)
    except Exception:       # noqa: BLE001
        return ""
    return text.splitlines()[0][:200] if text else ""


def _save_traceback(err: BaseException) -> str:
    """The traceback of an internal error, to a file for a bug report (never on the screen)."""
    import tempfile
    import traceback
    try:
        fd, path = tempfile.mkstemp(prefix="maxloop-traceback-", suffix=".txt")
        with open(fd, "w") as fh:
            fh.write("".join(traceback.format_exception(err)))
        return path
    except OSError:
        return "(could not be written)"


def _kept(args: argparse.Namespace) -> str:
    """What of the run is on disk: the run or study directory the command was writing."""
    where = getattr(args, "run_dir", None) or getattr(args, "out", None)
    if where is None:
        return ""
    from pathlib import Path
    where = Path(where)
    if not where.exists():
        return ""
    return f"{where}/ as far as it got (`maxloop replay {where}` reads a walk's)"


if __name__ == "__main__":
    sys.exit(main())
