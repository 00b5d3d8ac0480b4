"""The installed ``phong-approx`` as the tests run it: the environment, a pipeline run, its results."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

from tests.tiers import PIPELINE, needs

REPO = Path(__file__).resolve().parents[2]
EXE = REPO / ".venv" / "bin" / "phong-approx"
# a small run for the cluster tests: two scenes, three methods
DASK_ARGS = ["--scenes", "spheres", "two-lights", "--methods", "exact", "schlick", "refit-3", "--resolution", "40x30",
             "--quiet"]


def run_env(tmp: Path, **inject) -> dict:
    """The environment for a run; ``inject`` puts tests/run/inject.py in every Python it starts."""
    env = dict(os.environ)
    env.pop("PHONG_APPROX_POVRAY", None)
    if inject:
        site = tmp / "site"
        site.mkdir(exist_ok=True)
        (site / "sitecustomize.py").write_text(
            f"import sys\nsys.path.insert(0, {str(REPO)!r})\nfrom tests.run import inject\ninject.install()\n")
        env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).strip(os.pathsep)
        for k, v in inject.items():
            env[f"PHONG_APPROX_TEST_{k.upper()}"] = v
        # the injection reaches the bpy host only unconfined: its sandbox has an environment and files of its own
        env["PHONG_APPROX_CONTROL_UNCONFINED_BPY"] = "1"
    return env


@needs(*PIPELINE)
def run(args, env=None, timeout=600) -> subprocess.CompletedProcess:
    """``phong-approx run ARGS`` in the repository, output captured."""
    return subprocess.run([str(EXE), "run", *args], capture_output=True, text=True, env=env or run_env(Path("/")),
                          timeout=timeout, cwd=REPO)


@needs(*PIPELINE)
def dask_run(args, env=None, timeout=600) -> subprocess.CompletedProcess:
    """``phong-approx run ARGS`` with ``env`` added to this environment, no scheduler from it."""
    e = dict(os.environ, **(env or {}))
    e.pop("PHONG_APPROX_SCHEDULER", None)
    return subprocess.run([str(EXE), "run", *args], capture_output=True, text=True, env=e, timeout=timeout, cwd=REPO)


def results(out: Path) -> dict:
    return json.loads((out / "results.json").read_text())
