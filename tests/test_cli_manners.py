"""Unix manners: results on stdout, progress and status on stderr, --json PATH|- everywhere,
help text on every option."""
from __future__ import annotations

import argparse
import json

import pytest

from maxloop.host.cli import build_parser, main


def _subparsers(parser: argparse.ArgumentParser, name: str = "maxloop"):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield name, parser
    for action in subs:
        for sub_name, sub in action.choices.items():
            yield from _subparsers(sub, f"{name} {sub_name}")


def test_every_option_has_help_text():
    missing = []
    for name, parser in [("maxloop", build_parser()), *_subparsers(build_parser())]:
        for action in parser._actions:
            if action.dest != "help" and not isinstance(action, argparse._SubParsersAction) \
                    and not (action.help and action.help.strip()):
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert missing == []


def test_every_help_page_renders():
    for name, parser in [("maxloop", build_parser()), *_subparsers(build_parser())]:
        assert "usage:" in parser.format_help(), name      # a stray % in a help text raises


def test_every_command_takes_json():
    without = [name for name, parser in _subparsers(build_parser())
               if not any("--json" in a.option_strings for a in parser._actions)]
    assert without == []


def test_sim_json_dash_puts_json_alone_on_stdout(tmp_path, capsys):
    assert main(["sim", "--steps", "2", "--no-plots", "--out", str(tmp_path / "r"), "--json", "-"]) == 0
    out, err = capsys.readouterr()
    summary = json.loads(out)                      # nothing else on stdout
    assert summary == json.loads((tmp_path / "r" / "summary.json").read_text())
    assert "s simulated, " in err and "step length" in err    # progress and table: stderr


def test_sim_table_on_stdout_progress_on_stderr(tmp_path, capsys):
    assert main(["sim", "--steps", "2", "--no-plots", "--out", str(tmp_path / "r")]) == 0
    out, err = capsys.readouterr()
    # the progress bar reads "walking ... 4.0 s simulated, 2 steps"
    assert "step length" in out and "s simulated, " not in out and "wrote" not in out
    assert "s simulated, " in err and "wrote" in err and "gate: passed" in err


def test_summary_json_still_writes_the_file(tmp_path):
    extra = tmp_path / "s.json"
    assert main(["sim", "--steps", "1", "--no-plots", "--out", str(tmp_path / "r"),
                 "--json", str(extra)]) == 0
    assert json.loads(extra.read_text())["steps"] == 1


@pytest.mark.parametrize("argv", [["pointmass", "floquet"], ["pic", "eeprom", "--out", "{tmp}/p.hex"]])
def test_other_commands_json_dash(argv, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main([*argv, "--json", "-"]) == 0
    json.loads(capsys.readouterr().out)
