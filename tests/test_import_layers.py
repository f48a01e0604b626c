"""The Python layers point one way (docs/architecture.md, "Layers").

Read from the source with `ast`: every `import` and `from ... import`, at module level or
inside a function (a lazy import that hides a circle is still a circle), under
`TYPE_CHECKING` too. A module may import only from its own layer or one below it, and the
graph of modules has no circle.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# Each folder and the package name the build maps it to (meson.build).
PACKAGES = {"maxloop": "maxloop", "core": "maxloop.core", "binding": "maxloop.firmware",
            "sim": "maxloop.sim", "host": "maxloop.host"}

# Bottom first. A module belongs to the layer of the longest prefix that names it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("maxloop.core",),
    ("maxloop.firmware",),
    ("maxloop.sim.plant", "maxloop.sim.pointmass"),
    ("maxloop.sim.loop",),
    ("maxloop.sim.studies", "maxloop.sim.bench"),
    ("maxloop.host",),
    ("maxloop.host.commands",),
    ("maxloop.host.cli",),
    ("maxloop",),          # the package root: the public API, on top of everything
)


def layer_of(module: str) -> int:
    if module == "maxloop.sim":   # the package itself (an empty __init__): below its wings
        return 2
    best, best_len = -1, -1
    for rank, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = rank, len(prefix)
    return best


def module_name(path: Path) -> str:
    folder, *parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts and parts[-1] == "__init__":
        parts.pop()
    return ".".join([PACKAGES[folder], *parts])


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for folder in PACKAGES for p in sorted((ROOT / folder).rglob("*.py"))}


def imports_of(module: str, path: Path, known: set[str]) -> set[str]:
    """The project modules `module` imports, resolved to module names (a `from pkg import
    name` that names a submodule counts as importing that submodule)."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".") if is_pkg else module.split(".")[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            # the longest known module that is `name` or contains it
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != module:
                out.add(name)
    return out


def import_graph() -> dict[str, set[str]]:
    mods = project_modules()
    known = set(mods)
    return {m: imports_of(m, p, known) for m, p in mods.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of the graph (as a path that returns to its start), or None."""
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        colour[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            # a package's __init__ importing its own submodules is how a package is made,
            # not a circle through the submodule
            if colour.get(nxt) == 1 and not node.startswith(nxt + "."):
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in colour:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        colour[node] = 2
        return None

    for start in sorted(graph):
        if start not in colour:
            found = visit(start)
            if found:
                return found
    return None


def test_every_module_has_a_layer() -> None:
    unplaced = [m for m in project_modules() if layer_of(m) < 0]
    assert not unplaced, f"modules outside every layer of LAYERS: {unplaced}"


def test_no_import_points_up_a_layer() -> None:
    back = [f"{m} (layer {layer_of(m)}) imports {d} (layer {layer_of(d)})"
            for m, deps in sorted(import_graph().items()) for d in sorted(deps)
            if layer_of(d) > layer_of(m)]
    assert not back, "back-arrows:\n" + "\n".join(back)


def test_no_circle() -> None:
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in import_graph().items()}
    cycle = find_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(cycle or [])


def imports_from_tests(path: Path) -> set[str]:
    """The top-level names under tests/ a module imports (`oracle`, `fw_model`, ...)."""
    local = ({p.stem for p in (ROOT / "tests").glob("*.py")}
             | {p.name for p in (ROOT / "tests").iterdir() if p.is_dir()})
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
        out |= {n.split(".")[0] for n in names} & (local | {"tests"})
    return out


def test_product_code_imports_nothing_of_the_tests() -> None:
    """The per-step oracles (tests/oracle/) and the firmware's model are the tests' own: no
    product module leans on them (nothing in the product computes a step twice)."""
    leaning = {m: sorted(imports_from_tests(p)) for m, p in project_modules().items() if imports_from_tests(p)}
    assert not leaning, f"product modules importing tests/: {leaning}"
    # and the check sees such an import where there is one
    assert "oracle" in imports_from_tests(ROOT / "tests" / "test_loop_native.py")


# The checks above must be able to fail: they do on a graph that has what they forbid.
def test_checker_sees_a_circle_and_a_back_arrow(tmp_path: Path) -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None
    assert layer_of("maxloop.sim.plant.robot") < layer_of("maxloop.sim.loop.cosim") < layer_of("maxloop.host.commands.sim")
    lazy = tmp_path / "lazy.py"
    lazy.write_text("def f():\n    from maxloop.sim.loop.cosim import Cosim\n    return Cosim\n")
    assert imports_of("maxloop.sim.plant.lazy", lazy, {"maxloop.sim.loop.cosim", "maxloop.sim.loop"}) == {"maxloop.sim.loop.cosim"}


@pytest.mark.parametrize("folder", PACKAGES)
def test_packages_exist(folder: str) -> None:
    assert (ROOT / folder / "__init__.py").is_file()
