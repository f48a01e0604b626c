"""The `maxloop` command line: parse arguments, hand over to a command module, print."""
from __future__ import annotations

import argparse
import importlib
import sys

from core.errors import UserError

# Each command lives in its own module under host/commands/ and exposes
# register(subparsers) -> None, which adds its sub-parser and sets `func`.
COMMAND_MODULES: tuple[str, ...] = ("log", "replay", "pointmass", "sim", "sweep", "stability", "basin", "survival", "pic")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="maxloop",
        description="Firmware-in-the-loop testbed for the walking robot Max.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"host.commands.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
