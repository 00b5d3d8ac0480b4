"""Bugs found in review, each with the test that showed it: instanced collections in Cycles, and the
POV-Ray image's sidecar (its scale) required."""

from __future__ import annotations

import json

import numpy as np
import pytest
from phong_approx.core import export_pov
from phong_pipeline.workers import povray

from tests.pipeline import suite, synthetic
from tests.tiers import needs

_RUN: dict = {}


def instances_run() -> dict:
    if "res" not in _RUN:
        out = suite.temp_folder("pa-instances-")
        suite.run_script(suite.HERE / "instances_suite.py", out)
        _RUN["res"] = json.loads((out / "results.json").read_text())
    return _RUN["res"]


@pytest.mark.parametrize("pass_name", export_pov.PASSES)
def test_instanced_collections_render_the_extracted_materials(pass_name):
    """Extraction walks depsgraph instances (two instances of a collection outside the scene): Cycles
    must render them with the same converted materials, so the baseline holds."""
    res = instances_run()
    assert sorted(n.split("#")[0] for n in res["objects"]) == ["Ball", "Ball", "Block", "Block", "Plain cube"]
    assert res["blender"]["ok"] and res["povray"][pass_name]["ok"], (res["blender"], res["povray"])
    b = res["baseline"][pass_name]
    assert b["lit_fraction"] > (0.2 if pass_name == "beauty" else 0.003)
    assert b["mean_abs"] <= 1e-4 and b["fail_fraction"] <= 0.002, b


@needs("povray")
def _job(tmp_path):
    job = export_pov.write_pov(synthetic.quad_scene(), tmp_path, "beauty", 12, 8)
    r = povray.render(job["ini"])
    assert r["ok"], r["message"]
    return job, r["image"]


def test_load_image_applies_the_sidecar_scale(tmp_path):
    job, png = _job(tmp_path)
    img = povray.load_image(png)
    assert img.shape == (8, 12, 3)
    meta = json.loads(png.with_suffix(".json").read_text())
    assert meta["scale"] == job["scale"] >= 1
    raw = povray.load_image  # the same image with twice the recorded scale: twice the values
    png.with_suffix(".json").write_text(json.dumps(dict(meta, scale=2 * meta["scale"])))
    assert np.allclose(raw(png), 2 * img, rtol=1e-6)


@pytest.mark.parametrize("sidecar", ["missing", "not json", "no scale", "NaN", "zero", "string"])
def test_a_bad_sidecar_is_an_error_naming_it(tmp_path, sidecar):
    _job_, png = _job(tmp_path)
    meta = png.with_suffix(".json")
    if sidecar == "missing":
        meta.unlink()
    elif sidecar == "not json":
        meta.write_text("{scale: 2")
    elif sidecar == "no scale":
        meta.write_text(json.dumps({"pass": "beauty"}))
    else:
        meta.write_text(json.dumps({"scale": {"NaN": float("nan"), "zero": 0, "string": "2"}[sidecar]}))
    with pytest.raises(povray.SidecarError, match=str(meta).replace(".", r"\.")):
        povray.load_image(png)
