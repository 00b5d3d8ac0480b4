"""The layout's rules, checked on the source (tests/test_layout.py): import cycles, private names.

Modules are found under roots ``{package: folder}``; imports are read with ast, module-level and
inside functions alike (a function's import is a cycle all the same once it runs).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def modules(roots: dict) -> dict:
    """``{dotted name: (path, is_package)}`` of every module under ``roots``."""
    out = {}
    for pkg, root in roots.items():
        for p in sorted(Path(root).rglob("*.py")):
            rel = p.relative_to(root).with_suffix("").parts
            name = ".".join((pkg, *rel[:-1])) if rel[-1] == "__init__" else ".".join((pkg, *rel))
            out[name] = (p, rel[-1] == "__init__")
    return out


def _imports(name: str, path: Path, is_pkg: bool, mods: dict):
    """(node, imported module or None, the name bound, the name imported) of every import in a module."""
    pkg = name if is_pkg else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            base = pkg.split(".")
            if node.level > 1:
                base = base[:-(node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else [])) if node.level else (node.module or "")
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in mods:  # `from pkg import module`
                    yield node, sub, a.asname or a.name, None
                elif target in mods:  # `from module import name`
                    yield node, target, a.asname or a.name, a.name
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in mods:
                    yield node, a.name, a.asname or a.name, None


def import_graph(roots: dict) -> dict:
    """``{module: {modules it imports}}`` (a package's ``__init__`` is not an edge of its own modules)."""
    mods = modules(roots)
    graph = {m: set() for m in mods}
    for m, (p, is_pkg) in mods.items():
        for _node, target, _bound, _name in _imports(m, p, is_pkg, mods):
            if target != m and not m.startswith(target + "."):
                graph[m].add(target)
    return graph


def cycles(graph: dict) -> list:
    """The import cycles: strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph) + 100))

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def private_uses(roots: dict) -> list:
    """``"module:line: other._name"`` wherever a module uses another module's private (underscore) name:
    ``from other import _name`` or ``other._name`` on a module it imported."""
    mods = modules(roots)
    out = []
    for m, (p, is_pkg) in mods.items():
        bound = {}
        for node, target, name_bound, name in _imports(m, p, is_pkg, mods):
            if target == m:
                continue
            if name is not None:
                if name.startswith("_") and not name.startswith("__"):
                    out.append(f"{m}:{node.lineno}: {target}.{name}")
            else:
                bound[name_bound] = target
        for node in ast.walk(ast.parse(p.read_text())):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                out.append(f"{m}:{node.lineno}: {bound[node.value.id]}.{node.attr}")
    return sorted(set(out))


def upward_imports(roots: dict, lower: tuple, upper: tuple) -> list:
    """``"module:line: imported"`` wherever a module of a ``lower`` package imports one of an ``upper``
    package (dotted prefixes), at module level or inside a function."""
    mods = modules(roots)

    def under(name, prefixes):
        return any(name == p or name.startswith(p + ".") for p in prefixes)

    out = []
    for m, (p, is_pkg) in mods.items():
        if not under(m, lower):
            continue
        for node, target, _bound, _name in _imports(m, p, is_pkg, mods):
            if under(target, upper):
                out.append(f"{m}:{node.lineno}: {target}")
    return sorted(set(out))
