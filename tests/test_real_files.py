"""Issue 9: each failure class of real user files, as a small synthetic .blend (make_real_blends.py),
through every stage (real bpy/Cycles, POV-Ray, OpenImageIO) by real_file_check.py, one process per
file: a file that crashes Blender costs only its own process.
"""

from __future__ import annotations

import pytest

from tests.pipeline import suite

WIDTH = 64
SHADING_MAX = 1e-4


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """{name: result} for every synthetic file, plus the controls; results are real_file_check's JSON."""
    d = tmp_path_factory.mktemp("real-files")
    files = {}
    for kind in ("freestyle", "multi-material", "hidden-layer", "no-camera", "huge-plane", "near-threshold",
                 "near-threshold-bright"):
        files[kind] = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_real_blends.py", kind, files[kind])
    runs = {k: (files[k], []) for k in files}
    runs["multi-material/corner-normals"] = (files["multi-material"], ["--corner-normals"])
    runs["no-camera/no-auto"] = (files["no-camera"], ["--no-auto-camera"])
    runs["huge-plane/no-clip"] = (files["huge-plane"], ["--no-clip"])
    runs["near-threshold-bright"] = (files["near-threshold-bright"], ["--bracket"])
    out = {"files": files}
    for name, (blend, flags) in runs.items():
        out[name] = suite.real_file_check(blend, d / name, WIDTH, *flags)
    return out


def _ok(res):
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    return res


def _shows_something(res):
    b = res["passes"]["beauty"]
    assert b["ref_max"] > 0.05 and b["ref_mean"] > 1e-3


def test_freestyle_no_longer_crashes_the_extraction(corpus):
    """Positive control: the extraction engine's render with Freestyle on dies by SIGSEGV (headless,
    Blender draws the strokes after an external engine); with the guard the file passes the baseline."""
    crash = suite.run_python(suite.HERE / "freestyle_crash.py", corpus["files"]["freestyle"])
    assert crash.returncode == -11, (crash.returncode, crash.stdout[-500:], crash.stderr[-500:])
    res = _ok(corpus["freestyle"])
    _shows_something(res)
    for p in ("beauty", "specular"):
        assert res["passes"][p]["full"]["mean_abs"] <= SHADING_MAX
        assert res["passes"][p]["coverage"]["coverage_mismatch"] == 0


def test_multi_material_mesh_is_shaded_per_face(corpus):
    """Two slots per face on a backdrop mixing flat and smooth faces: ≤ 1e-5 mean abs on both passes.
    Positive control: Blender's corner normals (what the extraction used) put it at > 1e-3."""
    res = _ok(corpus["multi-material"])
    _shows_something(res)
    for p in ("beauty", "specular"):
        assert res["passes"][p]["full"]["mean_abs"] <= 1e-5, p
        assert res["passes"][p]["full"]["fail_fraction"] == 0
    assert res["object_ids"] == res["ids_seen"]["povray"] == res["ids_seen"]["blender"] == [1, 2]  # backdrop, ball
    bad = _ok(corpus["multi-material/corner-normals"])
    assert bad["passes"]["beauty"]["full"]["mean_abs"] > 1e-3
    assert bad["passes"]["beauty"]["full"]["fail_fraction"] > 0.01


def test_lights_hidden_for_render_are_not_used(corpus):
    """A 2.7x-style hidden layer: its light is not rendered by Cycles and its matrix_world was never
    evaluated (stale, at the origin); only the visible sun lights the scene, in both renderers."""
    res = _ok(corpus["hidden-layer"])
    assert [li["name"] for li in res["lights"]] == ["Sun"]
    assert res["objects"] == 1  # the hidden ball is not exported either
    for p in ("beauty", "specular"):
        assert res["passes"][p]["full"]["mean_abs"] <= SHADING_MAX
    probe = suite.run_python("-c", "import bpy, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1]); "
                 "o = bpy.data.objects['Hidden lamp']; print(tuple(o.matrix_world.translation), tuple(o.location))",
                 corpus["files"]["hidden-layer"])
    stale, loc = _two_tuples(probe.stdout)
    assert stale == (0.0, 0.0, 0.0) and loc != stale  # the condition that misled the extraction


def _two_tuples(text):
    line = [ln for ln in text.splitlines() if ln.startswith("(")][-1]
    a, b = line.split(") (")
    return (tuple(float(v) for v in a.strip("() ").split(",")), tuple(float(v) for v in b.strip("() ").split(",")))


def test_file_without_camera_is_framed_automatically(corpus):
    """An asset file (no camera, no light): automatic camera and key light, the same in both stages,
    reported; the objects fill the frame without touching its border; --no-auto-camera refuses it."""
    res = _ok(corpus["no-camera"])
    assert res["warnings"][0].startswith("camera: automatic")
    assert res["warnings"][1].startswith("light: automatic key light")
    assert res["blender_warnings"][:2] == res["warnings"][:2]
    _shows_something(res)
    for p in ("beauty", "specular"):
        assert res["passes"][p]["full"]["mean_abs"] <= SHADING_MAX
        assert res["passes"][p]["coverage"]["coverage_mismatch"] == 0
    cov = res["passes"]["beauty"]["coverage"]
    assert cov["hit_fraction"] > 0.15
    refused = corpus["no-camera/no-auto"]
    assert refused["rc"] == 3 and "no-camera.blend" in refused["error"] and "no camera" in refused["error"]
    assert "--no-auto-camera" in refused["error"]


def test_huge_ground_plane_is_clipped_by_the_far_plane_in_both(corpus):
    """A plane scaled by −3162 at a grazing angle, clip_end 100: Blender clips it at the far plane, and
    POV-Ray now too (``clipped_by`` the clip range's planes): no coverage difference, the baseline holds.
    Positive control: unclipped (as before), POV-Ray shows the plane's horizon where Blender does not."""
    res = _ok(corpus["huge-plane"])
    for p in ("beauty", "specular"):
        b = res["passes"][p]
        assert b["full"]["mean_abs"] <= SHADING_MAX and b["full"]["fail_fraction"] <= 0.002, p
        assert b["coverage"]["coverage_mismatch"] == 0, p
    assert any("clip range" in w and "both renderers" in w for w in res["warnings"])
    bad = _ok(corpus["huge-plane/no-clip"])["passes"]["beauty"]
    assert bad["full"]["fail_fraction"] > 0.002
    assert bad["shading"]["ok"] and bad["shading"]["mean_abs"] <= SHADING_MAX
    cov = bad["coverage"]
    assert cov["coverage_mismatch"] > 0.005 and not cov["ok"]
    assert cov["ref_only"] == cov["n_mismatch"] and cov["test_only"] == 0


def test_near_threshold_features_agree_and_the_rest_is_quantisation(corpus):
    """Ortho camera, Emission materials, subdivided armature-deformed mesh, array/displace/shrinkwrap,
    a text object with a missing font: no difference beyond POV-Ray's 16-bit steps. Under strong
    lights (scale S ≈ 21) the mean abs is what the quantisation floor S/65535/4 predicts, and a
    second POV-Ray render 4 times brighter, merged (render_povray.merge_exposures), removes most of it."""
    res = _ok(corpus["near-threshold"])
    _shows_something(res)
    assert res["objects"] == 5
    # the missing font lies outside the file's folder: refused as an external file (issue 20) before
    # the missing-font check would see it; either way the text is drawn with Blender's own font
    assert any(("font file" in w and "missing" in w) or w.startswith("external file: font")
               for w in res["warnings"])
    for p in ("beauty", "specular"):
        assert res["passes"][p]["full"]["mean_abs"] <= 1e-5
    bright = _ok(corpus["near-threshold-bright"])
    b = bright["passes"]["beauty"]
    assert b["scale"] > 15
    assert b["full"]["mean_abs"] == pytest.approx(b["quantisation_floor"], rel=0.35)
    assert b["full"]["mean_abs"] > 5 * res["passes"]["beauty"]["full"]["mean_abs"]
    # the fix: a second render 4 times brighter, merged, removes most of it
    assert bright["bracketed"]["beauty"]["mean_abs"] < 0.5 * b["full"]["mean_abs"]
    assert 0.5 < bright["bracketed"]["beauty"]["fraction_from_bright"] < 1.0


def test_the_synthetic_corpus_in_one_batch(corpus, tmp_path):
    """`phong-approx run --blend` over every class at once, plus a broken download: each file is judged
    on its own (shading and coverage), and the broken one costs only itself."""
    from tests.run.cli import results, run

    files = [f for k, f in corpus["files"].items() if k != "near-threshold-bright"]  # needs --bracket
    broken = tmp_path / "broken.blend"
    broken.write_bytes(corpus["files"]["no-camera"].read_bytes()[:2048])
    out = tmp_path / "out"
    p = run(["--blend", *map(str, files), str(broken), "--methods", "exact", "--resolution", str(WIDTH),
             "--quiet", "--out", str(out)])
    assert p.returncode == 1 and (out / "results.json").is_file(), p.stdout[-3000:] + p.stderr[-3000:]
    r = results(out)
    scenes = {s["name"]: s for s in r["scenes"]}
    assert scenes["broken.blend"]["error"] and str(broken) in scenes["broken.blend"]["error"]
    rows = [x for x in r["baseline"]["rows"] if x["scene"] != "broken.blend"]
    assert len(rows) == 2 * len(files)
    bad = [x for x in rows if not x["ok"]]
    assert not bad, bad
    assert any("camera: automatic" in w for w in scenes["no-camera.blend"]["warnings"])
    # the exaggerated plane is clipped at clip_end in both renderers now: no coverage difference
    plane = [x for x in rows if x["scene"] == "huge-plane.blend"]
    assert plane and all(x["ok"] and x["coverage_mismatch"] == 0 for x in plane), plane


def test_no_auto_camera_makes_a_failed_scene(corpus, tmp_path):
    from tests.run.cli import results, run

    out = tmp_path / "out"
    p = run(["--blend", str(corpus["files"]["no-camera"]), "--methods", "exact", "--resolution", "32",
             "--quiet", "--out", str(out), "--no-auto-camera"])
    assert p.returncode == 1, p.stdout[-2000:] + p.stderr[-2000:]
    (scene,) = results(out)["scenes"]
    assert "no camera" in scene["error"] and "--no-auto-camera" in scene["error"]
    assert str(corpus["files"]["no-camera"]) in scene["error"]
