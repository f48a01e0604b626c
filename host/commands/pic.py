"""`maxloop pic`: the PIC16F877 image's resource report and its EEPROM parameter file.

    maxloop pic report                        # the budgets of build/pic16f877 (make firmware)
    maxloop pic eeprom --out params.hex --latch-pulse-ms 80

The EEPROM file holds the parameter block the board reads at reset (docs/pic.md); load it
into the programmer together with maxloop.hex to change parameters without a rebuild.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from rich.table import Table

from maxloop.host import pic_eeprom
from maxloop.core.errors import UserError, os_error
from maxloop.core.paths import build_dir
from maxloop.host.output import add_json_option, emit_json, result_console

BUILD = build_dir() / "pic16f877"
PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(pic_eeprom.EepromParams))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("pic", help="PIC16F877 image: resource report, EEPROM parameter file",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="pic_command", required=True)
    r = sub.add_parser("report", help="print build/pic16f877/resources.json as a table")
    r.add_argument("--build", type=Path, default=BUILD, help="image directory (default build/pic16f877)")
    add_json_option(r, "the resource report, with the image's sha256")
    r.set_defaults(func=_report)
    e = sub.add_parser("eeprom", help="write the EEPROM parameter block as an Intel hex file",
                       description="Defaults of the firmware, with the given fields changed; "
                                   "every value is checked against the firmware's own ranges.")
    e.add_argument("--out", type=Path, required=True, help="hex file to write")
    for name in PARAM_FIELDS:
        e.add_argument("--" + name.replace("_", "-"), type=int, default=None, metavar="N",
                       help=f"the firmware's {name} (default: the firmware's default)")
    add_json_option(e, "the parameter block")
    e.set_defaults(func=_eeprom)


def _report(args: argparse.Namespace) -> int:
    path = args.build / "resources.json"
    if not path.is_file():
        raise UserError(f"no resource report at {path}", "run `make firmware` first")
    try:
        rep = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise UserError(f"cannot read the resource report {path}: {err}",
                        "rebuild it: make firmware") from None
    table = Table(title=f"PIC16F877 image ({args.build})")
    for col in ("resource", "used", "budget", "share"):
        table.add_column(col, justify="right" if col != "resource" else "left")
    rows = [("program memory (words)", "program_words", "program_words_max"),
            ("RAM (bytes)", "ram_bytes", "ram_bytes_max"),
            ("EEPROM (bytes)", "eeprom_bytes", "eeprom_bytes_max"),
            ("call stack (levels)", "stack_levels", "stack_levels_max"),
            ("ISR worst case (cycles)", "isr_cycles_worst", "fast_tick_cycles"),
            ("control tick worst case (cycles)", "control_tick_cycles_worst", "control_tick_cycles")]
    for label, used, budget in rows:
        if used in rep:
            table.add_row(label, str(rep[used]), str(rep[budget]), f"{100 * rep[used] / rep[budget]:.0f} %")
    result_console(args).print(table)
    hex_path = args.build / "maxloop.hex"
    if hex_path.is_file():           # provenance of the image the report is of
        from maxloop.host.provenance import sha256_file
        rep = {**rep, "image": str(hex_path), "image_sha256": sha256_file(hex_path)}
    emit_json(args, rep)
    return 0


def _eeprom(args: argparse.Namespace) -> int:
    from maxloop.firmware.firmware import Firmware   # needs the host library (make lib)

    fw = Firmware()
    try:
        changes = {n: getattr(args, n) for n in PARAM_FIELDS if getattr(args, n) is not None}
        params = fw.set_params(**changes)   # raises ParameterRefused (a UserError) if out of range
        block = pic_eeprom.block(params)
        if int.from_bytes(block[-2:], "little") != fw.params_checksum(params):
            raise UserError("the EEPROM checksum disagrees with the firmware's",
                            "rebuild the host library (make lib): it is older than this tool")
    finally:
        fw.close()
    try:
        args.out.write_text(pic_eeprom.eeprom_hex(block))
    except OSError as err:
        raise os_error(err, f"cannot write {args.out}: {err.strerror}", "give a writable --out path") from None
    table = Table(title=f"EEPROM parameter block -> {args.out}")
    table.add_column("field")
    table.add_column("value", justify="right")
    for name in PARAM_FIELDS:
        table.add_row(name, str(getattr(params, name)))
    table.add_row("bytes", block.hex(" "))
    result_console(args).print(table)
    emit_json(args, {"out": str(args.out), "params": {n: getattr(params, n) for n in PARAM_FIELDS},
                     "bytes": block.hex()})
    return 0
