"""The project's own source a stage's results depend on, read from its import graph.

A stage's cache key covers what :func:`walk` finds from the stage's ``code`` roots
(``stages.registry.Stage.code``: ``"module:function"``, the task and, for a bpy stage, the bpy
host's operation it runs; or a whole ``"module"``), within the project's two packages
(``phong_pipeline``, ``phong_approx``; numpy, bpy, Dask are versioned apart or not at all):

* a function covers the module-level names it uses (functions, classes, assignments: an
  ``ast.Name``), transitively, and the project modules it imports, at the top or inside a function;
* of an imported module, what the importer uses: ``from m import f`` → ``f``; ``import m`` or
  ``from p import m`` → the attributes it reads of ``m`` (``m.f``; any other use: all of ``m``);
* a module whose function or class is covered is covered whole (its file's hash), with what its
  top level runs on import (imports, and the ``__init__.py`` of the packages above it); a module
  read for upper-case constants alone (``from m import LIMIT``) contributes their assignments;
* the data files a module reads beside itself: ``Path(__file__).with_name("flipcore.c")``.

So a comparison's key covers the FLIP kernel, a POV-Ray reference's only the image writers of
the same module. The bpy host's child serves every bpy stage's operation from its
``if __name__ == "__main__":`` block: that block of the :data:`HOSTS` is not followed, each stage
names its own operation as a root. :data:`NOT_RESULTS`:
functions whose imports make no result (``stages.abilities``: what a worker can run, asked for
routing); :data:`DESCRIPTIONS` (the stage registry) are read for data: adding a stage re-renders
nothing. The graph is read with :mod:`ast`, without importing anything.
"""

from __future__ import annotations

import ast
import functools
from dataclasses import dataclass, field
from pathlib import Path

import phong_approx

PACKAGES = {"phong_pipeline": Path(__file__).resolve().parents[1],
            "phong_approx": Path(phong_approx.__file__).resolve().parent}
HOSTS = frozenset({"phong_pipeline.stages.bpy_host"})
NOT_RESULTS = {"phong_pipeline.stages": frozenset({"abilities"})}
DESCRIPTIONS = frozenset({"phong_pipeline.stages.registry"})
ALL, TOP = "*", ""  # a use of a whole module; what its top level runs


def path_of(module: str) -> Path | None:
    """The source file of a module of the project's packages (a package: its ``__init__.py``)."""
    top, *rest = module.split(".")
    if top not in PACKAGES or not all(rest):
        return None
    return _path_in(PACKAGES[top], tuple(rest))


@functools.lru_cache(maxsize=4096)
def _path_in(root: Path, rest: tuple) -> Path | None:
    p = root.joinpath(*rest)
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return p.with_suffix(".py") if p.with_suffix(".py").is_file() else None


@dataclass
class _Unit:
    """A part of a module: one top-level definition, or its other top-level statements (TOP)."""

    edges: list = field(default_factory=list)  # (module, name | ALL | TOP)
    names: set = field(default_factory=set)  # the module's own names it uses
    data: set = field(default_factory=set)
    constant: bool = False  # an upper-case assignment


@dataclass
class _Module:
    units: dict  # name -> _Unit (TOP: the rest)


def _is_main_guard(st) -> bool:
    t = st.test if isinstance(st, ast.If) else None
    return (isinstance(t, ast.Compare) and isinstance(t.left, ast.Name) and t.left.id == "__name__"
            and any(isinstance(c, ast.Constant) and c.value == "__main__" for c in t.comparators))


def _uses(tree) -> dict:
    """alias -> the attributes read of it, or ALL if it is used otherwise."""
    attr_of = {id(n.value): n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
               and isinstance(n.value, ast.Name)}
    out: dict = {}
    for n in ast.walk(tree):
        if isinstance(n, ast.Name):
            a = attr_of.get(id(n))
            if a is None:
                out[n.id] = ALL
            elif out.get(n.id) != ALL:
                out.setdefault(n.id, set()).add(a)
    return out


@functools.cache
def _parse(path: Path, mtime_ns: int, module: str) -> _Module:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    uses = _uses(tree)
    groups: dict = {TOP: []}
    for st in tree.body:
        if isinstance(st, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            groups.setdefault(st.name, []).append(st)
        elif isinstance(st, ast.Assign | ast.AnnAssign) and all(
                isinstance(t, ast.Name) for t in (st.targets if isinstance(st, ast.Assign) else [st.target])):
            for t in st.targets if isinstance(st, ast.Assign) else [st.target]:
                groups.setdefault(t.id, []).append(st)
        elif not (module in HOSTS and _is_main_guard(st)):
            groups[TOP].append(st)
    units = {}
    for name, stmts in groups.items():
        u = _Unit(constant=name.isupper() and all(isinstance(s, ast.Assign | ast.AnnAssign) for s in stmts))
        skip = NOT_RESULTS.get(module, frozenset())
        for st in stmts:
            for n in ast.walk(st) if name not in skip else ():
                _read(n, u, package, uses, path)
        u.names &= set(groups) - {TOP, name}
        units[name] = u
    return _Module(units)


def _read(n, u: _Unit, package: str, uses: dict, path: Path) -> None:
    if isinstance(n, ast.Name):
        u.names.add(n.id)
    elif isinstance(n, ast.Import):
        for a in n.names:
            u.edges += _parents(a.name)
            u.edges.append((a.name, ALL if a.asname is None else uses.get(a.asname, set())))
    elif isinstance(n, ast.ImportFrom):
        if n.level:
            parts = package.split(".")
            base = ".".join(parts[:len(parts) - (n.level - 1)] + ([n.module] if n.module else []))
        else:
            base = n.module or ""
        u.edges += _parents(base)
        for a in n.names:
            bound = a.asname or a.name
            if a.name == "*":
                u.edges.append((base, ALL))
            elif path_of(f"{base}.{a.name}"):  # a submodule: what is read of it
                u.edges += [(base, TOP), (f"{base}.{a.name}", uses.get(bound, set()))]
            else:
                u.edges.append((base, a.name))
    elif (isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr == "with_name"
          and n.args and isinstance(n.args[0], ast.Constant) and isinstance(n.args[0].value, str)):
        f = path.with_name(n.args[0].value)
        if f.is_file():
            u.data.add(f)


def _parents(module: str) -> list:
    """Importing ``a.b.c`` runs the top level of the packages ``a`` and ``a.b`` (and of ``a.b.c``
    itself, covered with whatever of it is used)."""
    parts = module.split(".")
    return [(".".join(parts[:i]), TOP) for i in range(1, len(parts))]


def _info(module: str) -> _Module | None:
    p = path_of(module)
    return None if p is None or module in DESCRIPTIONS else _parse(p, p.stat().st_mtime_ns, module)


def walk(roots) -> tuple[list, dict]:
    """(the files covered whole, sorted; {module: constant names} of the modules read for
    constants alone) from ``roots`` (module doc)."""
    done: set = set()
    whole: set = set()
    consts: dict = {}
    data: set = set()
    todo: list = []
    for root in roots:
        module, _, fn = root.partition(":")
        info = _info(module)
        if info is None or (fn and fn not in info.units):
            raise ValueError(f"code root {root!r}: no {'function ' + fn + ' in ' if fn else ''}module {module!r}"
                             f" of {', '.join(PACKAGES)}")
        todo += [(module, TOP), (module, fn or ALL)]
    while todo:
        module, what = todo.pop()
        if isinstance(what, str) and (module, what) in done:
            continue
        info = _info(module)
        if info is None:
            continue
        if what == ALL or isinstance(what, set):
            todo += [(module, n) for n in (info.units if what == ALL else what)]
            continue
        if what not in info.units:  # a name its top level binds (an import, a loop): that part
            what = TOP
        if (module, what) in done:
            continue
        done.add((module, what))
        u = info.units[what]
        if u.constant:
            consts.setdefault(module, set()).add(what)
        else:
            whole.add(module)
            todo.append((module, TOP))
        todo += u.edges + [(module, n) for n in u.names]
        data |= u.data
    return (sorted({path_of(m) for m in whole} | data),
            {m: c for m, c in consts.items() if m not in whole})


def files(roots) -> list[Path]:
    """The files the ``roots`` cover whole (:func:`walk`)."""
    return walk(roots)[0]


def _where(p: Path) -> str:
    for name, root in PACKAGES.items():
        if p.is_relative_to(root):
            return f"{name}/{p.relative_to(root)}"
    return str(p)


def _constant_source(module: str, names) -> str:
    tree = ast.parse(path_of(module).read_text(encoding="utf-8"))
    keep = [st for st in tree.body if isinstance(st, ast.Assign | ast.AnnAssign) and any(
        isinstance(t, ast.Name) and t.id in names for t in (st.targets if isinstance(st, ast.Assign) else [st.target]))]
    return "\n".join(ast.unparse(st) for st in keep)


def version(roots, hash_file) -> str:
    """Hash of what :func:`walk` finds: each whole file's place in its package and content, and
    the source of the constants read of the other modules."""
    from .cache import hash_obj

    whole, consts = walk(roots)
    return hash_obj({"files": [[_where(p), hash_file(p)] for p in whole],
                     "constants": [[_where(path_of(m)), _constant_source(m, c)] for m, c in sorted(consts.items())]})
