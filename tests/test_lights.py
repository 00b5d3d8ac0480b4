"""Spot and area lights (issue 18, item 1 and 2): the light-type spec (``core/lights``) and a file lit
by a spot light and two area lights only (tests/pipeline/make_area_spot_blend.py) through every stage:
the artist material (real_file_check.py: one method, Phong groups) and the pipeline's comparison
material (``phong-approx run``), against POV-Ray's spotlights."""

from __future__ import annotations

import json
import math
import re
import subprocess

import numpy as np
import pytest
from phong_approx.core import export_pov, lights

from tests.pipeline import suite

WIDTH = 64


# --- the spec, without Blender ----------------------------------------------------------------

def test_spot_cone_is_blenders_blend_and_povrays_spline():
    outer, inner, tight = lights.spot_cone(math.radians(60), 0.25)
    assert outer == pytest.approx(math.cos(math.radians(30)))
    assert inner == pytest.approx(outer + (1 - outer) * 0.25)
    assert tight == 0.0
    rec = lights.records("S", "SPOT", (1, 1, 1), 1000.0, np.eye(4), {"spot_size": math.radians(60), "spot_blend": 0.25})[0]
    assert rec["axis"] == pytest.approx([0, 0, -1]) and rec["color"] == pytest.approx([1, 1, 1])
    below = np.array([[math.tan(a), 0.0, -1.0] for a in (0.0, math.acos(inner) * 0.99, math.acos(outer) * 1.01)])
    a = lights.attenuation(rec, below)
    assert a[0] == 1.0 and a[1] == 1.0 and a[2] == 0.0
    mid = lights.attenuation(rec, [[math.tan((math.acos(inner) + math.acos(outer)) / 2), 0, -1]])[0]
    assert 0.3 < mid < 0.7  # the smoothstep between the two cones
    sdl = lights.sdl(rec, 2.0)
    deg = [float(v) for v in re.findall(r"(?:radius|falloff) ([0-9.e+-]+)", sdl)]
    assert math.cos(math.radians(deg[0])) == pytest.approx(inner, abs=1e-15)
    assert math.cos(math.radians(deg[1])) == pytest.approx(outer, abs=1e-15)
    assert "color rgb <0.5, 0.5, 0.5>" in sdl and "tightness 0 " in sdl


def test_area_light_is_a_grid_of_cosine_emitters_sharing_its_power():
    m = np.eye(4)
    m[:3, 0] *= 2.0  # the object's scale sizes the light, as in Blender
    m[:3, 3] = (1.0, 2.0, 3.0)
    for shape, count in (("SQUARE", 4), ("RECTANGLE", 4), ("DISK", 4), ("ELLIPSE", 4)):
        recs = lights.records("A", "AREA", (1, 0.5, 0.25), 2000.0, m,
                              {"shape": shape, "size": 1.0, "size_y": 0.5}, grid=2)
        assert len(recs) == count
        assert np.sum([r["color"] for r in recs], axis=0) == pytest.approx([2, 1, 0.5])
        assert {r["tightness"] for r in recs} == {1.0}
    rect = lights.records("A", "AREA", (1, 1, 1), 1000.0, m, {"shape": "RECTANGLE", "size": 1.0, "size_y": 0.5}, 2)
    xs = sorted({round(r["location"][0], 9) for r in rect})
    ys = sorted({round(r["location"][1], 9) for r in rect})
    assert xs == [0.5, 1.5] and ys == [1.875, 2.125]  # ±size/4 (×2 in x by the scale) around (1, 2)
    assert len(lights.area_cells("DISK", 1.0, 1.0, 4)) == 12  # the 4 corner cells lie outside the disk
    # cosine emission, one-sided: a(c) = max(c, 0)
    a = lights.attenuation(rect[0], np.array(rect[0]["location"]) + np.array([[0, 0, -1.0], [0.0, 1.0, -1.0],
                                                                             [0.0, 1.0, 0.0], [0, 0, 1.0]]))
    assert a == pytest.approx([1.0, math.sqrt(0.5), 0.0, 0.0], abs=1e-12)


def test_unknown_light_types_are_an_export_error_naming_them():
    data = {"lights": [{"name": "weird\nname", "type": "HEMI", "color": [1, 1, 1], "location": [0, 0, 0]}]}
    with pytest.raises(export_pov.ExportError, match="HEMI"):
        export_pov.lights_sdl(data, 1.0)


# --- a real file -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def lit(tmp_path_factory):
    d = tmp_path_factory.mktemp("area-spot")
    blend = d / "area-spot.blend"
    suite.run_script(suite.HERE / "make_area_spot_blend.py", blend)
    out = {"blend": blend, "dir": d}
    for name, flags in (("as-is", []), ("plain", ["--plain-lights"])):
        out[name] = suite.real_file_check(blend, d / name, WIDTH, *flags)
    return out


def test_spot_and_area_lights_are_compared_not_skipped(lit):
    res = lit["as-is"]
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    kinds = [(li["name"], li["type"]) for li in res["lights"]]
    assert sorted(kinds) == sorted([("Spot", "SPOT")] + [("Panel", "AREA")] * 4 + [("Disk", "AREA")] * 4)
    assert not [w for w in res["warnings"] + res["blender_warnings"] if "skipped" in w or "automatic key" in w]
    for p in ("beauty", "specular"):
        assert res["passes"][p]["ref_max"] > 0.05
        assert res["passes"][p]["full"]["mean_abs"] <= 1e-4, p
        assert res["passes"][p]["full"]["fail_fraction"] <= 0.002, p
        assert res["passes"][p]["coverage"]["coverage_mismatch"] == 0


def test_positive_control_point_lights_in_their_place_fail_the_baseline(lit):
    """POV-Ray given the same sub-lights without their cone and cosine: Blender's renders differ."""
    bad = lit["plain"]
    assert bad["rc"] == 0, bad.get("error") or bad["stderr"]
    assert bad["passes"]["beauty"]["full"]["mean_abs"] > 1e-2
    assert bad["passes"]["beauty"]["full"]["fail_fraction"] > 0.1


def test_pipeline_comparison_material_and_prediction_cover_the_sub_lights(lit):
    out = lit["dir"] / "run"
    p = subprocess.run([str(suite.REPO / ".venv" / "bin" / "phong-approx"), "run", "--blend", str(lit["blend"]),
                        "--methods", "exact", "schlick", "--resolution", str(WIDTH), "--out", str(out),
                        "--cache", str(lit["dir"] / "cache"), "--jobs", "1", "--no-report", "--quiet"],
                       capture_output=True, text=True, timeout=900, env=suite.child_env(), cwd=suite.REPO)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    assert res["baseline_ok"]
    compared = res["scenes"][0]["compared"]  # what was compared, per scene
    assert compared["lights"] == {"SPOT": 1, "AREA": 2} and compared["sub_lights"] == 9
    assert compared["area_grid"] == 2 and not compared["automatic_light"] and not compared["automatic_camera"]
    assert compared["objects"] == 4 and compared["materials"] == {"principled": 4}
    sch = [r for r in res["records"] if r["method"] == "schlick" and r["pass"] == "specular"][0]
    assert sch["blender_vs_exact_mean_abs"] > 1e-3  # Schlick's error under these lights
    assert sch["predicted_mean_abs"] == pytest.approx(sch["blender_vs_exact_mean_abs"], rel=0.05)
