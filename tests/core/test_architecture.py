"""The house rules of the layout (issue 18, docs/architecture.md), read from the source with ast:
each layer imports only the layers below it, no module imports itself back through others, and
no function is longer than 150 lines. Imports inside functions count (a lazy import is still a
dependency); imports under ``if TYPE_CHECKING:`` do not (types only, never run)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "windcli"

#: the layers from the ground up (README "Layout"): a module may import its own layer and those
#: before it
LAYERS = (
    "core",
    "turbine",
    "network",
    "resource",
    "optimize",
    "dispatch",
    "capability",
    ("dynamics", "sweep", "studies"),  # siblings: none imports another
    "api",
    "cli",
)
RANK = {
    name: i
    for i, layer in enumerate(LAYERS)
    for name in ((layer,) if isinstance(layer, str) else layer)
}
MAX_FUNCTION_LINES = 150


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    return skip


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, the windcli module imported) of every import that runs."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _type_checking_nodes(tree)
    found = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # "from windcli.x import y": y may be a module of windcli.x
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    out = []
    for line, name in found:
        while name and name not in MODULES:
            name = name.rpartition(".")[0]
        if name.startswith("windcli.") or name == "windcli":
            out.append((line, name))
    return out


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_each_layer_imports_only_the_layers_below() -> None:
    wrong = []
    for module, path in MODULES.items():
        mine = _layer(module)
        if mine not in RANK:
            continue
        for line, target in _imports(path):
            theirs = _layer(target)
            if theirs in RANK and theirs != mine and RANK[theirs] >= RANK[mine]:
                wrong.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {target}")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle() -> None:
    """Tarjan's strongly connected components of the module graph: every one a single module."""
    graph = {
        m: {t for _, t in _imports(p) if t != m and t != "windcli" and not m.startswith(t + ".")}
        for m, p in MODULES.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, cycles


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_function_over_150_lines(module: str) -> None:
    """A longer function is a loop of named steps waiting to be written (the house style)."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    long = [
        f"{n.name} ({n.end_lineno - n.lineno + 1} lines, line {n.lineno})"
        for n in ast.walk(tree)
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
        and n.end_lineno is not None
        and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, long


def test_the_checks_can_fail(tmp_path: Path) -> None:
    """The import reader sees an import inside a function and skips one under TYPE_CHECKING."""
    src = tmp_path / "m.py"
    src.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from windcli.cli import render\n"
        "def f():\n    from windcli.api import dispatch\n"
    )
    assert _imports(src) == [(5, "windcli.api")]
