"""The library's layers: a lower layer never imports a higher one, and no modules import each other
in a cycle (lazy imports inside functions count too: they are how cycles hide).

From the bottom: ``core``, ``mesh``, ``light``, ``texture``, ``render``, ``stage2``, ``client``,
then the entry points at the top (``flashtex/cli.py``, ``demo.py``, ``__main__.py``). The bench
scripts are checked for cycles the same way.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

from comfy_server import REPO

LAYERS = ("core", "mesh", "light", "texture", "render", "stage2", "client")
TOP = len(LAYERS)  # flashtex/cli.py, demo.py, __main__.py


def module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imports_of(root: Path) -> dict[str, set[str]]:
    """Every module of the package at ``root`` and the package modules it imports, anywhere in it."""
    graph: dict[str, set[str]] = {}
    modules = {module_name(root, p): p for p in root.rglob("*.py")}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                candidates = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            found |= {c for c in candidates if c in modules and c != name}
        graph[name] = found
    return graph


def layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) > 2 or (len(parts) == 2 and parts[1] in LAYERS):
        return LAYERS.index(parts[1])
    return TOP


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Imports of a higher layer from a lower one, as ``"importer -> imported"``."""
    return sorted(f"{a} -> {b}" for a, deps in graph.items() for b in deps if layer(b) > layer(a))


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_layer_imports_a_higher_one():
    graph = imports_of(REPO / "flashtex")
    assert {m.split(".")[1] for m in graph if m.count(".") >= 2} == set(LAYERS)  # every layer is seen
    assert violations(graph) == []


def test_no_import_cycles_in_the_library_or_the_benches():
    assert cycles(imports_of(REPO / "flashtex")) == []
    bench = {p.stem: p for p in (REPO / "bench").glob("*.py")}
    graph = {
        name: {
            a.name if isinstance(n, ast.Import) else n.module
            for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Import | ast.ImportFrom)
            for a in (n.names if isinstance(n, ast.Import) else [n])
        }
        & set(bench)
        for name, path in bench.items()
    }
    assert cycles(graph) == []


def test_a_planted_upward_import_and_cycle_are_caught(tmp_path):
    copy = tmp_path / "flashtex"
    shutil.copytree(REPO / "flashtex", copy, ignore=shutil.ignore_patterns("__pycache__"))
    checks = copy / "core" / "checks.py"
    checks.write_text(checks.read_text() + "\n\ndef _planted():\n    from ..render import cameras  # noqa\n")
    graph = imports_of(copy)
    assert violations(graph) == [
        "flashtex.core.checks -> flashtex.render",  # the package's __init__ runs first
        "flashtex.core.checks -> flashtex.render.cameras",
    ]
    # cameras imports checks, so the planted import also closes a cycle.
    assert ["flashtex.core.checks", "flashtex.render.cameras"] in cycles(graph)
