"""The import contract of docs/architecture.md, checked over every import statement in the package:
module level, inside functions and under ``TYPE_CHECKING`` alike (an AST walk, not an import of
the package, so a lazy import cannot hide an edge).

1. Layers: a module may import its own package and the layers below, never a layer above nor
   another unit of its own layer (``inputs`` and ``path`` are independent of each other).
2. No cycles between modules (``from pkg import sub`` counts as an edge to ``pkg.sub``; importing
   a submodule runs its package's ``__init__`` first, which is why a reader imports shared types
   from a module of its own and not from the package that registers it).
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3] / "redundpost"

LAYERS: list[tuple[str, ...]] = [
    ("errors", "signals"),
    ("native", "rotations", "cachedir", "files"),
    ("program",),
    ("machine",),
    ("inputs", "path"),
    ("solver",),
    ("pipeline",),
    ("dialects",),
    ("feedlimit", "timeoptimal"),
    ("quality",),
    ("jobs",),
    ("cli",),
]
"""Lowest first. Each entry is a top-level module or package of ``redundpost``."""

def _module_name(path: Path) -> str:
    parts = ["redundpost", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@functools.cache
def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _imports(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int]]:
    """Every ``redundpost`` module imported anywhere in ``path``, with the line."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in modules]
            found += [(s, node.lineno) for s in subs] or [(target, node.lineno)]
    return [(t, line) for t, line in found if t == "redundpost" or t.startswith("redundpost.")]


def _resolve(target: str, modules: dict[str, Path]) -> str:
    while target not in modules and "." in target:
        target = target.rpartition(".")[0]
    return target


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


@functools.cache
def _edges() -> list[tuple[str, str, int]]:
    modules = _modules()
    return [(m, _resolve(t, modules), line) for m, p in modules.items() for t, line in _imports(m, p, modules)
            if _resolve(t, modules) != m]


LAYER_OF = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def test_every_module_has_a_layer():
    units = {_unit(m) for m in _modules()} - {""}
    assert units <= set(LAYER_OF), f"modules outside the contract: {sorted(units - set(LAYER_OF))}"


def test_no_import_goes_up_a_layer():
    bad = [f"{ROOT.parent / m.replace('.', '/')}.py:{line}: {m} imports {t}"
           for m, t, line in _edges()
           if _unit(m) and _unit(t) and _unit(m) != _unit(t) and LAYER_OF[_unit(t)] >= LAYER_OF[_unit(m)]]
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_no_import_cycles():
    graph: dict[str, set[str]] = {m: set() for m in _modules()}
    for m, t, _ in _edges():
        if t in graph:
            graph[m].add(t)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_the_contract_sees_imports_inside_functions(tmp_path):
    """The walk finds an import in a function body and under TYPE_CHECKING (a check that sees only
    module-level imports would pass a package whose lazy imports go up the layers)."""
    src = tmp_path / "m.py"
    src.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import redundpost.cli\n"
                   "def f():\n    from redundpost.quality import verify\n", encoding="utf-8")
    modules = _modules()
    found = {t for t, _ in _imports("redundpost.path.m", src, modules)}
    assert found == {"redundpost.cli", "redundpost.quality.verify"}
