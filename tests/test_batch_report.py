"""A batch of user files, as a person runs one: bad members cost only themselves, and the report
(and the console) put the failing files first.

One real run (bpy, POV-Ray, the embedded Dask cluster) at a tiny size over: a valid .blend
(tests/pipeline/make_tiny_blend.py), a copy of it whose POV-Ray reference is 1 % too bright
(tests/run/inject.py ``DIM_POV``: a baseline that fails numerically), a text file and an empty file.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from phong_pipeline.compare import metrics

from tests.pipeline import suite
from tests.test_run import REPO, results, run, run_env

RES = "40x30"
GOOD, DIM, TEXT, EMPTY = "pass.blend", "dim.blend", "notes.txt", "empty.blend"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    p = tmp_path_factory.mktemp("tiny") / "tiny.blend"
    suite.run_script(REPO / "tests" / "pipeline" / "make_tiny_blend.py", p)
    return p


@pytest.fixture(scope="module")
def batch(tmp_path_factory, tiny):
    """(the finished process, --out, the folder of the inputs) of the mixed batch."""
    d = tmp_path_factory.mktemp("batch")
    shutil.copy(tiny, d / GOOD)
    shutil.copy(tiny, d / DIM)
    (d / TEXT).write_text("a note that is not a scene\n")
    (d / EMPTY).write_bytes(b"")
    out = d / "out"
    # the files as a person lists them: the bad ones between the good ones
    p = run(["--blend", str(d / GOOD), str(d / TEXT), str(d / DIM), str(d / EMPTY), "--methods", "exact",
             "--resolution", RES, "--quiet", "--out", str(out), "--cache", str(d / "cache")],
            env=run_env(d, dim_pov="dim"))
    return p, out, d


def _mean_abs(out, scene, pass_name):
    """|Blender exact − POV-Ray| averaged over the frame, from the published EXRs (not the record)."""
    pov = metrics.read_image(out / "renders" / scene / "povray" / f"{pass_name}.exr")[..., :3]
    ex = metrics.read_image(out / "renders" / scene / "exact" / f"{pass_name}.exr")[..., :3]
    return float(np.abs(ex.astype(np.float64) - pov).mean())


def test_bad_members_are_their_own_error_rows(batch):
    p, out, d = batch
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    assert "Traceback" not in p.stderr
    r = results(out)
    scenes = {s["name"]: s for s in r["scenes"]}
    assert set(scenes) == {GOOD, DIM, TEXT, EMPTY}
    for name, why in ((TEXT, "not a .blend file"), (EMPTY, "empty file")):
        msg = scenes[name]["error"]
        assert msg and str(d / name) in msg and why in msg, msg
        recs = [x for x in r["records"] if x["scene"] == name]
        assert [(x["pass"], x["status"]) for x in recs] == [("beauty", "error"), ("specular", "error")]
        assert all(x["message"] == msg and x["mean_abs"] is None for x in recs)
        assert msg in r["errors"]
        assert all(not b["ok"] and b["message"] == msg for b in r["baseline"]["rows"] if b["scene"] == name)
    # the valid file rendered, compared and passed: its record is the renders' own difference
    for ps in ("beauty", "specular"):
        rec = next(x for x in r["records"] if (x["scene"], x["pass"]) == (GOOD, ps))
        assert rec["status"] == "ok" and not rec["message"]
        assert rec["mean_abs"] == pytest.approx(_mean_abs(out, GOOD, ps), rel=1e-4, abs=1e-9)
        assert rec["mean_abs"] < 1e-4
    assert {b["pass"]: b["ok"] for b in r["baseline"]["rows"] if b["scene"] == GOOD} == {"beauty": True,
                                                                                      "specular": True}
    # the dimmed copy ran too, and fails the baseline on its numbers (not an error)
    dim = {b["pass"]: b for b in r["baseline"]["rows"] if b["scene"] == DIM}
    assert dim["beauty"]["status"] == "ok" and not dim["beauty"]["ok"], dim  # the 1 % of its diffuse light
    assert dim["beauty"]["mean_abs"] == pytest.approx(_mean_abs(out, DIM, "beauty"), rel=1e-4)
    assert dim["beauty"]["mean_abs"] > 1e-4
    assert (out / "report" / "index.html").is_file()


def test_no_usable_input_is_a_usage_error(tmp_path):
    """The positive control: the same bad files without a usable one are exit 2 before any work, each
    named (the whole batch's fate before bad members became rows)."""
    (tmp_path / TEXT).write_text("a note\n")
    (tmp_path / EMPTY).write_bytes(b"")
    out = tmp_path / "out"
    p = run(["--blend", str(tmp_path / TEXT), str(tmp_path / EMPTY), str(tmp_path / "missing.blend"),
             "--methods", "exact", "--resolution", RES, "--quiet", "--out", str(out)], env=run_env(tmp_path))
    assert p.returncode == 2, p.stderr[-2000:]
    assert "no usable input" in p.stderr and "Traceback" not in p.stderr
    for name in (TEXT, EMPTY, "missing.blend"):
        assert str(tmp_path / name) in p.stderr
    assert not (out / "results.json").exists()
