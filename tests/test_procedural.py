"""Procedural Base Color baked by Cycles to an image, then compared like an image texture.

A file made by tests/pipeline/make_procedural_blend.py (a Checker Texture on a quad's UVs, a Gradient
through a Color Ramp in a node group on a sphere's Generated coordinates, a Noise on a quad without
UVs, a Wave on two meshes) through the extraction, export, POV-Ray and the Blender stage (real_file_check.py) and through
``phong-approx run``. The baked checker is checked against the checker computed here (Cycles'
``svm_checker``: colour 1 where the parities of ⌊4u⌋ and ⌊4v⌋ differ); the positive control is
the flattening of before (``--no-bake``: the socket's value in POV-Ray) against Blender's baked render.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import OpenImageIO as oiio
import pytest
from phong_pipeline.compare import metrics
from phong_pipeline.workers import povray

from tests.pipeline import suite

WIDTH = 150
SIZE = 512  # colour_bake.SIZE, as documented
C1, C2 = np.array([0.9, 0.2, 0.1]), np.array([0.1, 0.3, 0.8])  # make_procedural_blend's checker colours


@pytest.fixture(scope="module")
def proc(tmp_path_factory):
    d = tmp_path_factory.mktemp("procedural")
    suite.run_script(suite.HERE / "make_procedural_blend.py", d)
    blend = d / "user" / "procedural.blend"
    out = {"dir": d, "blend": blend}
    for name, flags in (("baked", []), ("flat", ["--no-bake"]), ("no-uvs", ["--no-bake-uvs"])):
        out[name] = suite.real_file_check(blend, d / name, WIDTH, *flags)
        assert out[name]["rc"] == 0, out[name].get("error") or out[name]["stderr"]
    return out


def _images(d):
    return (povray.load_image(d / "pov" / "beauty.png"), metrics.read_image(d / "blender" / "beauty.exr")[:, :, :3])


def test_procedural_colour_is_baked_said_and_compared(proc):
    res = proc["baked"]
    c = res["compared"]
    assert c["textures"] == ["Checker", "Gradient", "NoUV"] and c["textures_flattened"] == ["Shared"]
    baked = {b["material"]: b for b in c["textures_baked"]}
    assert sorted(baked) == ["Checker", "Gradient", "NoUV"]
    assert all(b["size"] == [SIZE, SIZE] and b["seconds"] > 0 for b in baked.values())
    assert [baked[m]["uv_made"] for m in ("Checker", "Gradient", "NoUV")] == [False, False, True]
    for m in ("Checker", "Gradient"):
        assert [w for w in res["warnings"] if w.startswith(f"material '{m}': Base Color network baked by Cycles to "
                                                           f"a {SIZE} × {SIZE} image on UV map 'UVMap' of mesh")], m
    assert [w for w in res["warnings"] if w.startswith(
        f"material 'NoUV': Base Color network baked by Cycles to a {SIZE} × {SIZE} image on UV map 'PA Bake UV' "
        "(made by Smart UV Project in the working copy: the mesh has none) of mesh 'NoUV'")]
    assert res["materials"]["NoUV"]["texture"]["uv_map"] == "PA Bake UV"
    assert "material 'Shared': Base Color network not baked: it is on 2 meshes (one image per material)" \
        in res["warnings"]
    assert "material 'Shared': Base Color comes from a texture or node: the socket's own value is used" in res["warnings"]


def test_the_baked_checker_is_the_checker(proc):
    res = proc["baked"]
    name = res["materials"]["Checker"]["texture"]["file"]
    px = oiio.ImageBuf(str(proc["dir"] / "baked" / "pov" / name)).get_pixels(oiio.FLOAT)[::-1, :, :3]  # v up
    assert px.shape == (SIZE, SIZE, 3)
    v, u = (np.mgrid[0:SIZE, 0:SIZE] + 0.5) / SIZE  # texel centres
    one = (np.floor(4 * u) % 2) != (np.floor(4 * v) % 2)
    want = np.where(one[..., None], C1, C2)
    assert np.abs(px - want).max() <= 0.5 / 65535 + 1e-6
    grad = oiio.ImageBuf(str(proc["dir"] / "baked" / "pov" / res["materials"]["Gradient"]["texture"]["file"]))
    g = grad.get_pixels(oiio.FLOAT)[:, :, :3]
    assert g.std(axis=(0, 1)).min() > 0.05  # a gradient, not one colour


def test_povray_and_blender_agree_with_the_bake(proc):
    for p in ("beauty", "specular"):
        r = proc["baked"]["passes"][p]
        assert r["full"]["mean_abs"] <= 2e-5 and r["full"]["max_abs"] <= 1e-4 and r["full"]["fail_fraction"] == 0, (p, r)
        assert r["coverage"]["coverage_mismatch"] == 0


def test_positive_control_the_flattened_colour_fails_the_beauty_pass(proc):
    flat = proc["flat"]["compared"]
    assert flat["textures"] == [] and flat["textures_baked"] == []
    assert set(flat["textures_flattened"]) == {"Checker", "Gradient", "NoUV", "Shared"}
    flat_ref, _ = _images(proc["dir"] / "flat")
    _, test = _images(proc["dir"] / "baked")
    bad = metrics.compare(flat_ref, test)
    assert bad["mean_abs"] > 1e-2 and bad["fail_fraction"] > 0.1


def test_positive_control_without_the_made_uv_map_in_the_blender_stage_the_baseline_fails(proc):
    """The NoUV quad's bake is on UVs made in the extraction's copy; a Blender stage that does not make
    them too reads every texel at UV (0, 0)."""
    assert proc["no-uvs"]["compared"]["textures"] == ["Checker", "Gradient", "NoUV"]
    r = proc["no-uvs"]["passes"]["beauty"]["full"]
    assert r["max_abs"] > 1e-2 and r["fail_fraction"] > 1e-3, r


@pytest.mark.povray
@pytest.mark.cluster
def test_pipeline_run_bakes_and_passes(proc):
    out = proc["dir"] / "run"
    p = subprocess.run([str(suite.REPO / ".venv" / "bin" / "phong-approx"), "run", "--blend", str(proc["blend"]),
                        "--methods", "exact", "--resolution", str(WIDTH), "--out", str(out),
                        "--cache", str(proc["dir"] / "cache"), "--jobs", "1", "--no-report", "--quiet"],
                       capture_output=True, text=True, timeout=900, env=suite.child_env(), cwd=suite.REPO)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    c = res["scenes"][0]["compared"]
    assert c["textures"] == ["Checker", "Gradient", "NoUV"]
    assert [b["material"] for b in c["textures_baked"]] == ["Checker", "Gradient", "NoUV"]
    for r in (r for r in res["records"] if r["method"] == "exact"):
        assert r["status"] == "ok" and r["mean_abs"] <= 2e-5 and r["max_abs"] <= 1e-4, r
