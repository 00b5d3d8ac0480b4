"""client.code_graph: a stage's cache key covers the code its task runs, found from the import graph.

A synthetic package (written here) gives the walk's rules with known answers; the real stages'
versions follow edits of the modules only they import (and not the registry's or the client's)."""

from __future__ import annotations

from pathlib import Path

import pytest
from phong_pipeline.client import cache, code_graph, plan
from phong_pipeline.stages import registry

PIPE = Path(plan.__file__).resolve().parents[1]
ADDON = Path(code_graph.PACKAGES["phong_approx"])

SOURCES = {
    "__init__.py": "",
    "task.py": """
from . import helpers
from .limits import LIMIT


def run():
    from . import lazy
    return helpers.used() + lazy.value() + LIMIT + _local()


def _local():
    return TABLE["a"]()


def other():
    from . import elsewhere
    return elsewhere.value()


TABLE = {"a": helpers.used}
""",
    "helpers.py": """
def used():
    return 1


def unused():
    from . import never
    return never.value()
""",
    "lazy.py": """
from pathlib import Path

KERNEL = Path(__file__).with_name("kernel.c")


def value():
    return len(KERNEL.read_text())
""",
    "kernel.c": "int k(void) { return 1; }\n",
    "limits.py": """
BASE = 2
LIMIT = BASE << 3


def checked(x):
    return x
""",
    "elsewhere.py": "def value():\n    return 2\n",
    "never.py": "def value():\n    return 3\n",
    "nobody.py": "def value():\n    return 4\n",
}


@pytest.fixture
def pkg(tmp_path, monkeypatch):
    root = tmp_path / "synthpkg"
    root.mkdir()
    for name, text in SOURCES.items():
        (root / name).write_text(text.lstrip("\n"))
    monkeypatch.setitem(code_graph.PACKAGES, "synthpkg", root)
    return root


def _names(paths, root) -> set:
    return {Path(p).relative_to(root).as_posix() for p in paths}


def _version(root, roots):
    return code_graph.version(roots, cache.hash_file)


def _edit(path: Path, text: str):
    path.write_text(text)
    st = path.stat()  # a new mtime: the parse cache and the file hashes see the edit
    import os
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))


def test_a_function_covers_what_it_imports_and_uses(pkg):
    whole, consts = code_graph.walk(["synthpkg.task:run"])
    # run: its module, its lazy import (and the data file that reads beside itself), the helper's module;
    # not the other function's import, nor the helper module's unused function's
    assert _names(whole, pkg) == {"__init__.py", "task.py", "helpers.py", "lazy.py", "kernel.c"}
    assert consts == {"synthpkg.limits": {"LIMIT", "BASE"}}  # read for constants alone (LIMIT is made of BASE)
    # the control: the whole module covers the other function's import too (so the function root is
    # what keeps elsewhere.py out), and nothing reaches never.py or nobody.py
    assert _names(code_graph.files(["synthpkg.task"]), pkg) == {"__init__.py", "task.py", "helpers.py", "lazy.py",
                                                               "kernel.c", "elsewhere.py"}


@pytest.mark.parametrize("edited, changes", [
    ("lazy.py", True), ("kernel.c", True), ("helpers.py", True), ("task.py", True), ("__init__.py", True),
    ("elsewhere.py", False), ("never.py", False), ("nobody.py", False),
])
def test_a_version_changes_with_the_code_it_covers_only(pkg, edited, changes):
    before = _version(pkg, ["synthpkg.task:run"])
    other = _version(pkg, ["synthpkg.task:other"])
    _edit(pkg / edited, (pkg / edited).read_text() + "\n# edited\n")
    assert (_version(pkg, ["synthpkg.task:run"]) != before) is changes
    if edited == "elsewhere.py":  # the positive control: the function that imports it does change
        assert _version(pkg, ["synthpkg.task:other"]) != other


def test_a_constant_is_covered_by_its_value_not_its_module(pkg):
    before = _version(pkg, ["synthpkg.task:run"])
    limits = pkg / "limits.py"
    _edit(limits, limits.read_text().replace("return x", "return x + 1"))  # a function no one here uses
    assert _version(pkg, ["synthpkg.task:run"]) == before
    _edit(limits, limits.read_text().replace("BASE = 2", "BASE = 3"))  # what LIMIT is made of
    assert _version(pkg, ["synthpkg.task:run"]) != before


def test_a_root_that_names_nothing_is_an_error(pkg):
    with pytest.raises(ValueError, match="no function missing"):
        code_graph.walk(["synthpkg.task:missing"])
    with pytest.raises(ValueError, match="no module"):
        code_graph.walk(["synthpkg.absent"])


def _versions_with_edited(monkeypatch, *files) -> dict:
    real = cache.hash_file
    assert all(Path(f).is_file() for f in files), files
    edited = {str(Path(f).resolve()) for f in files}
    monkeypatch.setattr(cache, "hash_file", lambda p: ("edited" + real(p))[:64] if str(Path(p).resolve()) in edited
                        else real(p))
    try:
        return plan.code_versions()
    finally:
        monkeypatch.setattr(cache, "hash_file", real)


@pytest.mark.parametrize("edited, stages", [
    # modules only the POV-Ray stage imports: its version alone
    (ADDON / "core" / "export_pov.py", {"povray"}),
    (ADDON / "core" / "pov_mesh.py", {"povray"}),
    # the comparisons' FLIP kernel, predictions and split by object: theirs alone
    (PIPE / "compare" / "flipcore.c", {"compare"}),
    (PIPE / "compare" / "prediction.py", {"compare"}),
    (ADDON / "core" / "breakdown.py", {"compare"}),
    (PIPE / "workers" / "blender.py", {"blender", "aovs"}),
    (PIPE / "workers" / "scenes.py", {"scene"}),
    # the positive control: what every stage's task imports changes every version
    (PIPE / "stages" / "__init__.py", set(registry.STAGES)),
    (ADDON / "core" / "palette.py", set(registry.STAGES)),
    # what runs in the client only: no version
    (PIPE / "stages" / "registry.py", set()),
    (PIPE / "stages" / "plumbing.py", set()),
    (PIPE / "client" / "plan.py", set()),
    (PIPE / "client" / "code_graph.py", set()),
    (PIPE / "commands" / "run.py", set()),
])
def test_stage_versions_follow_their_own_imports(monkeypatch, edited, stages):
    base = plan.code_versions()
    new = _versions_with_edited(monkeypatch, edited)
    assert {k for k in base if base[k] != new[k]} == stages


def test_every_stage_names_its_code():
    """Every registered stage with a task covers its task function (a key of its own code)."""
    for s in registry.STAGES.values():
        fn = s.task or registry.get("blender").task
        mod, name = fn.split(":")
        assert f"phong_pipeline.stages.{mod}:{name}" in s.code, s.name
        assert code_graph.files(s.code), s.name
