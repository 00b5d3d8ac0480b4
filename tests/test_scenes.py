"""The built-in scene suite: listing, content per issue 4, and the .blend cache."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from phong_approx.blender import scene_data
from phong_approx.core import scene_desc
from phong_pipeline.workers import scenes

from tests.pipeline import suite

PHONG_APPROX = Path(sys.executable).parent / "phong-approx"


def test_scenes_command_lists_every_scene_one_line_each():
    p = subprocess.run([str(PHONG_APPROX), "scenes"], capture_output=True, text=True, check=True)
    lines = p.stdout.strip().splitlines()
    assert len(lines) == len(scenes.SCENES) >= 6
    for line, (name, sc) in zip(lines, scenes.SCENES.items(), strict=False):
        assert line.split()[0] == name
        assert sc.description in line
    p = subprocess.run([str(PHONG_APPROX), "scenes", "--json"], capture_output=True, text=True, check=True)
    listed = json.loads(p.stdout)
    assert [d["name"] for d in listed] == list(scenes.SCENES)
    assert all(d["description"] for d in listed)


def test_scene_key_is_stable_and_unknown_scene_is_named():
    keys = {n: scenes.scene_key(n) for n in scenes.SCENES}
    assert keys == {n: scenes.scene_key(n) for n in scenes.SCENES}
    assert len(set(keys.values())) == len(keys)
    with pytest.raises(KeyError, match="nope.*known: spheres"):
        scenes.scene_key("nope")


def _facts(name):
    out, res = suite.baseline_results()
    return res["scenes"][name], scene_data.load(out / name / "data")


def test_every_builtin_material_is_a_phong_approx_material():
    for name in scenes.SCENES:
        sc, _data = _facts(name)
        assert sc["materials"], name
        assert {m["source"] for m in sc["materials"]} == {"phong_approx"}, name
        assert sc["warnings"] == [], name


def test_sphere_row_sweeps_n_from_1_to_1000():
    sc, data = _facts("spheres")
    ns = sorted(m["phong_size"] for m in sc["materials"])
    assert ns[0] == 1 and ns[-1] == 1000 and len(ns) >= 5
    assert len(scene_desc.objects(data)) == len(ns)
    # a row: the sphere centres lie on a line, in order of n
    centres = np.array([o["vertices"].mean(axis=0) for o in scene_desc.objects(data)])
    assert np.ptp(centres[:, 1]) < 1e-6 and np.ptp(centres[:, 2]) < 1e-6
    assert np.all(np.diff(centres[:, 0]) > 0)


def test_closeup_has_a_tight_highlight_and_the_others_what_the_issue_names():
    sc, _ = _facts("closeup")
    assert max(m["phong_size"] for m in sc["materials"]) >= 500
    sc, _ = _facts("two-lights")
    kinds = sorted(li["type"] for li in sc["lights"])
    assert kinds == ["POINT", "SUN"]
    c0, c1 = (np.array(li["color"]) for li in sc["lights"])
    assert np.ptp(c0) > 0.2 and np.ptp(c1) > 0.2 and np.argmax(c0) != np.argmax(c1)  # coloured, different
    sc, _ = _facts("multi-object")
    assert len(sc["objects"]) >= 4
    sc, _ = _facts("suzanne")
    assert sc["objects"][0]["triangles"] > 10000  # subdivided at render level 2 (base mesh: 968)
    sc, _ = _facts("torus")
    assert sc["objects"][0]["name"] == "Torus"


def test_grazing_plane_light_skims_the_plane():
    _sc, data = _facts("grazing-plane")
    (obj,) = scene_desc.objects(data)
    light = data["lights"][0]
    centre = obj["vertices"].mean(axis=0)
    n = obj["normals"][0]
    to_light = np.asarray(light["location"]) - centre
    cos_nl = abs(float(n @ to_light / np.linalg.norm(to_light)))
    assert cos_nl < 0.15
    assert math.degrees(math.asin(cos_nl)) < 9  # the light is within 9° of the plane


def test_blend_cache_rebuilds_only_when_the_builder_changes(tmp_path):
    p = suite.run_script(suite.HERE / "cache_check.py", tmp_path)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["same_path"] and r["unchanged_mtime"]
    assert r["new_key"] != r["old_key"] and r["new_path"] != r["old_path"]
    assert r["old_removed"] and r["new_exists"]
    assert r["other_scene_untouched"]
    assert r["has_camera"] and r["phong_materials"] == r["mesh_objects"] > 0


def test_backlit_scene_has_rims_where_povray_drops_the_light():
    """Points seen by the camera with R·L > 0 but N·L < 0 exist (where an ungated highlight would show)."""
    out, res = suite.baseline_results()
    data = scene_data.load(out / "backlit" / "data")
    cam = np.asarray(data["camera"]["matrix"])[:3, 3]
    light = np.asarray(data["lights"][0]["location"])
    count = 0
    for o in scene_desc.objects(data):
        p = o["vertices"][o["faces"]].mean(axis=1)
        n = o["normals"][o["normal_indices"]].mean(axis=1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        d = p - cam
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        front = np.einsum("tc,tc->t", n, d) < 0
        r = d - 2 * np.einsum("tc,tc->t", d, n)[:, None] * n
        lv = light - p
        lv /= np.linalg.norm(lv, axis=1, keepdims=True)
        count += int(np.sum(front & (np.einsum("tc,tc->t", r, lv) > 0.2) & (np.einsum("tc,tc->t", n, lv) < 0)))
    assert count > 50
