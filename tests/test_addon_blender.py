"""The built extension, installed and exercised in real Blender (bpy 5.0 and 4.2 LTS).

Each scenario script runs once per Blender version in a subprocess (tests/blender/*.py), writes
renders and observations; the assertions are here, against numpy and the models core.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from addon_helpers import ROOT, read_exr, rgb, run_scenario, value
from phong_approx.blender import mapping
from phong_approx.core import contract, models, palette

sys.path.insert(0, str(ROOT / "scripts"))
import build_addon  # noqa: E402

TIERS = {"blender"}  # every test here (tests/tiers.py)

VERSIONS = ["5.0", "4.2", "4.5"]
EXPECTED_TYPES = {
    "NODE_MT_phong_approx_add", "NODE_MT_phong_approx_add_phong", "NODE_MT_phong_approx_add_specular",
    "NODE_MT_phong_approx_add_specular_vector", "NODE_PT_phong_approx", "PHONG_APPROX_OT_add_group",
    "PHONG_APPROX_OT_assign_material", "PHONG_APPROX_OT_set_method", "PHONG_APPROX_OT_set_preview",
    "PHONG_APPROX_OT_compare_povray", "PHONG_APPROX_OT_export_povray", "VIEW3D_PT_phong_approx_compare",
    "NODE_PT_phong_approx_compare", "MATERIAL_PT_phong_approx", "VIEW3D_MT_phong_approx",
    "IMAGE_PT_phong_approx_error", "PHONG_APPROX_OT_choose_methods", "MATERIAL_PT_phong_approx_advice",
    "NODE_PT_phong_approx_advice",
}  # property groups (advise's settings) are not listed in bpy.types: their Scene pointer is checked
N_MIN = contract.N_MIN  # nodes.N_MIN (nodes.py imports bpy, so it is not imported here)


@pytest.fixture(scope="session")
def addon_zip(tmp_path_factory):
    return build_addon.build(tmp_path_factory.mktemp("dist"), validate=True)


_runs: dict = {}


def scenario(version, name, tmp_path_factory, addon_zip, *extra):
    """Run a scenario once per (version, name) and return its output dir."""
    key = (version, name)
    if key not in _runs:
        out = tmp_path_factory.mktemp(f"{name}-{version}")
        res = tmp_path_factory.mktemp(f"res-{name}-{version}")
        args = ["--zip", str(addon_zip), "--out", str(out), *extra]
        if name == "reopen":
            lc = scenario(version, "lifecycle", tmp_path_factory, addon_zip)
            args += ["--blend", str(lc / "scene.blend")]
            script = "scenario_reopen.py"
        elif name == "shading":
            args.append("--eevee")
            script = "scenario_shading.py"
        elif name == "grid":
            script = "render_specular_grid.py"
        else:
            script = f"scenario_{name}.py"
        run_scenario(version, script, args, res)
        _runs[key] = out
    return _runs[key]


def facts(out, name="facts.json"):
    return json.loads((out / name).read_text())


# --- package ----------------------------------------------------------------------------------

def test_zip_layout_and_manifest(addon_zip):
    assert addon_zip.name == "phong_approx-0.1.0.zip"
    with zipfile.ZipFile(addon_zip) as z:
        names = set(z.namelist())
        manifest = z.read("blender_manifest.toml").decode()
    # __init__.py beside the manifest; the models core travels with the extension
    for required in ("blender_manifest.toml", "LICENSE", "__init__.py", "core/models.py", "blender/nodes.py",
                     "blender/materials.py", "blender/operators.py", "blender/ui.py", "blender/prefs.py"):
        assert required in names
    assert not any("__pycache__" in n for n in names)
    import tomllib

    meta = tomllib.loads(manifest)
    assert meta["id"] == "phong_approx"
    assert meta["blender_version_min"] == "4.2.0"
    assert meta["license"] == ["SPDX:GPL-3.0-or-later"]
    assert len(meta["tagline"]) <= 64 and meta["tagline"][-1].isalnum()


def test_bad_tag_is_rejected_by_blenders_validator(tmp_path):
    """The build validates tags against Blender's own list: a made-up tag fails the build."""
    bad = tmp_path / "blender_manifest.toml"
    text = (ROOT / "blender_manifest.toml").read_text().replace('"Material"', '"Shiny Things"')
    assert "Shiny Things" in text
    bad.write_text(text)
    with pytest.raises(SystemExit) as e:
        build_addon.build(tmp_path / "dist", manifest=bad, validate=True)
    assert e.value.code == 1


def test_missing_manifest_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        build_addon.build(tmp_path / "dist", manifest=tmp_path / "nope.toml")
    assert e.value.code == 2
    assert "nope.toml" in capsys.readouterr().err


# --- per-method proof --------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_every_method_render_matches_numpy(version, tmp_path_factory, addon_zip):
    out = scenario(version, "grid", tmp_path_factory, addon_zip)
    g = facts(out, "grid.json")
    assert g["methods"] == list(models.METHODS)  # every method, nothing hard-coded
    size = g["size"]
    f32 = np.float32
    s = f32(np.arange(size, dtype=f32) / f32(size - 1))
    grid_cos = f32(1.0) - (s * s) * f32(g["cos_span"])
    r = np.arange(size, dtype=f32) / f32(size - 1)
    grid_n = np.exp2(np.float64(r * f32(g["n_log2_span"]) + f32(g["n_log2_min"])))
    worst = {}
    for mid in g["methods"]:
        ch = read_exr(out / f"{mid}.exr")
        cos, n = value(ch, "cos"), value(ch, "n")
        # each pixel carries the pair it was meant to: column → cos, row (bottom up) → n
        assert np.abs(cos - grid_cos[None, :]).max() <= 1e-7
        assert np.abs(n / grid_n[::-1, None] - 1).max() <= 1e-6
        assert cos.min() < 0 and cos.max() == 1.0 and n.min() < 1 and n.max() > 1000
        ref = models.evaluate(mid, cos.astype(np.float64), n.astype(np.float64))
        spec = value(ch, "spec")
        worst[mid] = float(np.abs(spec - ref).max())
        xref = models.x_of(cos.astype(np.float64), n.astype(np.float64))
        assert np.abs(value(ch, "x") - xref).max() <= 1e-6 * np.abs(xref).max()
        assert np.abs(rgb(ch, "Combined")[..., 0] - spec).max() == 0  # Emission = the value
        # and the command users run gives the same numbers (one row of the grid: one n, every cos)
        row = size // 2
        cli = subprocess.run([str(ROOT / ".venv" / "bin" / "phong-approx"), "eval", "--method", mid,
                              "--n", repr(float(n[row, 0])), "--cos", *map(repr, map(float, cos[row]))],
                             capture_output=True, text=True, check=True)
        values = np.array(json.loads(cli.stdout)["values"])
        assert np.abs(spec[row] - values).max() <= 1e-5, mid
    print(f"\nBlender {version}: max |render − numpy| per method:",
          ", ".join(f"{k} {v:.2e}" for k, v in worst.items()))
    assert max(worst.values()) <= 1e-5, worst


@pytest.mark.parametrize("version", VERSIONS)
def test_merged_program_render_matches_each_group(version, tmp_path_factory, addon_zip):
    """ONE specular set group of every method (the merged program the pipeline's comparison render
    runs) gives, for each method, its own specular group's render bit for bit, and its X the groups' x."""
    out = scenario(version, "grid", tmp_path_factory, addon_zip)
    methods = facts(out, "grid.json")["methods"]
    assert methods == list(models.METHODS)
    ch = read_exr(out / "merged.exr")
    for mid in methods:
        own = read_exr(out / f"{mid}.exr")
        got, want = value(ch, f"set_{mid}"), value(own, "spec")
        assert np.count_nonzero((want > 0) & (want < 1)) > want.size // 10, mid  # a grid of real values
        assert np.array_equal(got, want), (mid, float(np.abs(got - want).max()))
        assert np.array_equal(value(ch, "set_x"), value(own, "x")), mid
    # positive control: the comparison tells methods apart (another method's group is not equal)
    for a, b in zip(methods, methods[1:], strict=False):
        assert not np.array_equal(value(ch, f"set_{a}"), value(read_exr(out / f"{b}.exr"), "spec")), (a, b)


# --- full group against the POV-Ray formula ------------------------------------------------------

def _euler_z_axis(rx, ry, rz):
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return (rot_z @ rot_y @ rot_x)[:, 2]  # Blender's XYZ Euler: R = Rz·Ry·Rx


def povray_reference(method, P, N, f):
    """POV-Ray's finish, eq. (1) with the method's S, from the rendered positions and normals."""
    p = f["params"]
    V = np.array([0.0, 0.0, 1.0])  # orthographic camera looking down −Z: the eye direction
    N = N / np.maximum(np.linalg.norm(N, axis=-1, keepdims=True), 1e-30)
    vn = N @ V
    N = np.where((vn < 0)[..., None], -N, N)  # POV-Ray turns the normal towards the viewer
    R = 2 * np.abs(vn)[..., None] * N - V
    pig = np.array(p["pigment"])
    col = p["ambient"] * pig * np.ones_like(P)
    spec = np.zeros_like(P)
    x0 = None
    lights = [
        (np.array(f["point"]["location"]) - P, np.array(f["point"]["color"]) * f["point"]["energy"] / 1000),
        (np.broadcast_to(_euler_z_axis(*f["sun"]["rotation_euler"]), P.shape), np.array(f["sun"]["color"]) * f["sun"]["energy"]),
    ]
    for L, inten in lights:
        L = L / np.linalg.norm(L, axis=-1, keepdims=True)
        t = np.sum(R * L, axis=-1)
        nl = np.maximum(np.sum(N * L, axis=-1), 0)
        nl_raw = np.sum(N * L, axis=-1)
        lit = (nl_raw >= 1e-10).astype(float)  # POV-Ray skips lights behind the surface
        S = models.evaluate(method, np.minimum(t, 1), max(p["phong_size"], N_MIN)) * lit
        col += inten * (p["diffuse"] * pig * nl[..., None] + p["phong"] * S[..., None])
        spec += inten * p["phong"] * S[..., None]
        if x0 is None:
            x0 = models.x_of(np.minimum(t, 1), p["phong_size"])
    return col, spec, x0


@pytest.mark.parametrize("version", VERSIONS)
def test_phong_group_matches_povray_formula(version, tmp_path_factory, addon_zip):
    out = scenario(version, "shading", tmp_path_factory, addon_zip)
    f = facts(out, "shade.json")
    assert f["light_names"] == ["Point", "Sun"]  # the empty was skipped …
    assert len(f["warnings"]) == 1 and "'Empty'" in f["warnings"][0]  # … with a warning naming it
    assert f["shaded"] == list(models.METHODS)  # the full group of every method, not a sample
    for mid in f["shaded"]:
        ch = read_exr(out / f"shade_{mid}.exr")
        P, N = rgb(ch, "P").astype(np.float64), rgb(ch, "N").astype(np.float64)
        hit = np.linalg.norm(N, axis=-1) > 0.5
        assert hit.sum() > 500
        col, spec, x0 = povray_reference(mid, P, N, f)
        got = rgb(ch, "Combined")
        assert np.abs(got - col)[hit].max() <= 1e-5
        assert np.abs(rgb(ch, "specular") - spec)[hit].max() <= 1e-5
        assert np.abs(value(ch, "x") - x0)[hit].max() <= 1e-5 * np.abs(x0[hit]).max()
        assert spec[hit].max() > 0.3  # a highlight, not just an ambient image
        assert np.all(got[~hit] == 0)  # black world, no light leaking
        # the plane faces away from the camera; POV-Ray lights it as if it faced us
        back = hit & (P[..., 0] > 0.6)
        assert back.sum() > 50
        assert (got[back] > 0.1 * np.array(f["params"]["pigment"]) + 0.05).all()


@pytest.mark.parametrize("version", VERSIONS)
def test_degenerate_inputs_stay_finite(version, tmp_path_factory, addon_zip):
    out = scenario(version, "shading", tmp_path_factory, addon_zip)
    f = facts(out, "shade.json")
    assert f["methods"] == list(models.METHODS)
    for mid in f["methods"]:
        ch = read_exr(out / f"edge_{mid}.exr")
        for name, arr in ch.items():
            assert np.isfinite(arr).all(), (mid, name)
        hit = np.linalg.norm(rgb(read_exr(out / f"shade_{f['shaded'][0]}.exr"), "N"), axis=-1) > 0.5
        # the sun from behind: no diffuse, no highlight, only ambient·pigment (0.1 · 0.8 by default)
        s2 = rgb(ch, "s2")[hit]
        assert np.abs(s2).max() <= 1e-6, mid


@pytest.mark.parametrize("version", VERSIONS)
def test_eevee_renders_the_same_shading(version, tmp_path_factory, addon_zip):
    """EEVEE shows the same material as Cycles (its own sampling: a looser tolerance)."""
    out = scenario(version, "shading", tmp_path_factory, addon_zip)
    ch_c, ch_e = read_exr(out / "shade_exact.exr"), read_exr(out / "shade_eevee.exr")
    hit = np.linalg.norm(rgb(ch_c, "N"), axis=-1) > 0.5
    inner = hit & np.roll(hit, 1, 0) & np.roll(hit, -1, 0) & np.roll(hit, 1, 1) & np.roll(hit, -1, 1)
    diff = np.abs(rgb(ch_e, "Combined") - rgb(ch_c, "Combined"))[inner]
    print(f"\nEEVEE vs Cycles: max {diff.max():.2e}, mean {diff.mean():.2e}")
    assert np.median(diff) <= 1e-3 and diff.max() <= 0.05


# --- life cycle ------------------------------------------------------------------------------------

def _ours_left(reg):
    return {k: v for k, v in reg.items() if v}


@pytest.mark.parametrize("version", VERSIONS)
def test_enable_disable_leaves_nothing(version, tmp_path_factory, addon_zip):
    f = facts(scenario(version, "lifecycle", tmp_path_factory, addon_zip))
    assert f["blender"].startswith(version)
    assert f["package"] == "bl_ext.user_default.phong_approx"
    assert _ours_left(f["before_install"]) == {}
    en = f["enabled"]
    assert set(en["types"]) == EXPECTED_TYPES
    assert set(en["material_props"]) == {"phong_approx_method", "phong_approx_preview",
                                         "phong_approx_heatmap_gain", "phong_approx_phong_size"}
    assert en["scene_props"] == ["phong_approx_advice"]
    # the Shader Editor's Add menu, File → Export, Render → Compare with POV-Ray, Object → Phong Approx
    assert len(en["menu_draw"]) == 4 and len(en["handlers"]) == 1
    assert en["addons"] == ["bl_ext.user_default.phong_approx"]
    assert _ours_left(f["disabled"]) == {}
    assert f["reenabled"] == en
    assert f["assign_reenabled"] == ["FINISHED"]
    assert _ours_left(f["disabled_again"]) == {}


@pytest.mark.parametrize("version", VERSIONS)
def test_assign_material(version, tmp_path_factory, addon_zip):
    out = scenario(version, "lifecycle", tmp_path_factory, addon_zip)
    f = facts(out)
    # no light: an error naming the problem, and nothing changed
    assert len(f["assign_no_light"]) == 1 and "no point, sun, spot or area light" in f["assign_no_light"][0].lower()
    assert f["after_no_light"] == {"material": "Paint", "materials": ["Paint"], "groups": []}
    assert f["assign"] == ["FINISHED"]
    m = f["material"]
    assert m["is_phong"] and m["name"] == "Phong Approx Paint" and m["lights"] == ["Lamp"]
    # the selected camera and curve were skipped, and a warning names them
    assert m["curve_materials"] == [] and m["curve_data_materials"] == 0
    warn = [r for r in f["assign_reports"] if r.startswith("Warning:")]
    assert len(warn) == 1 and "skipped non-mesh: " in warn[0], f["assign_reports"]
    assert sorted(warn[0].split("skipped non-mesh: ")[1].split(", ")) == ["Path", "cam"]
    assert m["params"]["method"] == "schlick"
    assert np.allclose(m["params"]["pigment"], (0.7, 0.3, 0.2), atol=1e-6)
    assert m["params"]["phong_size"] == pytest.approx(mapping.roughness_to_phong_size(0.3), rel=1e-6)
    assert (m["params"]["ambient"], m["params"]["diffuse"], m["params"]["phong"]) == pytest.approx((0.1, 0.6, 1.0))
    assert m["preview"] == "approximation"
    names = [g for g, _v in f["groups_after_assign"]]
    assert names == sorted(["Phong Approx Specular: exact", "Phong Approx Specular: schlick",
                            "Phong Approx: exact", "Phong Approx: schlick"])
    # assigning again reuses the material and the groups: no duplicates
    assert f["assign_again"] == ["FINISHED"] and f["material_after_again"] == "Phong Approx Paint"
    assert f["groups_after_assign_again"] == f["groups_before_assign_again"]
    assert set(map(tuple, f["groups_after_assign"])) <= set(map(tuple, f["groups_after_assign_again"]))
    assert not any(".0" in g for g, _v in f["groups_reenabled"])
    # the preferences' default method and heatmap gain; no material → a default Principled BSDF
    assert f["assign_default"] == ["FINISHED"]
    assert f["prefs_applied"] == {"method": "lyon", "gain": 25.0,
                                  "principled_default_size": pytest.approx(mapping.roughness_to_phong_size(0.5))}
    assert f["set_method_all"] == ["FINISHED"] and f["after_set_method_all"] == ["paper-log", "paper-log"]
    assert f["set_method_selected"] == ["FINISHED"]
    assert f["after_set_method_selected"] == {"cube": "romanyuk", "sphere": "paper-log"}


@pytest.mark.parametrize("version", VERSIONS)
def test_moving_the_light_moves_the_highlight(version, tmp_path_factory, addon_zip):
    out = scenario(version, "lifecycle", tmp_path_factory, addon_zip)
    a = rgb(read_exr(out / "approx.exr"), "specular")[..., 0]
    b = rgb(read_exr(out / "moved.exr"), "specular")[..., 0]
    assert a.max() > 0.5 and b.max() > 0.5
    ya, xa = np.unravel_index(a.argmax(), a.shape)
    yb, xb = np.unravel_index(b.argmax(), b.shape)
    # the light went from x = +2 to x = −2: the highlight moves left by many pixels, same row
    assert xb < xa - 5 and abs(int(ya) - int(yb)) <= 1


@pytest.mark.parametrize("version", VERSIONS)
def test_set_method_and_previews(version, tmp_path_factory, addon_zip):
    out = scenario(version, "lifecycle", tmp_path_factory, addon_zip)
    f = facts(out)
    assert f["set_method"] == ["FINISHED"]
    assert f["after_set_method"] == {"method": "exact", "prop": "exact", "links_same": True,
                                     "light_tree": "Phong Approx: exact"}
    approx = rgb(read_exr(out / "approx.exr"), "Combined")
    exact = rgb(read_exr(out / "method_exact.exr"), "Combined")
    assert np.abs(approx - exact).max() > 1e-3  # schlick ≠ exact: the switch changed pixels
    # the exact preview shows what the exact method renders, bit for bit
    assert np.array_equal(rgb(read_exr(out / "preview_exact.exr"), "Combined"), exact)
    # back to the approximation: bit-exact, the previews cost nothing in the default mode
    assert np.array_equal(rgb(read_exr(out / "approx_again.exr"), "Combined"), approx)
    # heatmap = false colour of max_c |approximation − exact| · gain
    assert f["preview_prop"] == "heatmap"
    heat = rgb(read_exr(out / "heatmap.exr"), "Combined")
    err = np.abs(approx - exact).max(axis=-1) * f["gain"]
    want = palette.ramp(err)  # the one palette (the report's heatmaps: test_palette.py)
    assert np.abs(heat - want).max() <= 0.02
    assert (err > 0.5).any() and (heat.max(axis=-1) > 0.5).any()
    assert np.all(heat[err == 0] == 0)


@pytest.mark.parametrize("version", VERSIONS)
def test_version_bump_rebuilds_in_place(version, tmp_path_factory, addon_zip):
    out = scenario(version, "lifecycle", tmp_path_factory, addon_zip)
    f = facts(out)
    r = f["rebuild"]
    assert r["same_pointer"] and r["name"] == "Phong Approx: schlick"
    assert r["version"] == r["group_version"] and r["nodes_after"] == r["nodes_before"]
    assert r["groups"] == f["groups_after_assign_again"]  # rebuilt, not duplicated
    approx = rgb(read_exr(out / "approx.exr"), "Combined")
    assert np.array_equal(rgb(read_exr(out / "rebuilt.exr"), "Combined"), approx)
    # an outdated group saved in a file is rebuilt when the file is opened
    assert f["load_upgrade"]["version"] == r["group_version"] and f["load_upgrade"]["nodes"] > 2
    assert np.array_equal(rgb(read_exr(out / "upgraded.exr"), "Combined"), approx)
    # with the add-on disabled the same file renders the same pixels
    assert np.array_equal(rgb(read_exr(out / "disabled.exr"), "Combined"), approx)


@pytest.mark.parametrize("version", VERSIONS)
def test_saved_file_renders_without_the_addon(version, tmp_path_factory, addon_zip):
    out = scenario(version, "reopen", tmp_path_factory, addon_zip)
    lc = scenario(version, "lifecycle", tmp_path_factory, addon_zip)
    f = facts(out, "reopen.json")
    assert f["installed_before"] and not f["installed_after"]
    assert f["addons"] == [] and f["types"] == []
    assert "Phong Approx: schlick" in f["groups"]
    for a, b in (("reopen.exr", "upgraded.exr"), ("reopen_moved.exr", "moved.exr")):
        ca, cb = read_exr(out / a), read_exr(lc / b)
        assert np.array_equal(rgb(ca, "Combined"), rgb(cb, "Combined")), a
        assert np.array_equal(rgb(ca, "specular"), rgb(cb, "specular")), a
