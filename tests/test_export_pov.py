"""The exporter (pure Python) and POV-Ray's reading of it: camera, shading, passes, scale, files."""

from __future__ import annotations

import numpy as np
import pytest
from phong_approx.core import export_pov, scene_desc
from phong_pipeline.workers import povray

from tests.pipeline import suite, synthetic


def _render(data, tmp_path, pass_name, w, h):
    job = export_pov.write_pov(data, tmp_path, pass_name, w, h)
    r = povray.render(job["ini"], pass_name=pass_name)
    assert r["ok"], r["message"]
    return job, povray.load_image(r["image"])


def test_pixel_rays_match_blenders_own_projection():
    """baseline_suite projects points along our pixel-centre rays with Blender's world_to_camera_view,
    for the user camera (vertical fit, shift, 16:9) and for orthographic, AUTO portrait and non-square
    pixel cameras: they land on the pixel centres."""
    _out, res = suite.baseline_results()
    checks = res["camera_checks"]
    assert {c["type"] for c in checks.values()} == {"PERSP", "ORTHO"}
    assert {c["fit"] for c in checks.values()} == {"AUTO", "HORIZONTAL", "VERTICAL"}
    for name, c in checks.items():
        assert c["max_pixel_error"] < 1e-3, name


@pytest.mark.parametrize("cam", [
    synthetic.camera(),
    synthetic.camera(lens=90.0, sensor_fit="VERTICAL", shift=(0.15, -0.1), tilt_deg=12.0),
    synthetic.camera(kind="ORTHO", ortho_scale=3.0, sensor_fit="HORIZONTAL", shift=(-0.1, 0.2)),
    synthetic.camera(lens=100.0, aspect=(2.0, 1.0)),
], ids=["straight", "vertical-shift-tilt", "ortho-shift", "pixel-aspect"])
@pytest.mark.povray
def test_povray_renders_the_analytic_image(cam, tmp_path):
    """POV-Ray, fed our camera and finish, gives the contract's formula along our pixel rays."""
    data = synthetic.quad_scene(cam=cam, lights=[
        {"name": "Key", "type": "POINT", "location": [0.6, 0.4, 3.0], "color": [0.6, 0.5, 0.4]},
        {"name": "Sun", "type": "SUN", "direction": (np.array([-0.3, 0.2, 1.0]) / np.linalg.norm([-0.3, 0.2, 1.0])).tolist(),
         "color": [0.2, 0.3, 0.35]},
    ])
    w, h = 12, 9
    org, d = export_pov.pixel_rays(cam, w, h)
    for pass_name in export_pov.PASSES:
        job, img = _render(data, tmp_path / pass_name, pass_name, w, h)
        assert job["scale"] == 1.0
        want, inside = synthetic.analytic(data, org, d, pass_name)
        assert inside.sum() >= 0.5 * w * h
        assert np.max(np.abs(img[inside] - want[inside])) < 5e-5, pass_name
        assert np.all(img[~inside] == 0)


@pytest.mark.povray
def test_custom_normals_survive_povrays_equal_normal_rule(tmp_path):
    """Three equal corner normals would make POV-Ray shade with the flat normal: the exporter spreads
    them (keep_smooth_normals) and POV-Ray then shades with the custom normal."""
    lean = (0.3, -0.2, 1.0)
    data = synthetic.quad_scene(normal=lean, material={"phong": 0.0})
    w, h = 9, 9
    org, d = export_pov.pixel_rays(data["camera"], w, h)
    _job, img = _render(data, tmp_path, "beauty", w, h)
    want, inside = synthetic.analytic(data, org, d)
    flat, _ = synthetic.analytic(synthetic.quad_scene(material={"phong": 0.0}), org, d)
    assert np.max(np.abs(want[inside] - flat[inside])) > 0.02  # the lean matters
    assert np.max(np.abs(img[inside] - want[inside])) < 5e-5
    o = scene_desc.objects(data)[0]
    normals, nidx = export_pov.keep_smooth_normals(o["vertices"], o["faces"], o["normals"], o["normal_indices"])
    n = normals[nidx]
    assert np.all(np.sum((n[:, 0] - n[:, 1]) ** 2, -1) > export_pov.POV_EPSILON)
    assert np.allclose(n.mean(axis=1), o["normals"][0], atol=1e-9)
    # untouched when the equal normals ARE the flat normal
    flat_o = synthetic.quad_objects()["objects"][0]
    same = export_pov.keep_smooth_normals(flat_o["vertices"], flat_o["faces"], flat_o["normals"],
                                          flat_o["normal_indices"])
    assert len(same[0]) == 1


@pytest.mark.povray
def test_values_above_one_are_scaled_and_restored(tmp_path):
    data = synthetic.quad_scene(material={"pigment": [1.7, 0.85, 0.2], "ambient": 1.0, "diffuse": 0.0,
                                          "phong": 0.0}, lights=[])
    job, img = _render(data, tmp_path, "beauty", 9, 9)
    assert job["scale"] == pytest.approx(1.7)
    assert img[4, 4] == pytest.approx([1.7, 0.85, 0.2], abs=1.7 / 65535)
    assert '"scale": 1.7' in (tmp_path / "beauty.json").read_text()


def test_sdl_writes_every_finish_value_and_the_passes_differ(tmp_path):
    data = synthetic.quad_scene(lights=[{"name": "S", "type": "SUN", "direction": [0.0, 0.6, 0.8],
                                         "color": [0.5, 0.5, 0.5]}])
    b = export_pov.write_pov(data, tmp_path, "beauty", 16, 9)
    s = export_pov.write_pov(data, tmp_path, "specular", 16, 9)
    beauty, spec = b["pov"].read_text(), s["pov"].read_text()
    for kw in ("ambient", "emission", "diffuse", "brilliance 1", "phong 0.4", "phong_size 20", "specular 0",
               "roughness", "metallic 0", "reflection { 0 }", "crand 0", "no_shadow", "mesh2",
               "vertex_vectors", "normal_vectors", "face_indices", "normal_indices",
               "assumed_gamma 1.0", "ambient_light"):
        assert kw in beauty and kw in spec, kw
    assert "ambient rgb <0.1, 0.1, 0.1>" in beauty and "diffuse 0.5" in beauty
    assert "ambient rgb <0, 0, 0>" in spec and "diffuse 0 " in spec
    # sun: parallel light from the sun direction, Blender (x, y, z) → POV-Ray <x, z, y>
    assert "parallel point_at <0, 0, 0>" in beauty and "<0, 800, 600>" in beauty
    assert "fade" not in beauty
    ini = b["ini"].read_text()
    for kv in ("Input_File_Name=beauty.pov", "Output_File_Name=beauty.png", "Width=16", "Height=9",
               "Antialias=Off", "Output_File_Type=N", "Bits_Per_Color=16", "File_Gamma=1.0", "Display=Off",
               "Verbose=Off"):
        assert kv in ini.splitlines(), kv
    conf = (tmp_path / ".povray" / "3.7" / "povray.conf").read_text()
    assert f"read+write = {tmp_path.resolve()}" in conf and "restricted" in conf
    aa = export_pov.write_pov(data, tmp_path / "aa", "beauty", 16, 9, antialias=True)
    assert "Antialias=On" in aa["ini"].read_text().splitlines()


def test_view_plane_follows_cycles_sensor_fit():
    cam = synthetic.camera(lens=50.0)
    assert export_pov.view_plane(cam, 160, 90)["horizontal_fit"]
    assert not export_pov.view_plane(cam, 90, 160)["horizontal_fit"]
    assert not export_pov.view_plane(cam, 100, 100)["horizontal_fit"]  # AUTO: horizontal iff xr > yr
    vp = export_pov.view_plane(dict(cam, sensor_fit="VERTICAL", shift_x=0.1), 160, 90)
    assert vp["full_height"] == pytest.approx(24.0 / 50.0)
    assert vp["full_width"] == pytest.approx(24.0 / 50.0 * 160 / 90)
    assert vp["dx"] == pytest.approx(0.1 * 24.0 / 50.0)
    assert export_pov.b2p([1.0, 2.0, 3.0]).tolist() == [1.0, 3.0, 2.0]


def test_bad_arguments_are_refused(tmp_path):
    data = synthetic.quad_scene()
    with pytest.raises(ValueError, match="pass 'diffuse'"):
        export_pov.write_pov(data, tmp_path, "diffuse", 9, 9)
    with pytest.raises(ValueError, match="0x9"):
        export_pov.write_pov(data, tmp_path, "beauty", 0, 9)
    bad = synthetic.quad_scene(lights=[{"name": "Area", "type": "AREA", "color": [1, 1, 1]}])
    with pytest.raises(export_pov.ExportError, match="Area"):
        export_pov.write_pov(bad, tmp_path, "beauty", 9, 9)


def test_clip_planes_follow_the_matrix_of_each_crossing_instance_only():
    """Issue 18's camera clip under issue 19's instancing: ``clipped_by`` after an instance's matrix
    (world space), on the instances that cross the clip range (scene_desc.crossing_clip) alone."""
    q = synthetic.quad_objects()
    q["objects"].append(dict(q["objects"][0], name="Far", object_id=2,
                             vertices=np.asarray(q["objects"][0]["vertices"]) + [0.0, 0.0, -1.0]))
    d = synthetic.doc(q)
    for p in ("beauty", export_pov.ID_PASS):  # positive control: nothing crosses, nothing clipped
        assert "clipped_by" not in "".join(export_pov.instances_sdl(d, p))
    d["instance_matrix"] = d["instance_matrix"].copy()
    d["instance_matrix"][0, 2, 3] = 4.95  # 0.05 in front of the camera: inside clip_start
    assert scene_desc.crossing_clip(d).tolist() == [True, False]
    for p in ("beauty", export_pov.ID_PASS):
        objs = [ln for ln in "".join(export_pov.instances_sdl(d, p)).splitlines() if ln.startswith("object {")]
        assert len(objs) == 2
        assert objs[0].index("matrix") < objs[0].index("clipped_by") and "clipped_by" not in objs[1], objs
