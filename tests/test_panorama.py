"""Panoramic cameras and ray visibility (issue 18, items 3 and 8).

Equirectangular panoramas become POV-Ray's spherical camera (``core/panorama``): first the two ray
formulas side by side (pure numpy), then a file with objects all round an equirectangular camera with
an off-centre range (tests/pipeline/make_pano_blend.py) through every stage (real bpy/Cycles, POV-Ray),
with wrong spherical cameras as positive controls; a fisheye is a message naming the camera.
Holdouts (compared as ordinary objects: cleared in Blender's working copy) and objects not visible
to camera rays (left out)
on tests/pipeline/make_visibility_blend.py, each with the old behaviour as its positive control."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from phong_approx.core import export_pov, panorama, scene_desc

from tests.pipeline import suite

WIDTH = 96


def _camera(rng, **over):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q[:, 0] *= np.sign(np.linalg.det(q))
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = q, rng.normal(size=3)
    cam = {"name": "Pano", "type": "PANO", "panorama_type": "EQUIRECTANGULAR", "matrix": m.tolist(),
           "latitude_min": -0.9, "latitude_max": 1.3, "longitude_min": -2.5, "longitude_max": 2.9,
           "shift_x": 0.05, "shift_y": -0.03, "clip_start": 0.1, "clip_end": 50.0}
    return {**cam, **over}


def test_spherical_camera_traces_cycles_equirectangular_rays():
    rng = np.random.default_rng(7)
    for over in ({}, {"latitude_min": -math.pi / 2, "latitude_max": math.pi / 2, "longitude_min": -math.pi,
                      "longitude_max": math.pi, "shift_x": 0.0, "shift_y": 0.0}, {"longitude_max": 5.0}):
        cam = _camera(rng, **over)
        ref = panorama.cycles_rays(cam, 41, 23)
        sv = panorama.spherical_vectors(cam)
        assert np.abs(panorama.povray_rays(sv, 41, 23) - ref).max() < 1e-12
        assert export_pov.pixel_rays(cam, 41, 23)[1] == pytest.approx(ref, abs=1e-12)
        # positive controls: turned the other way about up, or up made perpendicular to the direction
        assert np.abs(panorama.povray_rays({**sv, "up": -sv["up"]}, 41, 23) - ref).max() > 0.1
        up = sv["up"] - sv["direction"] * (sv["up"] @ sv["direction"])
        plain = np.abs(panorama.povray_rays({**sv, "up": up / np.linalg.norm(up)}, 41, 23) - ref).max()
        lat0, lat1 = panorama.ranges(cam)[2:]
        assert plain > 0.01 if abs(lat0 + lat1) > 0.1 else plain < 1e-12  # right only for a centred latitude
    # the frame centre looks along the camera's −Z for a centred range
    c = _camera(rng, latitude_min=-0.5, latitude_max=0.5, longitude_min=-1.0, longitude_max=1.0, shift_x=0.0,
                shift_y=0.0)
    assert panorama.cycles_rays(c, 2, 2).mean(axis=(0, 1)) / np.linalg.norm(
        panorama.cycles_rays(c, 2, 2).mean(axis=(0, 1))) == pytest.approx(-np.asarray(c["matrix"])[:3, 2])


def test_spherical_sdl_and_refusals_name_the_camera():
    cam = _camera(np.random.default_rng(1))
    sdl = export_pov.camera_sdl(cam, 64, 32)
    h, v = (float(x) for x in sdl.split("angle ")[1].split("\n")[0].split(","))
    lon0, lon1, lat0, lat1 = panorama.ranges(cam)
    assert "spherical" in sdl and h == pytest.approx(math.degrees(lon1 - lon0)) and v == pytest.approx(
        math.degrees(lat1 - lat0))
    assert panorama.check({**cam, "panorama_type": "MIRRORBALL"}) is None  # core.mesh_camera draws it
    assert panorama.check({**cam, "panorama_type": "FISHEYE_NEW"}) == "a fisheye new panorama"
    assert "reversed" in panorama.check({**cam, "latitude_min": 1.0, "latitude_max": 0.5})
    data = {"camera": {**cam, "name": "Odd\ncam", "panorama_type": "FISHEYE_NEW"}, "lights": [],
            "materials": []}
    with pytest.raises(export_pov.ExportError, match=r"camera 'Odd\\ncam' is a fisheye new panorama"):
        export_pov.check_scene(data)


def _fisheye(**over):
    m = np.eye(4)
    m[:3, :3] = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]  # a turned camera (a cyclic permutation of the axes)
    m[:3, 3] = [0.4, -1.5, 2.0]
    return {"name": "Fish", "type": "PANO", "panorama_type": "FISHEYE_EQUISOLID", "matrix": m.tolist(),
            "fisheye_fov": 2 * math.pi, "fisheye_lens": 10.5, "sensor_width": 36.0, "sensor_height": 24.0,
            "sensor_fit": "AUTO", "shift_x": 0.0, "shift_y": 0.0, "clip_start": 0.1, "clip_end": 30.0,
            "pixel_aspect_x": 1.0, "pixel_aspect_y": 1.0, **over}


def test_equisolid_rays_are_the_lens_formula():
    """Cycles' equisolid fisheye: a pixel at r mm from the sensor centre looks θ off the view axis
    with r = 2 f sin(θ/2), towards its own side of the frame; beyond the field of view, no ray."""
    from phong_approx.core import mesh_camera

    w, h = 31, 17
    for fov, fit, lens in ((2 * math.pi, "AUTO", 8.0), (math.radians(150), "VERTICAL", 10.5)):
        cam = _fisheye(fisheye_fov=fov, sensor_fit=fit, fisheye_lens=lens)
        d, ok = mesh_camera.cycles_rays(cam, w, h)
        m3 = np.asarray(cam["matrix"])[:3, :3]
        size = 36.0 if fit == "AUTO" else 24.0
        sw, sh = (size, size * h / w) if fit == "AUTO" else (size * w / h, size)
        xs = ((np.arange(w) + 0.5) / w - 0.5) * sw
        ys = (0.5 - (np.arange(h) + 0.5) / h) * sh  # rows from the top
        X, Y = np.meshgrid(xs, ys)
        r = np.hypot(X, Y)
        want = r <= 2 * lens * math.sin(fov / 4)
        assert np.array_equal(ok, want) and 0 < want.sum() < w * h
        theta = np.arccos(np.clip(d @ -m3[:, 2], -1, 1))
        assert np.allclose(2 * lens * np.sin(theta / 2)[ok], r[ok], atol=1e-9)
        side = np.stack([d @ m3[:, 0], d @ m3[:, 1]], axis=-1)
        assert np.all((side[..., 0] * X + side[..., 1] * Y)[ok & (r > 1)] > 0)
        assert np.all(d[~ok] == 0)


def test_mesh_camera_sdl_holds_each_pixels_ray_where_povray_looks():
    """The mesh camera's triangles, read back from its SDL: pixel (i, j)'s face holds the (u, v)
    POV-Ray 3.7.0 looks it up at (i/W, 1 − j/H; the last column (W − 1.5)/W, the first row
    1 − 0.5/H), that point is the camera (the translation), and the face's normal reversed is
    Cycles' ray in POV-Ray's axes; a pixel without a ray starts beyond clip_end, pointing away."""
    import re

    from phong_approx.core import mesh_camera

    w, h = 9, 5
    cam = _fisheye(fisheye_fov=math.radians(160))
    text = export_pov.camera_sdl(cam, w, h)
    block = lambda name: re.search(name + r" \{ (\d+),(.*?)\}", text, re.S)  # noqa: E731
    nums = lambda s: np.array([float(x) for x in re.findall(r"[-+0-9.e]+", s)])  # noqa: E731
    verts = nums(block("vertex_vectors").group(2)).reshape(-1, 3, 3)
    uvs = nums(block("uv_vectors").group(2)).reshape(-1, 3, 2)
    at = nums(re.search(r"translate <([^>]*)>", text).group(1))
    assert "mesh_camera { 1 3 mesh" in text and "direction <0, 0, -1>" in text and len(verts) == w * h
    assert np.allclose(at, export_pov.b2p(np.asarray(cam["matrix"])[:3, 3]), atol=0)
    d, ok = mesh_camera.cycles_rays(cam, w, h)
    assert 0 < ok.sum() < w * h
    for k in range(w * h):
        j, i = divmod(k, w)
        u = (w - 1.5) / w if i == w - 1 else i / w
        v = 1 - 0.5 / h if j == 0 else 1 - j / h
        t = uvs[k]
        (p1u, p1v), (p2u, p2v), (p3u, p3v) = t  # POV-Ray's barycentrics (distribution 3), in its order
        scale = (p2u - p1u) * (p3v - p1v) - (p3u - p1u) * (p2v - p1v)
        bary = np.array([((p2u - u) * (p3v - v) - (p3u - u) * (p2v - v)) / scale,
                         ((p3u - u) * (p1v - v) - (p1u - u) * (p3v - v)) / scale,
                         ((p1u - u) * (p2v - v) - (p2u - u) * (p1v - v)) / scale])
        assert bary.min() >= (0 if i == 0 else 0.05), (i, j, bary)  # the first column: on an edge, exactly
        assert np.all(t >= 0) and np.all(t < 1)  # POV-Ray 3.7.0 crashes on UVs outside
        point = bary @ verts[k]
        normal = np.cross(verts[k][1] - verts[k][0], verts[k][2] - verts[k][0])
        normal /= np.linalg.norm(normal)
        if ok[j, i]:
            assert np.linalg.norm(point) < 1e-6 and np.allclose(normal, export_pov.b2p(d[j, i]), atol=1e-7)
        else:
            assert np.linalg.norm(point) > cam["clip_end"] and point @ normal > 0
    # refused with antialiasing: POV-Ray would look sub-pixel points up, found on no face
    with pytest.raises(export_pov.ExportError, match="without --antialias"):
        export_pov.write_pov({"camera": cam, "lights": [], "materials": [], "meshes": []}, Path("/nonexistent"),
                             "beauty", w, h, antialias=True)


def test_panorama_clips_by_distance_not_depth():
    """An object behind a panoramic camera is inside its clip range (depth planes would cut it away)."""
    cam = _camera(np.random.default_rng(2), clip_start=0.5, clip_end=10.0)
    m = np.asarray(cam["matrix"])
    b = scene_desc.SceneBuilder()
    cube = np.array([[x, y, z] for x in (-.2, .2) for y in (-.2, .2) for z in (-.2, .2)], dtype=np.float64)
    faces = np.array([[0, 1, 3], [0, 3, 2]], dtype=np.int32)
    normals = np.array([[1.0, 0, 0]])
    for k, where in enumerate((m[:3, 3] + 3 * m[:3, 2], m[:3, 3] + 12 * m[:3, 2], m[:3, 3] + 0.3 * m[:3, 0])):
        mi = b.add_mesh(str(k), cube + where, normals, faces, np.zeros((2, 3), np.int32), np.zeros(2, np.int32),
                        np.ones(2, bool), False)
        b.add_instances([mi], np.eye(4)[None], [b.source(f"o{k}", k + 1)], [b.binding([0])])
    doc = b.document({"camera": cam, "lights": [], "materials": [{"name": "m"}], "warnings": []})
    assert scene_desc.crossing_clip(doc).tolist() == [False, True, True]  # behind: in; far: out; near: out
    assert "sphere" in panorama.clip_sdl(cam, export_pov.b2p, lambda v: str(list(v)))


# --- real files ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("pano")
    out = {"dir": d}
    for kind in ("equirect", "equirect-full", *OTHERS, "custom"):
        out[kind] = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_pano_blend.py", kind, out[kind])
    out["visibility"] = d / "visibility.blend"
    suite.run_script(suite.HERE / "make_visibility_blend.py", out["visibility"])
    return out


def _baseline(res, objects):
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    assert res["object_names"] == objects
    for p in ("beauty", "specular"):
        assert res["passes"][p]["ref_max"] > 0.05
        assert res["passes"][p]["full"]["mean_abs"] <= 1e-4, p
        assert res["passes"][p]["full"]["fail_fraction"] <= 0.002, p
        assert res["passes"][p]["coverage"]["coverage_mismatch"] == 0, p


ROUND = ["Above", "Ahead", "Behind", "Behind left", "Below", "Left", "Right"]
OTHERS = ["fisheye", "equidistant", "polynomial", "mirrorball", "cubeface", "cylindrical"]  # make_pano_blend's


@pytest.mark.parametrize("kind", OTHERS)
def test_other_panoramas_match_cycles_through_the_mesh_camera(files, kind):
    """Fisheyes (the 360° equisolid one of the corpus), mirror ball, cube-map face, cylindrical:
    POV-Ray's mesh camera holding Cycles' ray of every pixel (core.mesh_camera) sees every object
    where Cycles does and shades it the same."""
    res = suite.real_file_check(files[kind], files["dir"] / kind, WIDTH)
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    assert res["object_names"] == ROUND and res["camera"]["type"] == "PANO"
    for p in ("beauty", "specular"):
        r = res["passes"][p]
        assert r["ref_max"] > 0.05 and r["coverage"]["hit_fraction"] > 0.05, p
        assert r["full"]["mean_abs"] <= 1e-4 and r["full"]["fail_fraction"] <= 0.002, p
        assert r["coverage"]["coverage_mismatch"] <= 0.001 and r["ok"], p


def test_positive_control_the_mesh_camera_looked_up_at_pixel_centres_fails(files):
    """The mesh camera's pixels looked up at their centres (as POV-Ray's docs suggest, not where
    POV-Ray 3.7.0 looks): most rays are found nowhere, and the coverage fails."""
    bad = suite.real_file_check(files["fisheye"], files["dir"] / "bad-mesh", WIDTH, "--mesh-camera-centres")
    assert bad["rc"] == 0, bad.get("error") or bad["stderr"]
    for p in ("beauty", "specular"):
        assert bad["passes"][p]["coverage"]["coverage_mismatch"] > 0.05 and not bad["passes"][p]["ok"], p


@pytest.mark.parametrize("kind", ["equirect", "equirect-full"])
def test_equirectangular_camera_matches_cycles_pixel_for_pixel(files, kind):
    res = suite.real_file_check(files[kind], files["dir"] / kind, WIDTH)
    _baseline(res, ROUND)
    assert res["camera"]["type"] == "PANO" and res["size"] == [WIDTH, WIDTH // 2]
    seen = {k for k, (pov, bl) in res["per_object"].items() if k != "0" and bl > 0}
    # every object is seen but the one beyond clip_end (full sphere, far clip: all of them)
    assert len(seen) == (7 if kind == "equirect-full" else 6)
    assert res["passes"]["beauty"]["coverage"]["hit_fraction"] > 0.1
    clipped = sorted(w.split("'")[1] for w in res["warnings"] if "clip range" in w)
    assert clipped == ([] if kind == "equirect-full" else ROUND)  # "Behind left" wholly beyond


@pytest.mark.parametrize("flag, least", [("--pano-mirrored", 0.03), ("--pano-orthonormal", 0.03),
                                         ("--no-clip", 0.01), ("--pano-plane-clip", 0.01)])
def test_positive_control_a_wrong_spherical_camera_or_clip_fails_coverage(files, flag, least):
    """Mirrored; a plain rotated frame (wrong off-centre); not clipped; clipped by depth planes."""
    bad = suite.real_file_check(files["equirect"], files["dir"] / f"bad{flag}", WIDTH, flag)
    assert bad["rc"] == 0, bad.get("error") or bad["stderr"]
    for p in ("beauty", "specular"):
        assert bad["passes"][p]["coverage"]["coverage_mismatch"] > least, p
        assert not bad["passes"][p]["ok"]


def test_holdouts_and_ray_visibility(files):
    res = suite.real_file_check(files["visibility"], files["dir"] / "vis", 80)
    _baseline(res, ["Back ball", "Floor", "Held box", "Hole", "No rays", "Wall"])
    said = " | ".join(res["warnings"])
    assert "'Ghost' is not visible to camera rays" in said and "'Only indirect' is in an Indirect Only" in said
    assert "'Hole' is a holdout" in said and "'Held box' is a holdout" in said and "'No rays'" not in said
    # positive controls: holdouts left in Blender's working copy (as before: a black hole in its beauty
    # pass, the object's own ids and specular) fail the shading; the ghost and the indirect-only
    # sphere exported like the others fail the coverage
    kept = suite.real_file_check(files["visibility"], files["dir"] / "vis-kept", 80, "--holdouts-kept")
    assert kept["rc"] == 0 and kept["passes"]["beauty"]["shading"]["mean_abs"] > 1e-2
    assert kept["passes"]["beauty"]["coverage"]["coverage_mismatch"] == 0
    assert kept["passes"]["specular"]["shading"]["ok"]
    ghost = suite.real_file_check(files["visibility"], files["dir"] / "vis-ghost", 80, "--camera-invisible-shown")
    assert ghost["rc"] == 0 and ghost["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.03


def _run(files, out, *blends, extra=()):
    return subprocess.run([str(suite.REPO / ".venv" / "bin" / "phong-approx"), "run",
                           *(a for b in blends for a in ("--blend", str(files[b]))), "--methods", "exact",
                           "--resolution", str(WIDTH), "--out", str(out), "--cache", str(files["dir"] / "cache"),
                           "--jobs", "1", "--no-report", "--quiet", *extra],
                          capture_output=True, text=True, timeout=900, env=suite.child_env(), cwd=suite.REPO)


def test_pipeline_run_compares_the_panoramas_and_a_custom_camera_from_the_automatic_camera(files):
    """The equirectangular panorama and the 360° fisheye are compared as they are; a custom camera,
    which POV-Ray cannot draw, is replaced by the automatic camera in both renderers with a warning
    naming it, and the file passes; with the automatic camera off (``--no-auto-camera``: what every
    run did before for such a camera) the file fails naming it."""
    out = files["dir"] / "run"
    p = _run(files, out, "equirect", "fisheye", "custom", "visibility")
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    by = {s["name"]: s for s in res["scenes"]}
    names = ("equirect.blend", "fisheye.blend", "custom.blend", "visibility.blend")
    ok = {(r["scene"], r["pass"]): r["ok"] for r in res["baseline"]["rows"]}
    assert ok == {(s, p): True for s in names for p in ("beauty", "specular")}
    assert by["fisheye.blend"]["compared"]["camera"] == "fisheye equisolid panorama"
    custom = by["custom.blend"]
    said = [w for w in custom["warnings"] if w.startswith("camera: automatic")]
    assert custom["error"] is None and len(said) == 1, custom["warnings"]
    assert "camera 'Custom' is a 'CUSTOM' camera, which POV-Ray 3.7 cannot draw" in said[0]
    assert custom["compared"]["camera"] == "perspective" and custom["compared"]["automatic_camera"] is True
    beauty = next(r for r in res["records"] if (r["scene"], r["pass"]) == ("custom.blend", "beauty"))
    assert len({o["object"] for o in beauty["by_object"]} & set(ROUND)) >= 5  # the spheres are in its frame
    pano, vis = by["equirect.blend"]["compared"], by["visibility.blend"]["compared"]
    assert pano["camera"] == "equirectangular panorama" and vis["camera"] == "perspective"
    assert not any(by[n]["compared"].get("automatic_camera") for n in names if n != "custom.blend")
    assert sorted(vis["left_out"], key=lambda o: o["name"]) == [
        {"name": "Ghost", "why": "not visible to camera rays"},
        {"name": "Only indirect", "why": "in an Indirect Only collection"}]
    assert vis["holdouts"] == ["Held box", "Hole"]
    # positive control: the automatic camera off, the custom camera is what the export cannot match
    p = _run(files, files["dir"] / "run-no-auto", "custom", extra=("--no-auto-camera",))
    assert p.returncode != 0
    err = json.loads((files["dir"] / "run-no-auto" / "results.json").read_text())["scenes"][0]["error"]
    assert "camera 'Custom' is a 'CUSTOM' camera" in err and "Cycles' panoramic cameras are compared" in err, err


def test_report_line_names_the_camera_holdouts_and_objects_left_out():
    from phong_pipeline.client import report

    line = report.compared_text({"camera": "equirectangular panorama", "lights": {"POINT": 2}, "sub_lights": 2,
                                 "area_grid": 2, "objects": 5, "materials": {"principled": 5},
                                 "holdouts": ["Hole"], "left_out": [{"name": "Ghost", "why": "not visible to camera rays"}]})
    assert line.startswith("equirectangular panorama camera; lights 2 point")
    assert "holdouts compared as ordinary objects: Hole" in line
    assert "left out: Ghost (not visible to camera rays)" in line
    assert "camera" not in report.compared_text({"lights": {}, "objects": 1}).split(";")[0]  # older results
