"""`pip install .` gives a phong-approx that runs: the dependencies declared, then a fresh venv used.

The declared ranges must hold requirements.lock's pins (the set `make` installs and the rest of the
suite runs on). The fresh venv (Python 3.11, nothing but pip) installs the project's wheel from
PyPI's packages and runs ``--version``, ``models``, ``choose`` (its cost table is package data) and a
small ``run``, outside the source tree.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from tests.tiers import needs

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
# import name → distribution, where they differ (bpy's wheel brings its sibling modules)
DIST_OF = {"PIL": "pillow", "flip_evaluator": "flip-evaluator", "jinja2": "Jinja2", "bmesh": "bpy",
           "mathutils": "bpy", "bpy_extras": "bpy"}
OWN = {"phong_approx", "phong_pipeline"}


def lock_pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version
    return pins


def imported_dists(folders) -> set[str]:
    """Distributions the code imports at top level or inside functions (stdlib and our own left out)."""
    found = set()
    # a script run as its own program imports its siblings by their file names (compare_job)
    siblings = {f.stem for folder in folders for f in folder.rglob("*.py")}
    for folder in folders:
        for f in folder.rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for n in names:
                    top = n.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in OWN and top not in siblings:
                        found.add(canonicalize_name(DIST_OF.get(top, top)))
    return found


def undeclared(dependencies: list[str]) -> set[str]:
    declared = {canonicalize_name(Requirement(d).name) for d in dependencies}
    return imported_dists([ROOT / "addon", ROOT / "scripts" / "phong_pipeline"]) - declared


def test_every_import_is_declared():
    # the GPU figures' NVIDIA compiler (the `nvidia` namespace) is the optional extra [gpu]
    gpu = PYPROJECT["project"]["optional-dependencies"]["gpu"]
    assert undeclared(PYPROJECT["project"]["dependencies"]) == {"nvidia"}
    assert undeclared(PYPROJECT["project"]["dependencies"] + gpu) - {"nvidia"} == set()
    assert any(g.startswith("nvidia-cuda-nvcc") for g in gpu)
    # the positive control: what the old `dependencies = []` left out
    assert {"numpy", "bpy", "openimageio", "dask", "distributed", "rich"} <= undeclared([])


def test_ranges_hold_the_pins():
    pins = lock_pins()
    project = PYPROJECT["project"]
    reqs = [Requirement(d) for d in project["dependencies"] + sum(project["optional-dependencies"].values(), [])]
    for r in reqs:
        name = canonicalize_name(r.name)
        assert name in pins, f"{r.name} is not pinned in requirements.lock"
        assert r.specifier.contains(pins[name]), f"{r} excludes the pin {pins[name]}"
        assert str(r.specifier), f"{r.name}: no range"
    assert project["requires-python"] == "==3.11.*"
    # the positive control: a range that misses a pin is seen
    assert not Requirement("numpy>=2").specifier.contains(pins["numpy"])


def test_every_package_is_listed():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = set()
    for root, name in ((ROOT / "addon", "phong_approx"), (ROOT / "scripts" / "phong_pipeline", "phong_pipeline")):
        for init in root.rglob("__init__.py"):
            rel = init.parent.relative_to(root).parts
            found.add(".".join((name, *rel)))
    assert listed == found


# what pip prints when neither the package index nor its wheel cache has a dependency
OFFLINE = ("NewConnectionError", "Temporary failure in name resolution", "Network is unreachable",
           "No matching distribution found", "Could not find a version that satisfies")


def index_message(stderr: str) -> str:
    """The first line of a failed install's message: whether it looks like the index was unreachable."""
    if any(w in stderr for w in OFFLINE):
        return ("this test installs the wheel's pinned dependencies into a fresh venv and needs the package index "
                "or pip's wheel cache (`pip config list` shows the sources): it looks offline. pip said:\n")
    return ""


def test_an_unreachable_index_is_named():
    err = "ERROR: No matching distribution found for bpy==5.0.1"
    assert index_message(err).startswith("this test installs") and "offline" in index_message(err)
    assert index_message("ERROR: invalid wheel") == ""  # the control: another failure is not called offline


@pytest.fixture(scope="module")
@needs("install")
def fresh(tmp_path_factory):
    """A new Python 3.11 venv with the project's wheel and its dependencies, nothing else."""
    tmp = tmp_path_factory.mktemp("fresh")
    # build from a copy: setuptools writes build/ and egg-info into the tree it builds
    src = tmp / "src"
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.so", "*.pyc")
    shutil.copytree(ROOT / "addon", src / "addon", ignore=ignore)
    shutil.copytree(ROOT / "scripts" / "phong_pipeline", src / "scripts" / "phong_pipeline", ignore=ignore)
    venv = tmp / "venv"
    py = shutil.which("python3.11") or sys.executable
    subprocess.run([py, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "-w", str(tmp / "wheel"), str(src)], check=True,
                   capture_output=True, cwd=tmp)
    (wheel,) = (tmp / "wheel").glob("phong_approx-*.whl")
    p = subprocess.run([*pip, "install", str(wheel)], capture_output=True, text=True, cwd=tmp)
    assert p.returncode == 0, index_message(p.stderr) + p.stderr[-4000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return {"tmp": tmp, "venv": venv, "wheel": wheel, "exe": str(venv / "bin" / "phong-approx"), "env": env}


def test_wheel_carries_the_licence(fresh):
    with zipfile.ZipFile(fresh["wheel"]) as z:
        lic = [n for n in z.namelist() if n.endswith(".dist-info/licenses/LICENSE")]
        assert lic and z.read(lic[0]) == (ROOT / "LICENSE").read_bytes()
        assert "phong_pipeline/compare/flipcore.c" in z.namelist()
        assert "phong_pipeline/client/templates/report.html.j2" in z.namelist()
        assert "phong_approx/core/data/cost.json" in z.namelist()  # `choose`'s default table


def test_fresh_venv_runs_version_and_models(fresh):
    venv_py = fresh["venv"] / "bin" / "python"
    where = subprocess.run([str(venv_py), "-c", "import phong_pipeline, phong_approx, bpy, numpy;"
                            "print(phong_pipeline.__file__); print(phong_approx.__file__)"],
                           capture_output=True, text=True, cwd=fresh["tmp"], env=fresh["env"], check=True)
    for line in where.stdout.split():
        assert Path(line).is_relative_to(fresh["venv"]), line  # the installed copy, not the source tree
    p = subprocess.run([fresh["exe"], "--version"], capture_output=True, text=True, cwd=fresh["tmp"], env=fresh["env"])
    assert p.returncode == 0 and p.stdout.strip() == f"phong-approx {PYPROJECT['project']['version']}"
    p = subprocess.run([fresh["exe"], "models"], capture_output=True, text=True, cwd=fresh["tmp"], env=fresh["env"])
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[1].split()[:2] == ["method", "max"]
    assert "refit-3" in p.stdout and "Traceback" not in p.stderr


def test_fresh_venv_chooses_from_the_shipped_table(fresh):
    from phong_approx.core import advice, models
    from phong_pipeline.study import analysis

    venv_py = str(fresh["venv"] / "bin" / "python")
    where = subprocess.run([venv_py, "-c", "from phong_pipeline.commands import choose; print(choose.DEFAULT_COST)"],
                           capture_output=True, text=True, cwd=fresh["tmp"], env=fresh["env"], check=True)
    table = Path(where.stdout.strip())
    assert table.is_relative_to(fresh["venv"]) and table.is_file()
    # the positive control: the old default, docs/cost.json beside the source tree, is not there
    assert not (table.parents[3] / "docs" / "cost.json").exists()
    shipped = {r["id"]: r for r in json.loads(advice.COST_TABLE
                                              .read_text())["methods"]}
    errors = {m: analysis.max_abs_error(m)[0] for m in models.METHODS}
    for budget, target, key in ((1e-3, "c", "c_ns"), (0.2, "c", "c_ns"), (0.02, "llvmpipe", "glsl_ns")):
        want = min((m for m in shipped if key in shipped[m] and errors[m] <= budget), key=lambda m: (shipped[m][key], errors[m]))
        for cmd in ([fresh["exe"]], [venv_py, "-m", "phong_pipeline"]):
            p = subprocess.run([*cmd, "choose", "--max-error", str(budget), "--target", target, "--json"],
                               capture_output=True, text=True, cwd=fresh["tmp"], env=fresh["env"])
            assert p.returncode == 0, p.stderr
            res = json.loads(p.stdout)
            assert res["method"] == want and res["cost"] == shipped[want][key], (cmd, budget, target, res)
    p = subprocess.run([venv_py, "-m", "phong_pipeline", "choose", "--max-error", "-1", "--target", "c"],
                       capture_output=True, text=True, cwd=fresh["tmp"], env=fresh["env"])
    assert p.returncode == 2 and "--max-error" in p.stderr and "Traceback" not in p.stderr


def test_fresh_venv_runs_a_small_comparison(fresh):
    out = fresh["tmp"] / "out"
    p = subprocess.run([fresh["exe"], "run", "--scenes", "spheres", "--methods", "exact,refit-3", "--resolution", "48",
                        "--jobs", "1", "--quiet", "--json", "--out", str(out)],
                       capture_output=True, text=True, cwd=fresh["tmp"], env=fresh["env"], timeout=900)
    assert p.returncode == 0, p.stderr[:6000]
    printed = json.loads(p.stdout)
    results = json.loads((out / "results.json").read_text())
    assert printed["ok"] and printed["baseline_ok"]
    assert [r["method"] for r in printed["ranking"]] == ["exact", "refit-3"]
    assert results["schema_version"] == printed["schema_version"] == 1
    about = results["provenance"]["phong_approx"]
    assert about == {"version": PYPROJECT["project"]["version"], "commit": None, "dirty": None}  # not a checkout
    assert {(r["method"], r["pass"]) for r in results["records"] if r["status"] == "ok"} == {
        ("exact", "beauty"), ("exact", "specular"), ("refit-3", "beauty"), ("refit-3", "specular")}


def test_fresh_venv_without_povray_says_so(fresh):
    # PATH holds the venv alone: no povray (nor anything else)
    env = {**fresh["env"], "PATH": str(fresh["venv"] / "bin")}
    env.pop("PHONG_APPROX_POVRAY", None)
    p = subprocess.run([fresh["exe"], "run", "--scenes", "spheres", "--methods", "exact", "--out",
                        str(fresh["tmp"] / "nopov")], capture_output=True, text=True, cwd=fresh["tmp"], env=env)
    assert p.returncode == 2
    assert "POV-Ray is missing" in p.stderr and "apt-get install povray" in p.stderr
    assert "Traceback" not in p.stderr
