"""Image textures on Base Color (issue 18, item 6): converted once to a linear 16-bit PNG that POV-Ray
(``uv_mapping image_map``) and the comparison material (Image Texture, Closest, Repeat) both read.

The helpers without Blender (``core.textures``, the side files of a user's .blend), then a file made
by tests/pipeline/make_texture_blend.py (a packed sRGB image, a Non-Color image beside the file on a
second UV map, a Mix-Multiply with a constant, a missing image, a procedural colour, a hostile image
name) through every stage: the artist material (real_file_check.py) and ``phong-approx run``.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import OpenImageIO as oiio
import pytest
from phong_approx.core import export_pov, external, palette, textures
from phong_pipeline.client import report, side_files
from phong_pipeline.compare import metrics
from phong_pipeline.stages import extract
from phong_pipeline.workers import povray

from tests.pipeline import suite

WIDTH = 150  # the file's 300 × 200 frame at half size: a texel is ~8 × 8 pixels
W, H = 7, 5  # make_texture_blend.checker()


# --- without Blender -----------------------------------------------------------------------------

def test_conversion_is_srgb_decoded_mixed_clamped_and_16_bit(tmp_path):
    px = np.array([[[0.0, 0.04045, 0.5], [1.0, 0.2, 0.8]]])  # one row, two texels
    lin = palette.srgb_to_linear(px)
    assert lin[0, 0] == pytest.approx([0.0, 0.04045 / 12.92, ((0.5 + 0.055) / 1.055) ** 2.4])
    assert np.array_equal(textures.convert(px, srgb=False), np.round(px * 65535).astype(np.uint16))
    mul = {"blend": "MULTIPLY", "factor": 0.75, "color": [0.9, 0.5, 0.3], "texture_is": "A"}
    want = lin * 0.25 + lin * np.array([0.9, 0.5, 0.3]) * 0.75
    assert np.abs(textures.convert(px, True, mul) / 65535.0 - want).max() <= 0.5 / 65535 + 1e-6
    byte = np.arange(256, dtype=np.float32).reshape(16, 16, 1).repeat(3, axis=2) / 255  # an 8-bit image: the table
    exact = np.round(palette.srgb_to_linear(np.arange(256) / 255.0) * 65535).reshape(16, 16)[::-1]
    assert np.abs(textures.convert(byte, True)[..., 0].astype(int) - exact).max() <= 1
    mix = {"blend": "MIX", "factor": 0.25, "color": [1.0, 0.0, 0.0], "texture_is": "B"}  # a(1−f) + b·f, b the texture
    assert textures.bake_mix(np.zeros((1, 1, 3)), mix)[0, 0] == pytest.approx([0.75, 0.0, 0.0])
    with pytest.raises(ValueError, match="SCREEN"):
        textures.bake_mix(px, {**mix, "blend": "SCREEN"})
    # the PNG: 16 bits, rows top first (Blender's pixels are bottom first), read back exactly
    rows = np.arange(2 * 3 * 3, dtype=np.uint16).reshape(2, 3, 3) * 3000
    (tmp_path / "t.png").write_bytes(textures.png16(rows))
    back = oiio.ImageBuf(str(tmp_path / "t.png"))
    assert back.spec().format == oiio.UINT16 and (back.spec().width, back.spec().height) == (3, 2)
    assert np.array_equal(np.round(back.get_pixels(oiio.FLOAT) * 65535).astype(np.uint16), rows)
    assert np.array_equal(textures.convert(np.ones((2, 1, 3)) * [[[0.0]], [[1.0]]], False)[:, 0, 0], [65535, 0])


def test_only_our_file_names_reach_the_sdl():
    assert textures.pigment_sdl({"file": "tex_004.png"}).count('"tex_004.png"') == 1
    for bad in ('x"; #system("touch pwned") //', "../tex_000.png", "tex_000.png\n#include", None, "tex_.png"):
        with pytest.raises(ValueError):
            textures.pigment_sdl({"file": bad})
    scene = {"camera": {"type": "PERSP", "lens": 50, "sensor_width": 36, "sensor_height": 24, "matrix": np.eye(4)},
             "lights": [], "materials": [{"name": "m", "pigment": [1, 1, 1], "ambient": 0.1, "diffuse": 0.6,
                                          "phong": 1, "phong_size": 8, "texture": {"file": "tex_000.png", "max": [1, 1, 1]}}],
             "mesh_vertices": np.zeros((0, 3)), "mesh_faces": np.zeros((0, 3), int), "meshes": [],
             "instance_mesh": np.zeros(0, int), "textures": []}
    with pytest.raises(export_pov.ExportError, match="not a file of the scene data"):
        export_pov.check_scene(scene)  # a texture the document does not carry


def test_side_files_are_the_images_named_inside_the_files_folder(tmp_path):
    user = tmp_path / "user"
    (user / "tex").mkdir(parents=True)
    (user / "tex" / "a.png").write_bytes(b"a")
    (user / "b.jpg").write_bytes(b"b")
    (user / "notes.txt").write_bytes(b"c")
    (tmp_path / "outside.png").write_bytes(b"secret")
    blend = user / "f.blend"
    blend.write_bytes(b"BLENDER-v500 ...//tex/a.png\x00...//b.jpg\x00//../outside.png\x00//notes.txt\x00"
                      b"//missing.png\x00//tex/../../outside.png\x00")
    assert side_files.side_files(blend) == {"tex/a.png": user / "tex" / "a.png", "b.jpg": user / "b.jpg"}
    assert side_files.read(blend) == {"tex/a.png": b"a", "b.jpg": b"b"}
    key = side_files.blend_id(blend, lambda p: str(p.read_bytes()))
    (user / "b.jpg").write_bytes(b"B")  # an edited image is another file to extract
    assert side_files.blend_id(blend, lambda p: str(p.read_bytes())) != key
    for bad in ("/etc/passwd", "../x.png", "a/../../x.png", "C:/x.png", "\\\\host\\x.png"):
        assert external.clean_relative(bad) is None, bad
    job = tmp_path / "job"
    job.mkdir()
    done = extract.write_side_files({"tex/a.png": b"1", "../up.png": b"2", "/abs.png": b"3", ".hidden/x.png": b"4",
                                     "tex/../../up2.png": b"5"}, job)
    assert done == ["tex/a.png"] and (job / "tex" / "a.png").read_bytes() == b"1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job", "outside.png", "user"]


def test_report_line_counts_compared_flattened_and_missing_textures():
    line = report.compared_text({"lights": {"SUN": 1}, "textures": ["a", "b"], "textures_flattened": ["c"],
                                 "textures_missing": ["d", "e", "f"]})
    assert "image textures: 2 compared, 1 flattened (replaced by the socket's value), 3 missing" in line
    line = report.compared_text({"lights": {}, "textures": ["a", "b"], "textures_baked": [{"material": "b"}]})
    assert "image textures: 2 compared (1 baked from a node network), 0 flattened" in line


# --- a real file ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tex(tmp_path_factory):
    d = tmp_path_factory.mktemp("textures")
    suite.run_script(suite.HERE / "make_texture_blend.py", d)
    blend = d / "user" / "textured.blend"
    out = {"dir": d, "blend": blend}
    for name, flags in (("as-is", []), ("flat", ["--flat-textures"]), ("small", ["--max-texels=20"])):
        out[name] = suite.real_file_check(blend, d / name, WIDTH, *flags)
        assert out[name]["rc"] == 0, out[name].get("error") or out[name]["stderr"]
    return out


def _images(d):
    ref = povray.load_image(d / "pov" / "beauty.png")
    test = metrics.read_image(d / "blender" / "beauty.exr")[:, :, :3]
    return ref, test


def test_textures_are_compared_missing_and_flattened_ones_said(tex):
    res = tex["as-is"]
    c = res["compared"]
    assert c["textures"] == ["Packed", "Beside", "Multiply", "Noise", "Hostile"]  # the Noise baked (test_procedural)
    assert c["textures_missing"] == ["Missing"] and c["textures_flattened"] == []
    said = res["warnings"]
    assert "image 'missing' not found ('/nonexistent/machine/textures/missing.png', outside the file's folder): " \
           "material 'Missing' uses its Base Color socket's value" in said
    assert [w.split(" in ")[0] for w in said if "Noise" in w] == [
        "material 'Noise': Base Color network baked by Cycles to a 512 × 512 image on UV map 'UVMap' of mesh 'Noise'"]
    assert not [w for w in said if "Packed" in w or "Beside" in w or "Multiply" in w]
    assert {m: res["materials"][m]["texture"]["file"] for m in c["textures"]} == {
        "Packed": "tex_000.png", "Beside": "tex_001.png", "Multiply": "tex_002.png", "Noise": "tex_003.png",
        "Hostile": "tex_004.png"}
    assert res["materials"]["Beside"]["texture"]["uv_map"] == "Mirrored"
    assert res["materials"]["Hostile"]["source"] == "diffuse"  # a mapped Diffuse BSDF's Color, textured too
    # the size limit: a message naming the image, its material flattened (the socket's value)
    small = tex["small"]
    assert small["compared"]["textures"] == [] and "Packed" in small["compared"]["textures_flattened"]
    assert any("image 'packed-checker' is 7 × 5 texels, over the texture limit of 20 texels" in w
               for w in small["warnings"])


def test_povray_and_blender_agree_pixel_for_pixel_on_the_textures(tex):
    res = tex["as-is"]
    for p in ("beauty", "specular"):
        r = res["passes"][p]
        assert r["ok"], (p, r)
        assert r["full"]["mean_abs"] <= 2e-5 and r["full"]["max_abs"] <= 1e-4 and r["full"]["fail_fraction"] == 0
        assert r["coverage"]["coverage_mismatch"] == 0
    ref, test = _images(tex["dir"] / "as-is")
    assert np.abs(ref - test).max() <= 1e-4  # every pixel: the same texel in both renderers


def _quad_pixels(k, w=WIDTH, h=100, margin=1.5):
    """(rows, cols, u, v) of the pixels well inside quad k (make_texture_blend: ortho 3.6 wide,
    camera at (0.0031, 0.0047), quads of side 1 at (-1.1 + 1.1 (k % 3), 0.6 - 1.2 (k // 3)), UVs 0..1)."""
    px = 3.6 / w
    j, i = np.mgrid[0:h, 0:w]
    x = 0.0031 + (i + 0.5 - w / 2) * px
    y = 0.0047 + (h / 2 - (j + 0.5)) * px
    u = x - (-1.1 + 1.1 * (k % 3) - 0.5)
    v = y - (0.6 - 1.2 * (k // 3) - 0.5)
    inside = (u > margin * px) & (u < 1 - margin * px) & (v > margin * px) & (v < 1 - margin * px)
    return j[inside], i[inside], u[inside], v[inside]


def _fit_residual(img, rows, cols, colours):
    """Largest residual of beauty = a·C + s per channel (a flat quad under a sun, orthographic: the
    shading is the same at every pixel, so the pixels are an affine function of the pigment)."""
    got = img[rows, cols]
    out = 0.0
    for ch in range(3):
        a = np.column_stack([colours[:, ch], np.ones(len(got))])
        coef, *_ = np.linalg.lstsq(a, got[:, ch], rcond=None)
        out = max(out, float(np.abs(a @ coef - got[:, ch]).max()))
    return out


def test_both_renderers_show_each_texel_where_blender_maps_it(tex):
    """Texel addressing: for every pixel, the texel under its UV (u right, v up, bottom row at v = 0;
    the Beside quad on its mirrored UV map) — not a flipped, shifted or wrapped one."""
    img = oiio.ImageBuf(str(tex["dir"] / "checker.png")).get_pixels(oiio.FLOAT)[::-1, :, :3]  # bottom row first
    byte = np.round(img * 255) / 255
    mul = textures.bake_mix(palette.srgb_to_linear(byte), {"blend": "MULTIPLY", "factor": 0.75,
                                                            "color": [0.9, 0.5, 0.3], "texture_is": "A"})
    srgb = palette.srgb_to_linear(byte)
    # quad: (texels, its UVs from the quad's 0..1): mirrored in u (Beside), repeated (Multiply: 0.3 to 1.7)
    cases = {0: (srgb, lambda u, v: (u, v)), 1: (byte, lambda u, v: (1 - u, v)),
             2: (mul, lambda u, v: ((1.4 * u + 0.3) % 1.0, (1.4 * v + 0.3) % 1.0)), 5: (srgb, lambda u, v: (u, v))}
    ref, test = _images(tex["dir"] / "as-is")
    for k, (texels, uv) in cases.items():
        rows, cols, u, v = _quad_pixels(k)
        uu, vv = uv(u, v)
        tx, ty = np.floor(uu * W).astype(int), np.floor(vv * H).astype(int)
        right = texels[ty, tx]
        for img_ in (ref, test):
            assert _fit_residual(img_, rows, cols, right) <= 1e-4, k
            # the same pixels against a v-flipped or one-texel-shifted texture: far off
            for wrong in (texels[H - 1 - ty, tx], texels[ty, (tx + 1) % W], texels[ty, W - 1 - tx]):
                assert _fit_residual(img_, rows, cols, wrong) > 1e-2, k
        assert len(np.unique(np.round(test[rows, cols], 4), axis=0)) == W * H  # every texel shows
    # the repeat: quad 2 shows texels on both sides of u = 1 (0.3·7 → texel 2 … 1.7·7 → texel 4 again)
    rows, cols, u, v = _quad_pixels(2)
    assert (1.4 * u + 0.3 > 1.05).any() and (1.4 * u + 0.3 < 0.95).any()


def test_positive_control_flattened_textures_fail_the_baseline(tex):
    """The old behaviour (the socket's value in POV-Ray) against what Blender renders with the texture."""
    flat_ref, _ = _images(tex["dir"] / "flat")
    _, test = _images(tex["dir"] / "as-is")
    bad = metrics.compare(flat_ref, test)
    assert bad["mean_abs"] > 1e-2 and bad["fail_fraction"] > 0.1
    flat = tex["flat"]["compared"]
    assert flat["textures"] == [] and set(flat["textures_flattened"]) >= {"Packed", "Beside", "Multiply"}


def test_a_hostile_image_name_never_reaches_the_sdl(tex):
    pov = (tex["dir"] / "as-is" / "pov" / "beauty.pov").read_text()
    assert "system" not in pov and "pwned" not in pov
    assert sorted(set(__import__("re").findall(r'png "([^"]*)"', pov))) == [f"tex_00{k}.png" for k in range(5)]
    assert not list(tex["dir"].rglob("pwned")) and not (suite.REPO / "pwned").exists()


def test_pipeline_sends_images_beside_the_users_file(tex):
    """``phong-approx run``: the working copy is in a scratch folder; //tex/beside.png still resolves
    against the user's folder (the client sends it), and both renderers agree."""
    out = tex["dir"] / "run"
    p = subprocess.run([str(suite.REPO / ".venv" / "bin" / "phong-approx"), "run", "--blend", str(tex["blend"]),
                        "--methods", "exact", "--resolution", str(WIDTH), "--out", str(out),
                        "--cache", str(tex["dir"] / "cache"), "--jobs", "1", "--no-report", "--quiet"],
                       capture_output=True, text=True, timeout=900, env=suite.child_env(), cwd=suite.REPO)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    c = res["scenes"][0]["compared"]
    assert c["textures"] == ["Packed", "Beside", "Multiply", "Noise", "Hostile"] and c["textures_missing"] == ["Missing"]
    recs = {r["pass"]: r for r in res["records"] if r["method"] == "exact"}
    assert recs["beauty"]["mean_abs"] <= 2e-5 and recs["beauty"]["max_abs"] <= 1e-4


def test_positive_control_without_the_side_files_the_image_is_missing(tex):
    """The extraction given the .blend alone (as before): //tex/beside.png names nothing in its copy."""
    blend = {"files": {"scene.blend": tex["blend"].read_bytes()}}
    meta = extract.scene_meta(extract.extract_task(blend, "textured.blend"))
    assert "Beside" in meta["compared"]["textures_missing"] and "Beside" not in meta["compared"]["textures"]
    with_side = {**blend, "side": side_files.read(tex["blend"])}
    assert "Beside" in extract.scene_meta(extract.extract_task(with_side, "textured.blend"))["compared"]["textures"]


def test_compare_with_povray_job_reads_the_same_converted_images(tex):
    """The extension's Compare with POV-Ray child (compare_job.py: extraction, export, the artist
    material) on the same file: POV-Ray's beauty and Blender's agree on the textured quads too."""
    out = tex["dir"] / "artist"
    out.mkdir()
    job = {"blend": str(tex["blend"]), "method": "exact", "width": WIDTH, "height": 100, "out_dir": str(out)}
    (out / "job.json").write_text(json.dumps(job))
    p = suite.run_python(suite.REPO / "addon" / "blender" / "compare_job.py", out / "job.json")
    child = json.loads((out / "child.json").read_text())
    assert child["ok"], (child["message"], p.stderr[-2000:])
    assert sorted(f.name for f in (out / "povray").glob("tex_*.png")) == [f"tex_00{k}.png" for k in range(5)]
    r = povray.render(str(out / "povray" / "beauty.ini"), pass_name="beauty")
    assert r["ok"], r["message"]
    ref = povray.load_image(out / "povray" / "beauty.png")
    test = metrics.read_image(out / "blender.exr")[:, :, :3]
    assert np.abs(ref - test).max() <= 1e-4
    flat_ref, _ = _images(tex["dir"] / "flat")  # the control: the flattened export differs from it
    assert metrics.compare(flat_ref, test)["mean_abs"] > 1e-2
