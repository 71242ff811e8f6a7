"""No import circles between the package's modules.

Every ``import`` and ``from ... import`` statement of every module is read with `ast`, those
inside functions too (a function-level import defers a circle to run time, it does not remove
it). `from .a import b` is an edge to module `a.b` when that is a module, else to `a`; the
packages a module sits in are not edges (Python imports them first, but they import it back
only through what their own `__init__` names, which is an edge of its own).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "taichi_vox"
ROOT = PACKAGE.name


def module_names() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its own name, for __init__.py)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = (ROOT, *path.relative_to(PACKAGE).with_suffix("").parts)
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def import_edges(modules: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the package modules it imports, at any level of its code."""
    edges: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                # `from p import m` of a module m is an edge to m alone; of a name, to p
                targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in modules else source for a in node.names]
            else:
                continue
            edges[name] |= {t for t in targets if t in modules and t != name}
    return edges


def import_circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles = []

    def visit(v: str) -> None:  # recursion depth is bounded by the package's ~150 modules
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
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
                circles.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return sorted(circles)


def test_the_scan_finds_a_circle_through_a_function_level_import():
    """The scan itself: a -> b at module level, b -> a inside a function, is one circle."""
    edges = {"p.a": {"p.b"}, "p.b": {"p.a"}, "p.c": {"p.a"}}
    assert import_circles(edges) == [["p.a", "p.b"]]
    assert import_circles({"p.a": {"p.b"}, "p.b": set()}) == []
    tree = ast.parse("def f():\n    from .a import thing\n")
    assert any(isinstance(n, ast.ImportFrom) and n.module == "a" for n in ast.walk(tree))


def test_the_scan_sees_the_package_and_its_function_level_imports():
    modules = module_names()
    edges = import_edges(modules)
    assert len(modules) > 80
    # evaluation imports the simulation at module level; analysis.landscape the evo storage
    assert f"{ROOT}.kernels.simulation" in edges[f"{ROOT}.evaluation"]
    # cli.ppo imports learn.run inside its command function only
    assert f"{ROOT}.learn.run" in edges[f"{ROOT}.cli.ppo"]


def test_no_import_circle():
    circles = import_circles(import_edges(module_names()))
    assert not circles, f"{len(circles)} import circle(s): " + "; ".join(" <-> ".join(c) for c in circles)
