"""Users' files the comparison must take as they are, each class on a small synthetic .blend
(tests/pipeline/make_fidelity_blends.py) through the real stages (bpy/Cycles, POV-Ray, OpenImageIO),
each with its positive control (the old behaviour fails the same assertion)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.pipeline import suite

WIDTH = 48


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fidelity")
    out = {"dir": d}
    for kind in ("nothing", "nothing-camera", "ball"):
        out[kind] = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_fidelity_blends.py", kind, out[kind])
    return out


def _run(files, out: Path, *blends, env=None):
    from tests.test_run import results, run

    p = run(["--blend", *map(str, blends), "--methods", "exact", "--resolution", str(WIDTH), "--quiet",
             "--out", str(out), "--cache", str(out / "cache")], env=env)
    return p, (results(out) if (out / "results.json").is_file() else None)


def test_a_file_that_renders_nothing_is_skipped_not_failed(files):
    d = files["dir"]
    p, r = _run(files, d / "skip", files["nothing"], files["nothing-camera"], files["ball"])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert r["ok"] and r["baseline_ok"] and r["errors"] == []
    scenes = {s["name"]: s for s in r["scenes"]}
    for kind, holds in (("nothing", "1 armature, 1 empty"), ("nothing-camera", "1 armature, 1 camera, 1 empty, 1 light")):
        s = scenes[f"{kind}.blend"]
        assert s["error"] is None and s["skipped"].startswith(f"{files[kind]}: skipped: nothing to render")
        assert holds in s["skipped"], s["skipped"]
        assert {x["status"] for x in r["records"] if x["scene"] == f"{kind}.blend"} == {"skipped"}
        # the console names the file
        assert f"skipped: {files[kind]}: nothing to render" in p.stdout.replace("\n", " "), p.stdout
    assert r["baseline"]["skipped"] == ["nothing.blend", "nothing-camera.blend"]
    assert [x["scene"] for x in r["baseline"]["rows"]] == ["ball.blend", "ball.blend"]
    assert all(x["ok"] for x in r["baseline"]["rows"])
    assert r["provenance"]["counts"]["extract"]["skipped"] == 2
    assert r["provenance"]["counts"]["extract"]["failed"] == 0
    # a run of skipped files alone: nothing failed, exit 0
    p, r = _run(files, d / "skip-alone", files["nothing"])
    assert p.returncode == 0 and r["ok"] and r["skipped"], p.stdout[-2000:] + p.stderr[-2000:]


def test_skipping_positive_control(files, tmp_path):
    """Before: the file without a camera was an error of the run (exit 1)."""
    from tests.test_run import run_env

    env = run_env(tmp_path, no_skip="1")
    p, r = _run(files, files["dir"] / "skip-old", files["nothing"], files["ball"], env=env)
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    s = {s["name"]: s for s in r["scenes"]}["nothing.blend"]
    assert s["skipped"] is None and "nothing to frame" in s["error"]
    assert {x["status"] for x in r["records"] if x["scene"] == "nothing.blend"} == {"error"}
    assert not r["ok"]
