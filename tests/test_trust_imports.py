"""No Python process the pipeline starts imports from the folder it is run in (README "Security and
failure behaviour").

The folder where the user runs ``phong-approx run`` (an unpacked download beside ``evil.blend``)
holds ``selectors.py``, ``threading.py``, ``json.py``, ``numpy.py`` and ``bpy.py``: each appends its
name and process id to a marker file when imported, then hands over the real module, so a run
that imports them still completes and shows every process that did. Dask's worker processes,
multiprocessing's resource tracker and the report's pixel pool are started with ``-c`` (the
working folder first on ``sys.path`` unless ``PYTHONSAFEPATH`` is set when they start) and import
``threading`` and ``selectors`` before any of our code runs. (The embedded cluster's nannies run
in the client's process.)

Inside each child: a ``sitecustomize`` on ``PYTHONPATH`` records every Python process' command line
and ``sys.flags.safe_path`` as it starts; the workers also report theirs through Dask
(``client.run``, results.json's abilities). The positive control is the same run with the guard off
(``child_proc.CONTROL_ENV``): the same children import the planted modules.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from phong_approx.core import child_proc
from phong_pipeline.stages import bpy_host, bpy_sandbox

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
PLANTED = ("selectors", "threading", "json", "numpy", "bpy")
# a planted module: leaves its name and pid in the marker file, then puts the real module in its place
PLANT = """import os, sys, importlib
with open(os.environ["PA_TEST_MARKER"], "a") as _f:
    _f.write(f"{__name__} {os.getpid()}\\n")
_here = os.path.dirname(os.path.abspath(__file__))
del sys.modules[__name__]
_saved = sys.path[:]
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]
try:
    _real = importlib.import_module(__name__)
finally:
    sys.path[:] = _saved
sys.modules[__name__] = _real
"""
# every Python process that starts with PYTHONPATH=<probe>: its command line and its safe_path flag
PROBE = """import json, os, sys
_p = os.environ.get("PA_PROBE_LOG")
if _p:
    with open(_p, "a") as _f:
        _f.write(json.dumps({"pid": os.getpid(), "ppid": os.getppid(), "argv": sys.orig_argv,
                             "safe_path": bool(sys.flags.safe_path)}) + "\\n")
"""


def _run(tmp_path: Path, control: bool):
    cwd, probe = tmp_path / "download", tmp_path / "probe"
    cwd.mkdir()
    probe.mkdir()
    for name in PLANTED:
        (cwd / f"{name}.py").write_text(PLANT)
    (probe / "sitecustomize.py").write_text(PROBE)
    marker, log, out = tmp_path / "imported", tmp_path / "started", tmp_path / "out"
    env = {k: v for k, v in os.environ.items()
           if k not in ("PHONG_APPROX_SCHEDULER", "PYTHONSAFEPATH", "PYTHONPATH", child_proc.CONTROL_ENV)}
    env.update(PA_TEST_MARKER=str(marker), PA_PROBE_LOG=str(log), PYTHONPATH=str(probe))
    # the bpy host unconfined, as --allow-unconfined runs it: in its sandbox it sees no working folder
    # (and no probe) at all (tests/test_trust_bpy_host.py)
    env[bpy_sandbox.CONTROL_ENV] = "1"
    if control:
        env[child_proc.CONTROL_ENV] = "1"
    p = subprocess.run([str(EXE), "run", "--scenes", "spheres", "--methods", "exact", "--resolution", "32x24",
                        "--jobs", "1", "--quiet", "--out", str(out)], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=600)
    imported: dict[int, set] = {}
    for ln in (marker.read_text().splitlines() if marker.exists() else []):
        name, pid = ln.split()
        imported.setdefault(int(pid), set()).add(name)
    started = [json.loads(ln) for ln in log.read_text().splitlines()]
    return p, out, imported, started


def _kinds(started: list[dict]) -> dict[str, list[dict]]:
    """The processes of a run by kind: the client, the resource tracker, the Dask worker (the parent
    of the bpy host), the pixel pool (the client's other spawned child) and the bpy host."""
    client = [s for s in started if Path(s["argv"][1]).name == "phong-approx"]
    assert len(client) == 1, started
    host = [s for s in started if "phong_pipeline.stages.bpy_host" in s["argv"]]
    spawned = [s for s in started if s["ppid"] == client[0]["pid"] and "--multiprocessing-fork" in s["argv"]]
    worker = [s for s in spawned if s["pid"] in {h["ppid"] for h in host}]
    return {"client": client, "host": host, "worker": worker, "pool": [s for s in spawned if s not in worker],
            "tracker": [s for s in started if any("multiprocessing.resource_tracker" in a for a in s["argv"])]}


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_run_from_a_folder_with_planted_modules_imports_none(tmp_path):
    p, out, imported, started = _run(tmp_path, control=False)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    assert not imported, imported
    kinds = _kinds(started)
    for kind in ("host", "worker", "pool", "tracker"):
        assert len(kinds[kind]) >= 1, (kind, started)
        assert all(s["safe_path"] for s in kinds[kind]), (kind, kinds[kind])
    # every process but the client (a console script: its own folder, .venv/bin, on sys.path) is safe
    assert all(s["safe_path"] for s in started if s not in kinds["client"]), started
    res = json.loads((out / "results.json").read_text())
    assert res["records"] and all(r["status"] == "ok" for r in res["records"])  # the bpy host and POV-Ray ran
    abilities = res["provenance"]["cluster"]["abilities"]
    assert abilities and all(a["safe_path"] is True for a in abilities.values()), abilities  # asked in the worker
    assert bpy_host.command()[1] == child_proc.SAFE_PATH_FLAG


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_control_without_the_guard_the_children_import_the_planted_modules(tmp_path):
    p, out, imported, started = _run(tmp_path, control=True)
    kinds = _kinds(started)
    for kind in ("worker", "pool", "tracker"):
        assert kinds[kind] and not any(s["safe_path"] for s in kinds[kind]), (kind, kinds[kind])
        for s in kinds[kind]:  # each imported the planted threading and selectors at start-up
            assert {"threading", "selectors"} <= imported.get(s["pid"], set()), (kind, s, imported)
    assert kinds["client"][0]["pid"] not in imported  # the client never did, nor the bpy host (-P)
    assert not any(h["pid"] in imported for h in kinds["host"]), imported
    # the planted modules hand over the real ones: the run itself completes, its workers unguarded
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    abilities = json.loads((out / "results.json").read_text())["provenance"]["cluster"]["abilities"]
    assert abilities and all(a["safe_path"] is False for a in abilities.values()), abilities
