"""Test tiers: what each test needs, found from the helpers and fixtures it uses.

A helper that starts something real says so once, with ``@needs("blender", "povray")`` on the function
(or ``TIERS = {...}`` at the top of a helper module, for every name in it). ``conftest.py`` walks each
test's code, the fixtures it asks for and the test-suite functions they call, collects those tiers and
marks the test with them; a test that needs none of them is ``unit``. In the unit tier
(``make test-fast``) a guard makes sure of it: a unit test that starts Blender, POV-Ray, a browser, a
cluster or pip fails and names what it started, so a helper that forgot its ``@needs`` is found the
first time its test runs fast.
"""

from __future__ import annotations

import functools
import inspect
import sys
import types
from pathlib import Path

# what each marker means; "unit" is the absence of all the others
KNOWN = {
    "blender": "runs bpy (Blender 5.0) in a child process",
    "lts": "runs the Blender 4.2 / 4.5 LTS interpreters",
    "povray": "runs POV-Ray",
    "cluster": "starts a Dask scheduler and workers (a `phong-approx run` starts an embedded one)",
    "browser": "runs headless Chromium",
    "install": "builds and installs the wheel in a fresh venv (pip, PyPI's packages)",
    "toolchain": "runs compilers and GPU tools (glslang, spirv, nvcc, cuobjdump, a GL device)",
}
UNIT = "unit"
PIPELINE = ("blender", "povray", "cluster")  # what one `phong-approx run` uses
TESTS = Path(__file__).resolve().parent


SHARE = "share:"  # a tiers_of entry that names a result several test modules share (one xdist group)


def needs(*tiers: str, share: str | None = None):
    """Mark a helper or fixture function as needing ``tiers`` (names of KNOWN); ``share`` names what it
    computes once per process for every module that calls it, so that those modules run in one process."""
    unknown = set(tiers) - set(KNOWN)
    if unknown:
        raise ValueError(f"unknown tier(s) {sorted(unknown)}; known: {sorted(KNOWN)}")
    marks = frozenset(tiers) | ({SHARE + share} if share else set())

    def mark(fn):
        fn.__tiers__ = marks | getattr(fn, "__tiers__", frozenset())
        return fn

    return mark


def _in_tests(obj) -> bool:
    if inspect.isclass(obj):
        obj = sys.modules.get(obj.__module__)
    f = getattr(obj, "__file__", None) or getattr(getattr(obj, "__code__", None), "co_filename", None)
    try:
        return f is not None and (Path(f).name.startswith("test_") or Path(f).resolve().is_relative_to(TESTS))
    except (TypeError, ValueError):
        return False


def _codes(code: types.CodeType):
    yield code
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _codes(c)


def _unwrap(obj):
    while isinstance(obj, functools.partial):
        obj = obj.func
    return inspect.unwrap(obj) if callable(obj) else obj


def tiers_of(obj, seen: set | None = None) -> frozenset:
    """Every tier that ``obj`` (a function, class or module of the test suite) needs, transitively."""
    seen = set() if seen is None else seen
    obj = _unwrap(obj)
    if id(obj) in seen:
        return frozenset()
    seen.add(id(obj))
    found = set(getattr(obj, "__tiers__", ()))
    if isinstance(obj, types.ModuleType):
        found |= set(getattr(obj, "TIERS", ()))
        return frozenset(found)
    if inspect.isclass(obj):
        if _in_tests(obj):
            found |= set(getattr(sys.modules.get(obj.__module__), "TIERS", ()))
            for member in vars(obj).values():
                if inspect.isfunction(member):
                    found |= tiers_of(member, seen)
        return frozenset(found)
    code = getattr(obj, "__code__", None)
    if code is None or not _in_tests(obj):
        return frozenset(found)
    globs = getattr(obj, "__globals__", {})
    for c in _codes(code):
        for name in c.co_names:
            g = globs.get(name)
            if g is None:
                continue
            if isinstance(g, types.ModuleType):
                if _in_tests(g):
                    found |= set(getattr(g, "TIERS", ()))
                    # attributes used as module.attr: co_names holds the attribute names too
                    for attr in c.co_names:
                        member = getattr(g, attr, None)
                        if member is not None and member is not g and not isinstance(member, types.ModuleType):
                            found |= tiers_of(member, seen)
                continue
            if inspect.isfunction(g) or inspect.isclass(g) or isinstance(g, functools.partial):
                found |= tiers_of(g, seen)
        module = sys.modules.get(globs.get("__name__", ""))
        if module is not None and _in_tests(module):
            found |= set(getattr(module, "TIERS", ()))
    return frozenset(found)


# --- the unit tier's guard -------------------------------------------------------------------------

FORBIDDEN_PROGRAMS = {
    "povray": "povray", "bwrap": "povray", "chromium": "browser", "chromedriver": "browser",
    "blender": "blender", "dask": "cluster", "dask-scheduler": "cluster", "dask-worker": "cluster",
    "glslangValidator": "toolchain", "spirv-opt": "toolchain", "spirv-val": "toolchain", "nvcc": "toolchain",
    "ptxas": "toolchain", "cuobjdump": "toolchain",
}


def forbidden(argv) -> str | None:
    """Why starting ``argv`` is not a unit test's business (the tier it needs), or None."""
    args = [str(a) for a in argv]
    if not args:
        return None
    for token in (t for a in args for t in a.split()):  # `bash -c "chromium …"` too
        name = Path(token).name
        if name in FORBIDDEN_PROGRAMS:
            return f"{name} ({FORBIDDEN_PROGRAMS[name]})"
        if ".venv-bpy" in token:
            return f"{token} (lts)"
    for i, a in enumerate(args):
        if Path(a).name == "phong-approx" and i + 1 < len(args) and args[i + 1] in ("run", "bench", "cost"):
            return f"phong-approx {args[i + 1]} (blender, povray, cluster)"
        if a in ("pip", "venv") and i > 0 and args[i - 1] == "-m":
            return f"python -m {a} (install)"
        p = Path(a)
        if p.suffix == ".py" and p.parent.name in ("pipeline", "blender") and p.parent.parent.name == "tests":
            return f"{p.parent.name}/{p.name} (blender: a bpy script)"
        if "import bpy" in a or "distributed" in a.split():
            return f"python -c '{a[:40]}…' (blender or cluster)"
    return None


class _NoBpy:
    """A meta-path finder that refuses ``import bpy`` in the test process itself."""

    @staticmethod
    def find_spec(name, path=None, target=None):
        if name == "bpy" and Guard.active:
            raise ImportError("a unit test imported bpy: it needs the 'blender' tier (@needs('blender'))")
        return None


class Guard:
    """Installed once in the unit tier: starting a forbidden program raises in the test that does it."""

    active = False
    installed = False

    @classmethod
    def install(cls) -> None:
        if cls.installed:
            return
        cls.installed = True

        def hook(event, args):
            if not cls.active or event not in ("subprocess.Popen", "os.posix_spawn", "os.exec"):
                return
            argv = args[1] or ()
            why = forbidden(argv.split() if isinstance(argv, str | bytes) else argv)
            if why:
                raise PermissionError(f"a unit test started {why}: mark the helper that starts it with @needs(...)"
                                      " (tests/tiers.py)")

        sys.addaudithook(hook)
        sys.meta_path.insert(0, _NoBpy)
        # a cluster in this process starts its nanny and workers through multiprocessing, which raises no
        # audit event: refuse the cluster itself
        from distributed.deploy import spec

        start = spec.SpecCluster.__init__

        def refused(self, *args, **kwargs):
            if cls.active:
                raise PermissionError("a unit test started a Dask cluster (cluster): mark the helper that starts it"
                                      " with @needs('cluster') (tests/tiers.py)")
            return start(self, *args, **kwargs)

        spec.SpecCluster.__init__ = refused
