"""Every process the pipeline starts imports only our code (docs/security.md).

A ``json.py`` planted in the folder where the user runs ``phong-approx run`` (an unpacked download, a
shared folder) leaves a marker file when it is imported. ``phong-approx run`` from that folder (the
client, the embedded cluster's workers, their bpy hosts) imports none; the positive control starts
the bpy host as it was started before (``python -m``, no ``-P``) from the same folder and it does.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from phong_pipeline.stages import bpy_host

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
PLANT = "import os\nopen(os.environ['PA_TEST_MARKER'], 'a').write(f'{os.getpid()}\\n')\nraise SystemExit(7)\n"


def planted(tmp_path: Path) -> tuple[Path, Path, dict]:
    cwd = tmp_path / "download"
    cwd.mkdir()
    marker = tmp_path / "imported"
    for name in ("json.py", "numpy.py", "bpy.py"):
        (cwd / name).write_text(PLANT)
    env = {k: v for k, v in os.environ.items() if k not in ("PHONG_APPROX_SCHEDULER", "PYTHONSAFEPATH")}
    env["PA_TEST_MARKER"] = str(marker)
    return cwd, marker, env


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_run_from_a_folder_with_planted_modules_imports_none(tmp_path):
    cwd, marker, env = planted(tmp_path)
    out = tmp_path / "out"
    p = subprocess.run([str(EXE), "run", "--scenes", "spheres", "--methods", "exact", "--resolution", "32x24",
                        "--jobs", "1", "--quiet", "--out", str(out)], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    assert not marker.exists(), marker.read_text()
    recs = json.loads((out / "results.json").read_text())["records"]
    assert recs and all(r["status"] == "ok" for r in recs)  # the bpy host and POV-Ray did run
    assert bpy_host.command()[1] == "-P"


def test_control_the_old_host_command_imports_the_planted_module(tmp_path):
    cwd, marker, env = planted(tmp_path)
    p = subprocess.run([sys.executable, "-m", "phong_pipeline.stages.bpy_host"], cwd=cwd, env=env,
                       input="", capture_output=True, text=True, timeout=120)
    assert marker.exists() and p.returncode == 7, p.stderr[-2000:]
