"""The house's layout: dependencies point one way, fullfe <- rom <- analysis, and inside each
package its rooms (subpackages) stand in one order, each importing only the rooms below it; no
module imports another that imports it back, not even from inside a function; tests/ mirrors
the packages."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fullfe", "rom", "analysis")
FORBIDDEN = {"fullfe": {"rom", "analysis"}, "rom": {"analysis"}}
ROOMS = {
    "fullfe": ("base", "materials", "fem", "muscle", "runs", "verification", "bench"),
    "rom": ("estimate", "reduced", "reduction", "training", "inference", "bench"),
    "analysis": ("findings", "figures", "report", "studies", "explore"),
}
"""Each package's rooms, from the ground up. A module at a package's top (``rom/query.py``,
``analysis/cli.py``) stands above every room of its package; ``data`` holds no code."""


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def imports(name: str) -> set[str]:
    """The project's modules that ``name`` imports anywhere in it (at the top or inside a
    function), relative imports resolved."""
    path = MODULES[name]
    here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(here[:len(here) - node.level + 1] + ([base] if base else []))
            found = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                     for a in node.names]
        else:
            continue
        out |= {m for m in found if m in MODULES and m != name}
    return out


GRAPH = {name: imports(name) for name in MODULES}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_upward_imports(package):
    bad = [f"{m} -> {d}" for m, deps in GRAPH.items() if m.split(".")[0] == package
           for d in deps if d.split(".")[0] in FORBIDDEN[package]]
    assert not bad, f"{package} must not import {FORBIDDEN[package]}: {bad}"


def _rank(name: str) -> float:
    """A module's place in its package: its room's index; the package's face (its
    ``__init__``) below everything, a module at the top above every room."""
    parts = name.split(".")
    if len(parts) == 1:
        return -1
    rooms = ROOMS[parts[0]]
    if parts[1] in rooms:
        return rooms.index(parts[1])
    return len(rooms)


@pytest.mark.parametrize("package", PACKAGES)
def test_rooms_import_only_the_rooms_below(package):
    bad = [f"{m} -> {d}" for m, deps in GRAPH.items() if m.split(".")[0] == package
           for d in deps if d.split(".")[0] == package and len(m.split(".")) > 1
           and _rank(d) > _rank(m)]
    assert not bad, f"imports that run up the order {ROOMS[package]}: {bad}"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_module_lives_in_a_room_or_at_the_top(package):
    """No room outside the order, and no module more than one room deep."""
    stray = [m for m in MODULES if m.split(".")[0] == package and len(m.split(".")) > 2
             and (m.split(".")[1] not in ROOMS[package] or len(m.split(".")) > 3)]
    folders = {p.name for p in (ROOT / package).iterdir() if (p / "__init__.py").is_file()}
    assert not stray and folders - {"data"} == set(ROOMS[package]), (stray, folders)


def test_no_import_cycle():
    """Not even one closed by an import inside a function."""
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = "open"
        for d in sorted(GRAPH[m]):
            if state.get(d) == "open":
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = "done"

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])
    assert not cycles, cycles


def test_tests_mirror_the_packages():
    """A test file of a package's code lives in tests/<package>/; only the house's own checks
    (this file, the README's) stand at the top."""
    top = sorted(p.name for p in (ROOT / "tests").glob("test_*.py"))
    folders = sorted(p.name for p in (ROOT / "tests").iterdir()
                     if p.is_dir() and (p / "__init__.py").is_file())
    assert top == ["test_layering.py", "test_readme.py"] and folders == sorted(PACKAGES)
    assert all(list((ROOT / "tests" / pkg).glob("test_*.py")) for pkg in PACKAGES)
