"""The `maxloop` command line: parse arguments, hand over to a command module, print."""
from __future__ import annotations

import argparse
import importlib
import sys

from maxloop.core.errors import UserError

# Exit codes (docs/gate.md): 0 passed, 1 a gate failed (a fall, a --require, an unstable cycle,
# runs differing beyond the tolerance), 2 user error, 130 interrupted.
# Each command lives in its own module under host/commands/ and exposes
# register(subparsers) -> None, which adds its sub-parser and sets `func`.
COMMAND_MODULES: tuple[str, ...] = ("log", "replay", "pointmass", "sim", "sweep", "stability", "basin",
                                     "survival", "compare", "export", "pic", "fit")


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
        return 2
    except KeyboardInterrupt:
        print(f"maxloop {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
