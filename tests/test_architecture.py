"""The package's shape: no import cycle (function-local imports counted), errors in one home.

The import graph has an edge ``A -> B`` for every ``import B`` / ``from B import x`` anywhere
in module ``A`` (top level, inside functions, under ``TYPE_CHECKING``), where ``B`` is the most
specific cableid module named (``from cableid.io import reader`` is an edge to
``cableid.io.reader``). A package's implicit import of its parent is not an edge.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import cableid

PACKAGE = Path(cableid.__file__).resolve().parent


def _modules() -> dict[str, Path]:
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def _resolve(name: str, mods: dict[str, Path]) -> str | None:
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """``{module: {imported cableid modules}}`` over every import statement in the package."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod if is_pkg else mod.rpartition(".")[0]
                    for _ in range(node.level - 1):
                        base = base.rpartition(".")[0]
                    src = f"{base}.{node.module}" if node.module else base
                else:
                    src = node.module or ""
                targets = [f"{src}.{a.name}" for a in node.names]
            for t in targets:
                if not t.startswith("cableid"):
                    continue
                r = _resolve(t, mods)
                if r is not None and r != mod:
                    graph[mod].add(r)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a list of modules (first == last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return [*stack[stack.index(n):], n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_no_import_cycle() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_cycle_finder_finds_a_planted_cycle() -> None:
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}
    assert find_cycle(g) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_module_inside_imports_the_face() -> None:
    """The face (``cableid/__init__.py``) imports the layers; nothing below imports it back."""
    offenders = sorted(m for m, deps in import_graph().items() if m != "cableid" and
                       "cableid" in deps)
    assert offenders == []


def test_every_error_class_lives_in_errors_py() -> None:
    """One home for errors: no exception class is defined outside ``cableid/errors.py``."""
    found = []
    for mod, path in _modules().items():
        if mod == "cableid.errors":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef) and any(
                isinstance(b, ast.Name) and (b.id.endswith("Error") or b.id == "Exception")
                for b in node.bases
            ):
                found.append(f"{mod}.{node.name}")
    assert found == []


@pytest.mark.parametrize("name", ["ValueError", "RuntimeError"])
def test_no_plain_builtin_error_is_raised(name: str) -> None:
    """Bad input raises a CableidError subclass (which also subclasses the built-in), never a
    bare built-in exception."""
    found = []
    for mod, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(exc, ast.Name) and exc.id == name:
                    found.append(f"{mod}:{node.lineno}")
    assert found == []


def test_a_cli_call_does_not_import_what_it_may_not_need() -> None:
    """``cableid identify`` with a bad input stops before any work: importing the CLI and the
    identification must not load scipy.optimize, scipy.special, scipy.stats, scipy.signal,
    filterpy, pandas, matplotlib or numba (each costs a fraction of a second on every CLI
    call; the suite makes a few hundred)."""
    heavy = ("scipy.optimize", "scipy.special", "scipy.stats", "scipy.signal", "filterpy",
             "pandas", "matplotlib", "numba")
    code = ("import sys, cableid.cli, cableid.identification.api; "
            f"print(' '.join(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.split() == []
