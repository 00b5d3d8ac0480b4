"""The test tiers: markers found from the helpers a test uses, and the unit tier's guard (tests/tiers.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests import tiers
from tests.pipeline import suite
from tests.run import cli

REPO = Path(__file__).resolve().parents[1]


@tiers.needs("povray")
def _renders():
    return "povray"


def _calls_a_helper_that_renders():
    return _renders()


def _uses_the_suite():
    return suite.run_script


def _pure():
    return sorted([3, 1, 2])


def _a_local_attribute_named_run(proc):
    return proc.run  # not tests.run.cli.run, which this module imports as `cli`


# the samples by name: a test that called them directly would need their tiers itself
SAMPLES = {"renders": _renders, "calls": _calls_a_helper_that_renders, "suite": _uses_the_suite, "pure": _pure, "local": _a_local_attribute_named_run,
           "cli.run": cli.run}


def test_tiers_follow_the_helpers_a_function_uses():
    assert tiers.tiers_of(SAMPLES["renders"]) == {"povray"}
    assert tiers.tiers_of(SAMPLES["calls"]) == {"povray"}  # transitively
    assert tiers.tiers_of(SAMPLES["suite"]) == {"blender"}  # module.attr
    assert tiers.tiers_of(SAMPLES["cli.run"]) == set(tiers.PIPELINE)
    assert tiers.tiers_of(SAMPLES["pure"]) == set()
    assert tiers.tiers_of(SAMPLES["local"]) == set()
    with pytest.raises(ValueError, match="unknown tier"):
        tiers.needs("gpu")


@pytest.mark.parametrize("argv, why", [
    (["/usr/bin/povray", "+Ix.pov"], "povray (povray)"),
    (["bash", "-c", "exec /usr/bin/chromium --headless"], "chromium (browser)"),
    ([".venv/bin/phong-approx", "run", "--scenes", "spheres"], "phong-approx run (blender, povray, cluster)"),
    (["python", "-m", "pip", "install", "x"], "python -m pip (install)"),
    (["python", "tests/pipeline/baseline_suite.py", "out"], "pipeline/baseline_suite.py (blender: a bpy script)"),
    (["python", "-c", "import bpy; bpy.ops.render.render()"], "python -c 'import bpy; bpy.ops.render.render()…' "
                                                               "(blender or cluster)"),
    ([".venv-bpy42/bin/python", "x.py"], ".venv-bpy42/bin/python (lts)"),
    (["python", "-P", "-m", "phong_pipeline.stages.bpy_host"], "the bpy host (blender)"),
    (["python", "-m", "phong_pipeline", "run", "--scenes", "spheres"], "python -m phong_pipeline run (blender, "
                                                                        "povray, cluster)"),
    ([".venv/bin/phong-approx", "eval", "--method", "exact"], None),
    (["python", "-m", "phong_pipeline", "eval", "--method", "exact"], None),
    (["python", "-c", "print(1)"], None),
    (["make", "-n", "setup"], None),
])
def test_the_guard_knows_what_a_unit_test_must_not_start(argv, why):
    assert tiers.forbidden(argv) == why


def test_the_unit_tier_fails_a_test_that_starts_povray(tmp_path):
    """A real pytest in the unit tier: an unmarked test that starts POV-Ray or a cluster fails, naming it; the call
    behind a ``@needs("povray")`` helper is not in the tier at all; a pure test passes."""
    (tmp_path / "test_planted.py").write_text(
        "import subprocess\nfrom tests.tiers import needs\n\n"
        "def test_starts_povray():\n    try:\n        subprocess.run(['povray', '--version'], capture_output=True)\n"
        "    except FileNotFoundError:\n        pass  # not installed: the attempt is what counts\n\n"
        "@needs('povray')\ndef render():\n    subprocess.run(['povray', '--version'], capture_output=True)\n\n"
        "def test_through_a_marked_helper():\n    render()\n\n"
        "def test_starts_a_cluster():\n    from distributed import LocalCluster\n"
        "    LocalCluster(n_workers=0, processes=False, dashboard_address=None).close()\n\n"
        "def test_pure():\n    assert sorted([2, 1]) == [1, 2]\n")
    # the repository on the child's path itself: a safe-path environment (PYTHONSAFEPATH) leaves its cwd off
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-m", "unit", "-p", "tests.conftest", "-p",
                        "no:cacheprovider", "--rootdir", str(tmp_path), str(tmp_path / "test_planted.py")],
                       capture_output=True, text=True, cwd=REPO, timeout=120, env=env)
    out = p.stdout + p.stderr
    assert p.returncode == 1, out
    assert "2 failed, 1 passed, 1 deselected" in out, out
    assert "a unit test started povray (povray)" in out, out
    assert "a unit test started a Dask cluster (cluster)" in out, out
    # the positive control: without -m unit the guard is off and the same test passes
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "tests.conftest", "-p", "no:cacheprovider",
                        "--rootdir", str(tmp_path), str(tmp_path / "test_planted.py"), "-k", "starts_povray"],
                       capture_output=True, text=True, cwd=REPO, timeout=120, env=env)
    assert p.returncode == 0 and "1 passed" in p.stdout, p.stdout + p.stderr
