"""Shared helpers of the pipeline tests: run bpy scripts in subprocesses, run the baseline suite once.

bpy is a process-global singleton, so everything that needs it runs in a child `python` (the venv's);
the baseline suite (baseline_suite.py) runs once per pytest process and its results are shared by
test_baseline, test_scenes, test_scene_data and test_export_pov.
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from tests.tiers import PIPELINE, needs

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
_CACHE: dict = {}


def temp_folder(prefix: str) -> Path:
    d = Path(tempfile.mkdtemp(prefix=prefix))
    atexit.register(shutil.rmtree, d, True)
    return d


def child_env() -> dict:
    env = dict(os.environ)
    env.setdefault("BLENDER_USER_RESOURCES", str(temp_folder("pa-blender-user-")))
    return env


@needs("blender")
def run_script(script, *args, timeout=300) -> subprocess.CompletedProcess:
    """Run ``script`` with the venv's python; fail the test with its output if it fails."""
    p = subprocess.run([sys.executable, str(script), *map(str, args)], capture_output=True, text=True,
                       timeout=timeout, env=child_env(), cwd=REPO)
    if p.returncode != 0:
        raise AssertionError(f"{script} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p


@needs("blender")
def run_python(*args, timeout=600) -> subprocess.CompletedProcess:
    """Run the venv's python on ``args`` in the repository, output captured (the caller checks it)."""
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env=child_env(), cwd=REPO)


@needs(*PIPELINE)
def real_file_check(blend, out, width, *flags) -> dict:
    """real_file_check.py's JSON line for ``blend`` (see its docstring), with "rc" and "stderr"."""
    p = run_python(HERE / "real_file_check.py", blend, out, width, *flags)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    return {"rc": p.returncode, "stderr": p.stderr[-2000:], **(json.loads(lines[-1]) if lines else {})}


@needs("blender", "povray", share="baseline")
def baseline_results() -> tuple[Path, dict]:
    """(folder, results.json) of one run of baseline_suite.py (see its docstring)."""
    if "baseline" not in _CACHE:
        out = temp_folder("pa-baseline-")
        run_script(HERE / "baseline_suite.py", out)
        _CACHE["baseline"] = (out, json.loads((out / "results.json").read_text()))
    return _CACHE["baseline"]
