"""Scene extraction (bpy, in the baseline suite's child process) and its saved form, on the user file
of tests/pipeline/make_user_blend.py: render-evaluated modifiers, corner normals (smooth, flat, sharp
edges), a mirrored object, Principled materials, lights, the camera, and the error cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from phong_approx.blender import mapping, scene_data
from phong_approx.core import scene_desc

from tests.pipeline import suite


@pytest.fixture(scope="module")
def user():
    out, res = suite.baseline_results()
    return scene_data.load(out / "user" / "data")


def _obj(data, name):
    return next(o for o in scene_desc.objects(data) if o["name"] == name)


def _corner_normals(o):
    return o["normals"][o["normal_indices"]]  # (T, 3, 3)


def _corners(o):
    return o["vertices"][o["faces"]]


def test_camera_and_frame(user):
    cam = user["camera"]
    assert cam["type"] == "PERSP" and cam["sensor_fit"] == "VERTICAL"
    assert cam["sensor_height"] == pytest.approx(18.0) and cam["lens"] == pytest.approx(30.0)
    assert (cam["shift_x"], cam["shift_y"]) == pytest.approx((0.12, -0.07))
    m = np.array(cam["matrix"])
    assert np.allclose(m[:3, :3].T @ m[:3, :3], np.eye(3), atol=1e-6)  # scale removed, rotation kept
    assert m[:3, 3] == pytest.approx([0.8, -8.0, 3.2])
    assert scene_data.frame_size(user) == (960, 540)  # 1920×1080 at 50 %
    assert scene_data.frame_size(user, 160) == (160, 90)


def test_lights_follow_the_contract_spot_included(user):
    by_name = {li["name"]: li for li in user["lights"]}
    assert set(by_name) == {"Orange point", "Blue sun", "Spot"}
    spot = by_name["Spot"]  # Blender's default cone: 45°, blend 0.15
    assert spot["type"] == "SPOT" and spot["color"] == pytest.approx([0.5, 0.5, 0.5], rel=1e-6)
    assert spot["cos_outer"] == pytest.approx(math.cos(math.radians(22.5)), abs=1e-6)
    pt, sun = by_name["Orange point"], by_name["Blue sun"]
    assert pt["type"] == "POINT" and pt["location"] == pytest.approx([-3.0, -6.0, 4.0])
    assert pt["color"] == pytest.approx([0.7, 0.42, 0.28], rel=1e-6)  # colour · 700 W / 1000
    assert sun["type"] == "SUN" and sun["color"] == pytest.approx([0.2, 0.28, 0.4], rel=1e-6)
    towards = np.array([2.0, -4.0, 5.0]) / np.linalg.norm([2.0, -4.0, 5.0])  # the sun aims at the origin
    assert sun["direction"] == pytest.approx(towards.tolist(), abs=1e-6)
    assert not [w for w in user["warnings"] if "skipped" in w]


def test_modifiers_are_applied_at_render_levels(user):
    sub = _obj(user, "Mirrored Suzanne")
    # Suzanne's base mesh has 968 triangles; the modifier's viewport level is 0, its render level 2
    assert len(sub["faces"]) > 10 * 968 // 2
    cube = _obj(user, "Flat cube")
    assert len(cube["faces"]) > 12  # bevelled (a plain cube has 12 triangles)


def test_mirrored_object_normals_point_outwards(user):
    o = _obj(user, "Mirrored Suzanne")
    assert o["negative_scale"]
    c = _corners(o)
    centre = o["vertices"].mean(axis=0)
    outward = np.einsum("tkc,tkc->tk", _corner_normals(o), c - centre)
    assert np.mean(outward > 0) > 0.75  # a flipped (wrong-handed) transform gives < 0.25


def test_smooth_sphere_has_radial_normals(user):
    o = _obj(user, "Smooth sphere")
    c, n = _corners(o), _corner_normals(o)
    centre = np.array([-2.2, 0.0, 0.0])
    radial = (c - centre) / np.linalg.norm(c - centre, axis=-1, keepdims=True)
    assert np.min(np.einsum("tkc,tkc->tk", n, radial)) > 0.9999
    assert np.allclose(np.linalg.norm(o["normals"], axis=1), 1.0, atol=1e-9)
    assert o["smooth"].all()


def test_flat_faces_use_their_own_normal(user):
    o = _obj(user, "Flat cube")
    assert not o["smooth"].any()
    c, n = _corners(o), _corner_normals(o)
    assert np.allclose(n[:, 0], n[:, 1]) and np.allclose(n[:, 0], n[:, 2])
    for e in (c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]):
        e = e / np.linalg.norm(e, axis=1, keepdims=True)
        assert np.max(np.abs(np.einsum("tc,tc->t", n[:, 0], e))) < 1e-6


def test_sharp_edges_split_the_smooth_normals(user):
    o = _obj(user, "Sharp-edged cylinder")
    assert o["smooth"].all()
    a = math.radians(10)
    axis = np.array([0.0, -math.sin(a), math.cos(a)])  # local z after the 10° tilt about x
    d = np.abs(np.einsum("tkc,c->tk", _corner_normals(o), axis))
    caps = np.all(d > 1 - 1e-6, axis=1)
    sides = np.all(d < 1e-5, axis=1)
    # every triangle is a cap (normals = axis) or a side (normals ⟂ axis): nothing averaged at the rims
    assert np.all(caps | sides) and caps.sum() == 60 and sides.sum() == 64


def test_materials_principled_mapping_and_default(user):
    by = {m["name"]: m for m in user["materials"]}
    red = by["Red"]
    assert red["source"] == "principled"
    assert red["pigment"] == pytest.approx([0.8, 0.15, 0.1], rel=1e-6)
    assert red["phong_size"] == pytest.approx(mapping.roughness_to_phong_size(0.3), rel=1e-5)
    assert (red["ambient"], red["diffuse"], red["phong"]) == (mapping.DEFAULT_AMBIENT, mapping.DEFAULT_DIFFUSE,
                                                             mapping.DEFAULT_PHONG)
    default = by[None]
    assert default["source"] == "default" and default["pigment"] == pytest.approx([0.8, 0.8, 0.8])
    cyl = _obj(user, "Sharp-edged cylinder")
    assert {user["materials"][i]["name"] for i in np.unique(cyl["material"])} == {None}


def test_save_load_round_trip(user, tmp_path):
    scene_data.save(user, tmp_path / "again")
    back = scene_data.load(tmp_path / "again")
    assert back["camera"] == user["camera"] and back["lights"] == user["lights"]
    assert back["sources"] == user["sources"] and back["bindings"] == user["bindings"]
    for k in scene_desc.ARRAYS:
        if k in user or scene_desc.ARRAYS[k][2]:  # optional arrays (mesh_uvs) only when a scene has them
            assert np.array_equal(user[k], back[k]) and user[k].dtype == back[k].dtype, k
    with pytest.raises(scene_data.SceneDataError, match="nowhere"):
        scene_data.load(tmp_path / "nowhere")


@pytest.mark.parametrize("case", ["missing", "garbage", "truncated"])
def test_unreadable_blend_is_a_clear_error_naming_the_file(case):
    _out, res = suite.baseline_results()
    err = res["errors"][case]
    assert err is not None and err["type"] == "SceneDataError"
    assert err["path"] in err["message"]


def test_custom_normals_are_kept(user):
    o = _obj(user, "Custom-normal grid")
    lean = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    assert np.allclose(o["normals"], lean, atol=1e-4)  # not the grid's own +Z


def test_embedded_scripts_do_not_run_when_a_file_is_opened():
    _out, res = suite.baseline_results()
    assert res["embedded_script_ran"] is False


@pytest.mark.parametrize("mode,ran", [("plain", True), ("guarded", False)])
def test_embedded_scripts_do_not_run_even_with_auto_run_enabled(tmp_path, mode, ran):
    """With the user's preference "Auto Run Python Scripts" ON, a plain open runs the file's registered
    script (the positive control: the threat is real here) and ``scene_data.open_blend`` does not."""
    p = suite.run_script(suite.HERE / "autorun_check.py", mode, tmp_path)
    assert f"ran={ran}" in p.stdout.splitlines(), p.stdout[-2000:]
    assert (tmp_path / "user.blend.script-ran").exists() is ran


def test_objects_crossing_the_clip_range_are_warned_about(user):
    near = dict(user, camera=dict(user["camera"], clip_start=9.0))
    msgs = scene_data.clip_warnings(near)
    assert msgs and all("clip range" in m for m in msgs)
    assert any("'Flat cube'" in m for m in msgs) or any("'Smooth sphere'" in m for m in msgs)
    assert scene_data.clip_warnings(user) == []
