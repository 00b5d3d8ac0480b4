"""The layout's rules: few modules at the pipeline's top, none over 500 lines, no import cycles, no
module using another's private names, layers importing downwards only. Checked on the source with ast
(layout_checks)."""

from __future__ import annotations

from pathlib import Path

import layout_checks as L

REPO = Path(__file__).resolve().parents[1]
ROOTS = {"phong_approx": REPO / "addon", "phong_pipeline": REPO / "scripts" / "phong_pipeline"}


def _package(tmp: Path, files: dict) -> dict:
    for name, text in files.items():
        (tmp / "pkg" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp / "pkg" / name).write_text(text)
    return {"pkg": tmp / "pkg"}


def test_at_most_8_modules_at_the_pipelines_top_and_none_over_500_lines():
    top = sorted(p.name for p in ROOTS["phong_pipeline"].glob("*.py"))
    assert len(top) <= 8, top
    long = {str(p.relative_to(REPO)): n for root in ROOTS.values() for p in root.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 500}
    assert not long, long


def test_no_import_cycles(tmp_path):
    assert L.cycles(L.import_graph(ROOTS)) == []
    # positive control: a cycle through a function's import, and a package's own __init__ is no edge
    roots = _package(tmp_path, {"__init__.py": "from . import a\n", "a.py": "from . import b\n",
                                "b.py": "def f():\n    from . import c\n", "c.py": "from .a import x\n",
                                "d.py": "from . import a\n"})
    assert L.cycles(L.import_graph(roots)) == [["pkg.a", "pkg.b", "pkg.c"]]


def test_no_module_uses_another_modules_private_names(tmp_path):
    assert L.private_uses({**ROOTS, "tests": REPO / "tests"}) == []
    roots = _package(tmp_path, {"__init__.py": "", "a.py": "_x = 1\ndef _f(): pass\n",
                                "b.py": "from . import a\nfrom .a import _x\nprint(a._f, a.__name__, _x)\n"})
    assert L.private_uses(roots) == ["pkg.b:2: pkg.a._x", "pkg.b:3: pkg.a._f"]


# the layers below the client: what runs in a task (stages, the renderers' code, the comparison) and the
# extension's format code; they may import the package's shared modules (files, limits), never the client
LOWER = ("phong_pipeline.stages", "phong_pipeline.workers", "phong_pipeline.compare", "phong_approx.core")
UPPER = ("phong_pipeline.client", "phong_pipeline.commands")


def test_lower_layers_never_import_the_client(tmp_path):
    assert L.upward_imports(ROOTS, LOWER, UPPER) == []
    # positive control: a stage importing the client at module level, by name, inside a function, absolutely
    roots = _package(tmp_path, {"__init__.py": "", "client/__init__.py": "", "client/cache.py": "X = 1\n",
                                "files.py": "", "stages/__init__.py": "",
                                "stages/a.py": "from ..client import cache\n",
                                "stages/b.py": "from .. import client, files\n",
                                "stages/c.py": "def f():\n    import pkg.client.cache\n",
                                "stages/d.py": "from ..client.cache import X\nfrom .. import files\n",
                                "client/e.py": "from ..stages import a\n"})
    assert L.upward_imports(roots, ("pkg.stages",), ("pkg.client",)) == [
        "pkg.stages.a:1: pkg.client.cache", "pkg.stages.b:1: pkg.client", "pkg.stages.c:2: pkg.client.cache",
        "pkg.stages.d:1: pkg.client.cache"]
