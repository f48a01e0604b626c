"""One set of options on every command that walks (docs/options.md), checked from one table.

Each row is an option (or a pair) with the commands that take it and its one meaning; a
command that does not take it is listed with the reason, so a new command or a dropped
option shows up here.
"""
from __future__ import annotations

import argparse

import pytest

from maxloop.host.cli import build_parser, main
from maxloop.host.study_options import DEFAULT_WALK_SECONDS, walk_length

# the least each command needs to parse
BASE = {"sim": ["sim"], "sweep": ["sweep", "--set", "body.mass_kg=8"], "stability": ["stability"],
        "basin": ["basin"], "survival": ["survival"],
        "sensitivity": ["sensitivity", "--set", "foot.radius_m=0.25"], "compare": ["compare"], "fit": ["fit", "LOG"]}
WALKING = tuple(BASE)

# option -> (commands that take it, {command: why it does not})
TABLE: dict[str, tuple[tuple[str, ...], dict[str, str]]] = {
    "--seconds/--steps": (("sim", "sweep", "stability", "compare"), {
        "basin": "a walk's length is its outcome: --strides",
        "survival": "a walk's length is its outcome: --steps-after",
        "sensitivity": "a disturbed walk's length is its outcome (--steps-after); its level walk: --level-seconds",
        "fit": "the model walks as many steps as the log has"}),
    "--firmware-lib/--firmware-rev": (WALKING, {}),
    "--require": (WALKING, {}),
    "--target": (("sim", "sweep", "stability", "basin", "survival", "compare"), {
        "fit": "the fit walks the host library it changes",
        "sensitivity": "the mechanics' sensitivity, on the host build (survival --target pic for the PIC's)"}),
    "--inject": (("sim", "sweep", "stability", "basin", "survival", "compare"), {
        "fit": "a fit's model is the healthy walker the log is fitted with",
        "sensitivity": "the healthy walker's sensitivity (survival --inject for a faulty one)"}),
    "--json": (WALKING, {}),
    "--format/--quiet": (WALKING, {}),
}


def parse(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def takes(command: str, option: str) -> bool:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    return any(option in a.option_strings for a in sub._actions)


def test_the_table_names_every_walking_command_for_every_option():
    for option, (have, why) in TABLE.items():
        assert set(have) | set(why) == set(WALKING), option
        assert not set(have) & set(why), option
        for command in WALKING:
            for single in option.split("/"):
                assert takes(command, single) == (command in have), (option, command)


@pytest.mark.parametrize("command", TABLE["--seconds/--steps"][0])
def test_seconds_and_steps_mean_the_same_everywhere(command):
    a = parse(BASE[command] + ["--seconds", "12.5", "--steps", "7"])
    assert (a.seconds, a.steps) == (12.5, 7)
    assert walk_length(a, 1.2) == (12.5, 7)                 # whichever comes first
    d = parse(BASE[command])
    assert (d.seconds, d.steps) == (None, None)
    # the same default walk everywhere (stability: at least its 15 s)
    assert walk_length(d, 1.2)[0] == DEFAULT_WALK_SECONDS
    s = parse(BASE[command] + ["--steps", "20"])
    assert walk_length(s, 1.2) == (pytest.approx(10 + 2 * 20 / 1.2), 20)


def test_survival_refuses_steps_in_another_meaning(capsys):
    with pytest.raises(SystemExit) as exc:
        parse(["survival", "--steps", "20"])        # not an abbreviation of --steps-after
    assert exc.value.code == 2
    assert parse(["survival", "--steps-after", "12"]).steps_after == 12


@pytest.mark.parametrize("command", TABLE["--firmware-lib/--firmware-rev"][0])
def test_firmware_options_parse_the_same(command):
    a = parse(BASE[command] + ["--firmware-rev", "HEAD"])
    value = a.firmwares if command == "compare" else a.firmware_rev
    assert value in ("HEAD", [("--firmware-rev", "HEAD")])


@pytest.mark.parametrize("command", WALKING)
def test_require_json_format_and_quiet_parse_the_same(command):
    a = parse(BASE[command] + ["--require", "x>=1", "--require", "y<2", "--json", "-",
                               "--format", "csv", "--quiet"])
    assert a.require == ["x>=1", "y<2"] and a.json == "-" and a.format == "csv" and a.quiet


@pytest.mark.parametrize("command", TABLE["--target"][0])
def test_target_takes_host_and_pic(command):
    for target in ("host", "pic"):
        assert parse(BASE[command] + ["--target", target]).target == target


@pytest.mark.parametrize("command", TABLE["--inject"][0])
def test_inject_is_repeatable(command):
    a = parse(BASE[command] + ["--inject", "push:j=1", "--inject", "push:j=2"])
    assert a.inject == ["push:j=1", "push:j=2"]


# a misspelt --require name is refused before anything walks: exit 2, the nearest name given
@pytest.mark.parametrize("argv, near", [
    (["sim", "--require", "speed_ms>=0.3"], "speed_m_s"),
    (["sweep", "--set", "body.mass_kg=8", "--require", "speed_ms>=0.3"], "speed_m_s"),
    (["stability", "--require", "largest_ab<1"], "largest_abs"),
    (["basin", "--require", "walk_fraction>0.2"], "walks_fraction"),
    (["survival", "--disturbance", "push", "--require", "push.largest_survive>0"], "push.largest_survived"),
    (["compare", "--firmware-lib", "build/host/libmaxloop.so", "--firmware-lib",
      "build/host/libmaxloop.so", "--require", "speed_ms>=0.3"], "speed_m_s"),
])
def test_a_misspelt_require_name_fails_before_any_walk(argv, near, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is not a key" in err and near in err.split("did you mean")[1].split("?")[0]
    walked = [p for p in out.rglob("*") if p.name in ("summary.json", "truth", "sweep.csv",
                                                     "stability.json", "walks.jsonl")]
    assert not walked


def test_json_to_stdout_works_with_target_both_in_its_shape():
    """--json - with --target both is no longer refused (the PIC walk itself needs make pil:
    here only the option check, which ran before the walks)."""
    a = parse(["sim", "--target", "both", "--json", "-"])
    assert a.target == "both" and a.json == "-"


@pytest.mark.parametrize("command", ["sim", "sweep", "stability", "basin", "survival"])   # fit: its log first
def test_a_missing_firmware_library_is_refused_before_any_walk(command, tmp_path, capsys):
    argv = [a if a != "LOG" else str(tmp_path) for a in BASE[command]]
    out = tmp_path / "out"
    assert main(argv + ["--firmware-lib", str(tmp_path / "none.so"), "--out", str(out)]) == 2
    assert "--firmware-lib" in capsys.readouterr().err
    assert not any(p.suffix in (".json", ".csv", ".npz") for p in out.rglob("*"))


def test_a_studys_require_gates_its_exit_code_and_is_written(tmp_path, capsys):
    """basin's figures: a requirement that fails exits 1 and is recorded in basin.json; the
    same run passes a requirement it meets. Under --quiet each run prints its verdict line
    alone: what failed and why, or what was checked."""
    import json
    argv = ["basin", "--grid", "3", "--coarse", "2", "--strides", "2", "--jobs", "1", "--no-plots",
            "--quiet", "--out", str(tmp_path / "b")]
    assert main(argv + ["--require", "survives_fraction>1"]) == 1       # a share is at most 1
    gate = json.loads((tmp_path / "b" / "basin.json").read_text())["gate"]
    assert not gate["passed"] and "survives_fraction>1" in gate["failed"][0]
    out = capsys.readouterr()
    assert out.out == "" and out.err.splitlines() == ["gate: FAILED: " + gate["failed"][0]]
    share = gate["figures"]["survives_fraction"]
    assert 0 < share < 1
    need = f"survives_fraction>={share - 1e-9}"
    assert main(argv + ["--require", need]) == 0   # resumed: no walk
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gate: passed (") and "survives_fraction" in lines[0]
