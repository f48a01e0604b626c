"""Every command's tables at COLUMNS=80: no line over 80 columns, no cell cut or squeezed.

Each command that walks is run for real (short walks) with COLUMNS=80; every rich Table it
prints is caught on its way to the console, and each of its cells must then appear whole in
what was printed: rich marks a cut cell with an ellipsis and folds a squeezed one over two
lines, and either leaves the cell's text missing from the output. --format csv and markdown
print every cell unbroken; --quiet leaves the verdict line alone.
"""
from __future__ import annotations

import csv
import io
import re
import sys
from pathlib import Path

import pytest
from rich.console import Console
from rich.table import Table
from rich.text import Text

from maxloop.host.cli import main

WIDTH = 80
ROOT = Path(__file__).resolve().parents[1]


def _plain(value) -> str:
    return value.plain if isinstance(value, Text) else Text.from_markup(str(value)).plain


@pytest.fixture
def caught(monkeypatch):
    """The tables printed, as lists of cell texts (the headings too)."""
    tables: list[list[str]] = []
    real = Console.print

    def spy(self, *objects, **kw):
        for o in objects:
            if isinstance(o, Table):
                cells = [_plain(c.header) for c in o.columns]
                cells += [_plain(cell) for c in o.columns for cell in c.cells]
                tables.append(cells)
        return real(self, *objects, **kw)

    monkeypatch.setattr(Console, "print", spy)
    monkeypatch.setenv("COLUMNS", str(WIDTH))
    return tables


def check_fits(text: str, tables: list[list[str]]) -> None:
    lines = text.splitlines()
    wide = [line for line in lines if len(line) > WIDTH]
    assert not wide, f"{len(wide)} lines over {WIDTH} columns, e.g. {wide[0]!r}"
    assert "…" not in text, "a cell was cut: " + next(line for line in lines if "…" in line)
    assert tables, "no table printed"
    words = {w.strip("│┃") for line in lines for w in line.split()}
    for cells in tables:
        for cell in cells:
            # each word of a cell stands whole on a line (a heading or label may wrap at spaces)
            for word in cell.split():
                assert word in words, f"cell {cell!r}: {word!r} is cut or folded"


def run(argv: list[str], capsys) -> tuple[int, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out + out.err


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two short walks (compare) and a 20 s one (fit needs its steps)."""
    base = tmp_path_factory.mktemp("fit80")
    for name, seconds, seed in (("a", "6", "0"), ("b", "6", "1"), ("long", "20", "0")):
        assert main(["sim", "--seconds", seconds, "--seed", seed, "--no-plots", "--quiet",
                     "--out", str(base / name)]) == 0
    return base


@pytest.mark.parametrize("argv", [
    ["sim", "--seconds", "4", "--no-plots"],
    ["sim", "--seconds", "6", "--no-plots", "--allow-fall", "--inject", "switch-stuck-open:foot=outer,at=3"],
    ["sweep", "--set", "body.com_forward_m=0.002,0.003", "--seconds", "4", "--jobs", "1", "--no-plots"],
    ["stability", "--launches", "3", "--seconds", "15", "--jobs", "1", "--no-plots", "--allow-uncertain"],
    ["basin", "--grid", "3", "--coarse", "2", "--strides", "2", "--jobs", "1", "--no-plots"],
    ["survival", "--disturbance", "step_down", "--sizes", "step_down=0,0.005", "--phases", "2",
     "--seeds", "1", "--jobs", "1", "--no-plots"],
    ["sensitivity", "--set", "foot.radius_m=0.25,0.3", "--disturbance", "step_down,random",
     "--sizes", "step_down=0,0.005", "--phases", "2", "--seeds", "1", "--steps-after", "3",
     "--level-seconds", "10", "--jobs", "1"],
], ids=lambda a: a[0] + ("-inject" if "--inject" in a else ""))
def test_a_walking_command_prints_tables_that_fit_80_columns(argv, caught, capsys, tmp_path):
    code, text = run(argv + ["--out", str(tmp_path / "out")], capsys)
    assert code in (0, 1), text
    check_fits(text, caught)


@pytest.mark.parametrize("detail", [False, True])
def test_compare_fits_and_puts_the_summary_first(runs, detail, caught, capsys):
    code, text = run(["compare", str(runs / "a"), str(runs / "b")] + (["--detail"] if detail else []), capsys)
    assert code in (0, 1)
    check_fits(text, caught)
    lines = text.splitlines()
    assert lines[0].strip().startswith("A = ")            # the figures first
    # the step-by-step tables only behind --detail; the summary says so in two lines
    assert ("steps.csv, step k of A" in text) == detail
    assert ("--detail: the step-by-step tables" in text) == (not detail)


def test_fit_fits_and_keeps_each_rows_section(runs, caught, capsys, tmp_path):
    code, text = run(["fit", str(runs / "long"), "--fit", "body.com_forward_m", "--max-iterations", "1",
                      "--jobs", "1", "--out", str(tmp_path / "fit")], capsys)
    assert code == 0, text
    check_fits(text, caught)
    # the two sections of a figure read differently (their .inner / .outer suffix is kept)
    assert ".inner (s)" in text and ".outer (s)" in text


def test_csv_and_markdown_print_every_cell_unbroken(runs, capsys, tmp_path):
    code, text = run(["compare", str(runs / "a"), str(runs / "b"), "--format", "csv", "--detail"], capsys)
    assert code in (0, 1)
    body = [line for line in text.splitlines() if line and not line.startswith("#")
            and not line.startswith("compare:")]
    rows = list(csv.reader(io.StringIO("\n".join(body))))
    header = rows[0]
    assert header == ["figure", "A", "B", "B - A", "tolerance"]
    step = next(r for r in rows if r[0] == "step length")
    assert len(step) == 5 and float(step[1]) > 0.2              # a whole number, not a cut one
    code, text = run(["sweep", "--set", "body.com_forward_m=0.002,0.003", "--seconds", "4", "--jobs", "1",
                      "--no-plots", "--format", "markdown", "--out", str(tmp_path / "sw")], capsys)
    assert code == 0
    table = [line for line in text.splitlines() if line.startswith("|")]
    # one table with every column (markdown is for a program or a page, not split to a width)
    # 12 columns (an escaped \\| inside "|pitch|" is no separator): header, rule, reference, 2 walks
    assert len(re.findall(r"(?<!\\)\|", table[0])) == 13 and len(table) == 2 + 1 + 2


def test_quiet_prints_the_verdict_line_alone(capsys, tmp_path):
    code, text = run(["sim", "--seconds", "3", "--no-plots", "--quiet", "--out", str(tmp_path / "q")], capsys)
    assert code == 0
    assert text.strip().splitlines() == ["gate: passed (no fall, kept walking)"]


STUDIES = {
    "basin": ["basin", "--grid", "3", "--coarse", "2", "--strides", "2", "--jobs", "1", "--no-plots"],
    "survival": ["survival", "--disturbance", "step_down", "--sizes", "step_down=0,0.005", "--phases",
                 "1", "--seeds", "1", "--jobs", "1", "--no-plots"],
    "fit": ["fit", "LOG", "--fit", "body.com_forward_m", "--max-iterations", "1", "--jobs", "1"],
}


@pytest.mark.parametrize("command", STUDIES)
def test_a_study_prints_its_verdict_line_under_quiet_without_a_require(command, runs, capsys, tmp_path):
    """basin, survival and fit: --quiet leaves the one verdict line, the same words as the
    closing line of the same run without --quiet."""
    argv = [str(runs / "long") if a == "LOG" else a for a in STUDIES[command]]
    code, loud = run(argv + ["--out", str(tmp_path / "loud")], capsys)
    assert code == 0, loud
    code, text = run(argv + ["--quiet", "--out", str(tmp_path / "quiet")], capsys)
    assert code == 0, text
    assert text.strip().splitlines() == ["gate: passed (no --require given: nothing checked)"]
    assert loud.strip().splitlines()[-1] == text.strip()


@pytest.mark.pic
def test_sim_target_both_prints_tables_that_fit_80_columns(caught, capsys, tmp_path):
    """The host and PIC walks side by side (valve events, gait, telemetry) through
    host/output.py print_fitted: they fit 80 columns, and --format csv prints them whole as
    CSV (as every other command's tables)."""
    if not all((ROOT / "build" / p).is_file() for p in ("pic16f877/maxloop.cod", "pil/libmaxloop_pil.so")):
        pytest.skip("needs the PIC image and the gpsim shim: run make firmware pil")
    argv = ["sim", "--target", "both", "--seconds", "3", "--no-plots"]
    code, text = run(argv + ["--out", str(tmp_path / "both")], capsys)
    assert code == 0, text
    check_fits(text, caught)
    for title in ("valve events, PIC against host", "gait, host against PIC", "paired by"):
        assert title in text
    code, text = run(argv + ["--format", "csv", "--out", str(tmp_path / "csv")], capsys)
    assert code == 0, text
    lines = text.splitlines()
    assert "# gait, host against PIC" in lines and "figure,host,PIC,PIC / host - 1" in lines
    assert "host t (ms),PIC t (ms),valves host,valves PIC,PIC - host (ms)" in lines
    assert "field,frames differing,largest difference" in lines


def test_stability_fails_when_the_bootstrap_range_reaches_1():
    from maxloop.host.commands.stability import stability_gate

    class M:      # an estimate whose largest multiplier is inside but uncertain
        section, largest, strides, stable, largest_spread = "outer", 0.8, 20, True, (0.5, 1.1)
    gate = stability_gate([M()], [])
    assert not gate["passed"] and "reaches 1.10" in gate["failed"][0]
    assert stability_gate([M()], [], allow_uncertain=True)["passed"]


def test_make_firmwares_report_fits_80_columns(capsys, monkeypatch):
    """tools/pic/resources.py's report (make firmware): a budget per line, what was used
    wrapped below it, the call chains wrapped at their words; the longest rows it prints."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "pic" / "resources.py"
    spec = importlib.util.spec_from_file_location("pic_resources", path)
    resources = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, resources)      # its dataclasses look it up
    spec.loader.exec_module(resources)
    rows = [("program memory", "3216 words (39 %)", "8192", True),
            ("busy per control period", "3329 cycles worst, 2011 mean (tick + every ISR; main loop "
             "keeps 1671 for the UART)", "5000", True),
            ("  walking, strike on frame", "tick 3953, busy 4000 cycles worst (71 heel strikes on "
             "frame ticks)", "5000", False)]
    chains = {"stack_main_chain": ["main", "app_control_tick", "controller_step", "valves_set",
                                   "telemetry_frame_build"], "stack_isr_chain": ["isr", "encoder_isr"],
              "stack_init_chain": ["main", "app_init", "params_load", "eeprom_read"]}
    resources.print_report(Path("build/pic/maxloop.hex"), Path("build/pic"), rows, chains)
    text = capsys.readouterr().out
    assert max(len(line) for line in text.splitlines()) <= WIDTH
    for _, used, _, _ in rows:                 # every word of every row is printed, none cut
        assert all(w in text.split() for w in used.split())
    assert "OVER BUDGET" in text and "telemetry_frame_build," in text.split()     # a chain unbroken
