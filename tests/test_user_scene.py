"""The user's scene as they made it (issue 18): zero-length normals, view layers and several scenes,
each on a small synthetic .blend (tests/pipeline/make_user_scene_blends.py) through every stage
(real_file_check.py: real bpy/Cycles, POV-Ray, OpenImageIO), each with its positive control (the old
behaviour fails)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from phong_approx.blender import user_scene

from tests.pipeline import suite

WIDTH = 64


def _check(blend, out, *flags):
    return suite.real_file_check(blend, out, WIDTH, *flags)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("user-scene")
    out = {"dir": d}
    for kind in ("zero-normal", "view-layers", "scenes", "clip", "coinciding", "sharp-quads", "sharp-quads-layer",
                 "linked", "legacy", "holdout"):
        out[kind] = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_user_scene_blends.py", kind, out[kind])
    return out


def _passes(res, objects=None, part="full"):
    """The file passes: on the full frame, or (``part`` "shading") on the pixels where both
    renderers show the same object, as the baseline counts it."""
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    for p in ("beauty", "specular"):
        assert res["passes"][p]["ref_max"] > 0.05
        assert res["passes"][p][part]["mean_abs"] <= 1e-4, p
        assert res["passes"][p][part]["fail_fraction"] <= 0.002, p
        assert res["passes"][p]["coverage"]["coverage_mismatch"] == 0, p
    if objects is not None:
        assert res["object_names"] == objects


def test_fill_zero_normals_is_cycles_rule():
    ng = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    cn = np.array([[[0, 0, 0], [0, 0, 0], [0, 0, 0]],           # all zero: flat (Ng)
                   [[0, 0, 0], [0, 0.6, 0.8], [0, 0.8, 0.6]],   # one zero: the others' normalized sum
                   [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]], dtype=np.float64)
    out, n = user_scene.fill_zero_normals(cn, ng)
    assert n == 2
    assert out[0] == pytest.approx(np.tile(ng[0], (3, 1)))
    assert out[1, 0] == pytest.approx(np.array([0, 1.4, 1.4]) / np.linalg.norm([0, 1.4, 1.4]))
    assert out[1, 1:] == pytest.approx(cn[1, 1:]) and out[2] == pytest.approx(cn[2])


def test_zero_length_normals_are_shaded_as_cycles_shades_them(files):
    res = _check(files["zero-normal"], files["dir"] / "zn")
    _passes(res, ["Ball", "Folded sheet"])
    assert [w for w in res["warnings"] if "'Folded sheet'" in w and "zero-length normal" in w]
    bad = _check(files["zero-normal"], files["dir"] / "zn-raw", "--raw-normals")  # positive control
    assert bad["rc"] == 3 and "Folded sheet" in bad["error"] and "zero-length normal" in bad["error"]


def test_view_layers_the_enabled_one_alone_with_its_excludes(files):
    res = _check(files["view-layers"], files["dir"] / "vl")
    _passes(res, ["Always"])  # "Render A" (the first enabled) excludes "Only in B"
    assert [w for w in res["warnings"] if "'Render A'" in w and "3" in w]
    bad = _check(files["view-layers"], files["dir"] / "vl-old", "--every-layer")  # positive control
    assert bad["rc"] == 3 and "Combined" in bad["error"]


def test_scene_option_compares_that_scene(files):
    main = _check(files["scenes"], files["dir"] / "main")
    _passes(main, ["Main ball"])
    assert [w for w in main["warnings"] if "'Main'" in w and "2 scenes" in w]
    other = _check(files["scenes"], files["dir"] / "other", "--scene=Other")
    _passes(other, ["Other ball 0", "Other ball 1"])
    missing = _check(files["scenes"], files["dir"] / "missing", "--scene=Nope")
    assert missing["rc"] == 3 and "'Nope'" in missing["error"] and "'Other'" in missing["error"]


def test_camera_clip_range_is_honoured_in_povray(files):
    res = _check(files["clip"], files["dir"] / "clip")
    _passes(res, ["Cut ball", "Far ball", "Floor"])
    assert {w.split("'")[1] for w in res["warnings"] if "clip range" in w} >= {"Cut ball", "Floor"}
    bad = _check(files["clip"], files["dir"] / "clip-old", "--no-clip")  # positive control
    assert bad["rc"] == 0 and bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.01


def test_coinciding_faces_count_as_one_object(files):
    res = _check(files["coinciding"], files["dir"] / "co")
    _passes(res, ["Cone", "Tile 0", "Tile 1", "Tile 2"], part="shading")
    # the full frame differs where each renderer shows its own tile: the tiles' own colours
    assert res["passes"]["beauty"]["full"]["mean_abs"] > 1e-3
    said = [w for w in res["warnings"] if "coinciding faces" in w]
    # every pair of tiles, the inside-out one too; not the cone, whose body hides its contact
    assert {tuple(sorted(re.findall(r"'(Tile \d)'", w))) for w in said} == {
        ("Tile 0", "Tile 1"), ("Tile 0", "Tile 2"), ("Tile 1", "Tile 2")}, said
    assert not [w for w in said if "Cone" in w]
    # the z-fighting pixels (each renderer shows its own tile) are left out of the shading
    assert res["passes"]["beauty"]["shading"]["pixels"] < 0.99 * res["passes"]["beauty"]["coverage"]["pixels"]
    # positive controls: no coinciding faces, or only those facing one way (the inside-out tile's
    # top faces down), fail the coverage; shading where the renderers show different tiles fails it
    for flag in ("--no-coplanar", "--coplanar-facing"):
        bad = _check(files["coinciding"], files["dir"] / f"co-{flag[2:]}", flag)
        assert bad["rc"] == 0 and bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.005, flag
    bad = _check(files["coinciding"], files["dir"] / "co-shade-merged", "--shade-merged")
    assert bad["rc"] == 0 and bad["passes"]["beauty"]["shading"]["mean_abs"] > 1e-3
    assert bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] <= 0.005


@pytest.mark.parametrize("kind", ["sharp-quads", "sharp-quads-layer"])
def test_every_edge_sharp_is_shaded_as_cycles_shades_it(files, kind):
    """Flat per triangle without a sharp_face attribute, vertex normals with one (Cycles' rule)."""
    res = _check(files[kind], files["dir"] / kind)
    _passes(res, ["Bumpy"])
    bad = _check(files[kind], files["dir"] / f"{kind}-old", "--polygon-normals")  # positive control
    assert bad["rc"] == 0 and bad["passes"]["beauty"]["full"]["mean_abs"] > 1e-3


def test_linked_data_is_made_local_and_a_missing_library_is_named(files):
    res = _check(files["linked"], files["dir"] / "ln")
    _passes(res, ["Linked ball", "Local ball"])
    assert [w for w in res["warnings"] if "linked-gone.blend" in w and "not found" in w]
    bad = _check(files["linked"], files["dir"] / "ln-old", "--linked-as-is")  # positive control
    assert bad["rc"] == 3 and "read-only" in bad["error"]


def test_diffuse_and_glossy_materials_are_mapped_and_said(files):
    res = _check(files["legacy"], files["dir"] / "lg")
    _passes(res, ["Diffuse", "Glossy", "Mixed"])
    m = res["materials"]
    assert m["Diffuse"]["source"] == "diffuse" and m["Diffuse"]["pigment"] == pytest.approx([0.8, 0.2, 0.1])
    assert m["Diffuse"]["phong"] == 0.0
    assert m["Glossy"]["source"] == "glossy" and m["Glossy"]["diffuse"] == 0.0
    assert m["Glossy"]["phong_size"] == pytest.approx((1 / 0.3**4 - 1) / 2)
    assert m["Mixed"]["source"] == "diffuse+glossy" and m["Mixed"]["pigment"] == pytest.approx([0.1, 0.7, 0.2])
    assert m["Mixed"]["phong"] == pytest.approx(0.3) and m["Mixed"]["diffuse"] == pytest.approx(0.6 * 0.7)
    assert len([w for w in res["warnings"] if "mapped like a Principled BSDF" in w]) == 3
    old = _check(files["legacy"], files["dir"] / "lg-old", "--no-legacy")  # positive control: default finish
    assert {v["source"] for v in old["materials"].values()} == {"default"}
    assert old["materials"]["Diffuse"]["pigment"] == pytest.approx([0.8, 0.8, 0.8])


def test_holdouts_are_named_in_a_warning(files):
    """Compared as ordinary objects (tests/test_panorama.py has their positive control): each holdout is
    named, the other objects are not."""
    res = _check(files["holdout"], files["dir"] / "ho")
    _passes(res, ["Ball in held", "Held ball", "Plain ball"])
    held = sorted(w.split("'")[1] for w in res["warnings"] if "is a holdout" in w)
    assert held == ["Ball in held", "Held ball"]
