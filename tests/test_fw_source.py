"""The firmware source obeys the PIC's rules: strict C99 with no warning, no float, no heap,
no recursion, no function pointer, and the call depths the 8-level hardware stack allows."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "firmware" / "src"
SOURCES = sorted(SRC.glob("*.c"))
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion", "-Wshadow",
          "-Wstrict-prototypes", "-Wmissing-prototypes", f"-I{SRC}"]


def _code_without_comments(path: Path) -> str:
    text = path.read_text()
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    return re.sub(r"//[^\n]*", " ", text)


@pytest.mark.parametrize("path", SOURCES + sorted(SRC.glob("*.h")), ids=lambda p: p.name)
def test_no_float_heap_stdio_or_hardware_in_the_portable_source(path):
    code = _code_without_comments(path)
    for token in ("float", "double", "malloc", "calloc", "free", "printf", "stdio.h",
                  "stdlib.h", "string.h", "maxloop_host.h", "pic16f877"):
        assert not re.search(rf"\b{re.escape(token)}\b", code), f"{path.name} uses {token}"
    # the only standard headers the firmware may use
    for inc in re.findall(r"#include\s*<([^>]+)>", code):
        assert inc in ("stdint.h", "stddef.h"), f"{path.name} includes <{inc}>"


def test_the_firmware_compiles_without_warning_even_with_conversion_checks(tmp_path):
    for src in SOURCES:
        proc = subprocess.run(["gcc", *STRICT, "-O2", "-c", str(src), "-o",
                               str(tmp_path / (src.stem + ".o"))], capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def _call_graph(tmp_path: Path) -> tuple[dict[str, set[str]], set[str]]:
    """Callees of every function, and the set of functions defined in firmware/src."""
    graph: dict[str, set[str]] = {}
    defined: set[str] = set()
    for src in SOURCES:
        subprocess.run(["gcc", *STRICT, "-O0", "-fcallgraph-info", "-c", str(src), "-o",
                        str(tmp_path / (src.stem + ".o"))], check=True, cwd=tmp_path)
        text = (tmp_path / (src.stem + ".ci")).read_text()
        for node, rest in re.findall(r'node: \{ title: "([^"]+)"([^\n]*)', text):
            graph.setdefault(node.rsplit(":", 1)[-1], set())
            if "shape : ellipse" not in rest:  # gcc marks declared-only functions so
                defined.add(node.rsplit(":", 1)[-1])
        for a, b in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            graph.setdefault(a.rsplit(":", 1)[-1], set()).add(b.rsplit(":", 1)[-1])
    return graph, defined


def _depth(graph: dict[str, set[str]], fn: str, path: tuple[str, ...] = ()) -> int:
    assert fn not in path, f"recursion: {' -> '.join(path + (fn,))}"
    return 1 + max((_depth(graph, callee, path + (fn,)) for callee in graph.get(fn, ())), default=0)


def test_call_depths_fit_the_pic_hardware_stack(tmp_path):
    """8 levels shared by main's calls and the interrupt: entry points called from main may
    nest 4 deep (themselves included), the ISR's entry point 2 deep."""
    graph, defined = _call_graph(tmp_path)
    called = set().union(*graph.values())
    assert not any("indirect" in c for c in called), "function pointer call"
    assert called <= defined, f"calls outside firmware/src: {called - defined}"
    assert len(defined) > 40
    assert _depth(graph, "app_fast_tick") <= 2
    for entry in ("app_init", "app_control_tick", "params_set", "params_checksum"):
        assert _depth(graph, entry) <= 4, entry
    # the board drains the UART from its main loop or TX interrupt: keep that path a leaf
    assert _depth(graph, "uartq_pop") == 1 and _depth(graph, "uartq_count") == 1


def _module_graph(tmp_path: Path) -> dict[str, set[str]]:
    """Which firmware/src modules (file stems) call functions of which other modules."""
    graph, _ = _call_graph(tmp_path)
    owner: dict[str, str] = {}
    for src in SOURCES:
        text = (tmp_path / (src.stem + ".ci")).read_text()
        for node, rest in re.findall(r'node: \{ title: "([^"]+)"([^\n]*)', text):
            if "shape : ellipse" not in rest and not node.endswith(".c"):
                owner[node.rsplit(":", 1)[-1]] = src.stem
    modules: dict[str, set[str]] = {src.stem: set() for src in SOURCES}
    for fn, callees in graph.items():
        if fn in owner:
            modules[owner[fn]] |= {owner[c] for c in callees if c in owner and owner[c] != owner[fn]}
    return modules


def test_app_only_schedules_and_the_modules_call_one_way(tmp_path):
    """QP/C's rule (docs/firmware.md "Modules"): app.c calls the modules, no module calls
    app.c (only the boards do), and the modules' calls among themselves have no circle, so
    the telemetry frame is assembled from accessors of the modules below it."""
    modules = _module_graph(tmp_path)
    callers_of_app = {m for m, callees in modules.items() if "app" in callees}
    assert callers_of_app == set(), f"{callers_of_app} call app.c"
    assert {"telemetry", "valves", "switches", "controller", "params"} <= modules["app"]
    assert {"valves", "switches", "controller", "params", "encoder", "gyro", "uartq"} <= modules["telemetry"]
    done: set[str] = set()

    def visit(m: str, path: tuple[str, ...]) -> None:
        assert m not in path, f"a circle of modules: {' -> '.join(path + (m,))}"
        if m not in done:
            for callee in modules[m]:
                visit(callee, path + (m,))
            done.add(m)

    for m in modules:
        visit(m, ())
