"""The add-on where artists look (bpy 5.0, 4.2 and 4.5 LTS, from the built zip): a Phong Approx panel in
Material Properties (method, preview, gain with its legend, assign) and Object → Phong Approx in the
3D Viewport (the entries F3's menu search finds), both running the operators they show.

tests/blender/scenario_menus.py draws them on a recorder checked against Blender's RNA and clicks
each button with the properties the draw function gave it; the assertions are here.
"""

from __future__ import annotations

import sys

import pytest
from addon_helpers import ROOT, scenario_once
from phong_approx.core import palette

sys.path.insert(0, str(ROOT / "scripts"))
import build_addon  # noqa: E402

VERSIONS = ["5.0", "4.2", "4.5"]
ASSIGN = "phong_approx.assign_material"


@pytest.fixture(scope="module")
def addon_zip(tmp_path_factory):
    return build_addon.build(tmp_path_factory.mktemp("dist"))


_runs: dict = {}


def facts(version, tmp_path_factory, addon_zip) -> dict:
    return scenario_once(_runs, version, "scenario_menus.py", "menus", tmp_path_factory, addon_zip)


@pytest.mark.parametrize("version", VERSIONS)
def test_object_menu_holds_the_phong_approx_submenu(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    assert f["blender"].startswith(version)
    assert f["object_menu_appended"] == ["bl_ext.user_default.phong_approx.blender.panels.menu_object"]
    assert f["object_menu"] == [["menu", "VIEW3D_MT_phong_approx"]]
    assert f["submenu"]["bl_label"] == "Phong Approx"
    assert f["submenu"]["items"] == [
        ["operator", ASSIGN, ""], ["menu_enum", ASSIGN, "method"],
        ["menu_enum", "phong_approx.set_method", "method"], ["menu_enum", "phong_approx.set_preview", "mode"],
        ["operator", "phong_approx.choose_methods", ""], ["operator", "phong_approx.compare_povray", ""]]


@pytest.mark.parametrize("version", VERSIONS)
def test_object_menu_entries_run(version, tmp_path_factory, addon_zip):
    r = facts(version, tmp_path_factory, addon_zip)["submenu_runs"]
    assert r["assign"] == r["assign_method"] == r["set_method"] == r["set_preview"] == ["FINISHED"]
    assert (r["method_after_assign"], r["method_after_set"], r["preview_after_set"]) == ("schlick", "refit-2", "exact")
    assert r["compare_props"] == {"method": ""} and r["compare_poll"] is True  # the scene has a camera
    assert r["choose"] == ["FINISHED"] and r["choose_rows"] == [r["material"]]  # tests/test_addon_advise.py checks it


@pytest.mark.parametrize("version", VERSIONS)
def test_material_properties_panel_assigns(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    assert f["panel_class"] == {"space": "PROPERTIES", "region": "WINDOW", "context": "material",
                                "label": "Phong Approx", "poll": True}
    offer = [["label", "Not a Phong Approx material"], ["operator", ASSIGN, ""], ["menu_enum", ASSIGN, "method"]]
    assert f["panel_before"] == offer and f["panel_plain"] == offer  # no material, or not ours
    assert f["assign_from_panel"] == ["FINISHED"]
    assert f["after_assign"] == {"is_phong": True, "method": "refit-3"}  # the preferences' default


@pytest.mark.parametrize("version", VERSIONS)
def test_material_properties_panel_shows_method_preview_gain_and_legend(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    props = [i[2] for i in f["panel_after"] if i[0] == "prop" and i[1] == "Material"]
    assert props == ["phong_approx_method", "phong_approx_phong_size", "phong_approx_preview",
                     "phong_approx_heatmap_gain"]
    assert ["ramp", "PA Heatmap Ramp"] in f["panel_after"]  # the colour bar: the material's own ramp
    assert ["label", palette.legend(10.0)] in f["panel_after"]
    assert f["props_set"] == {"method": "lyon", "preview": "heatmap", "gain": 100.0}
    assert ["label", "|error| × 100: black = 0, pale yellow ≥ 0.01"] in f["panel_heatmap"]  # follows the gain
    assert ["operator", ASSIGN, "Re-link Light"] in f["panel_after"]
    assert f["sidebar_same"]  # the Shader Editor's sidebar tab is kept, with the same body


@pytest.mark.parametrize("version", VERSIONS)
def test_disable_removes_menu_and_panel(version, tmp_path_factory, addon_zip):
    d = facts(version, tmp_path_factory, addon_zip)["disabled"]
    assert d == {"object_menu_appended": [], "panel": False, "submenu": False}


@pytest.mark.parametrize("version", VERSIONS)
def test_an_older_files_heatmap_ramp_becomes_the_palette(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    flat = [[p, *c] for p, c in f["ramp_loaded"]]
    want = [[p, *col] for p, col in palette.STOPS]
    assert len(f["ramp_saved"]) == 2  # the file as an older add-on left it
    assert len(flat) == len(want) and all(g == pytest.approx(w, abs=2e-6) for g, w in zip(flat, want, strict=True))
