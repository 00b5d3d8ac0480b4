"""Where the difference is: every comparison split by object and by material, with known causes.

Unit tests of :mod:`phong_approx.core.breakdown` and :mod:`phong_approx.core.object_facts` against
loops written here; then one real run (Blender, POV-Ray) of three synthetic files:

* two spheres (a rough one, a glossy one) under one light before a backdrop with a material per
  half: each object's mean abs, max abs and share recomputed here with numpy from the published
  EXRs and Cycles' id pass, the backdrop's two materials from the frame's halves;
* geometry-nodes cones without any material (Cycles' own default surface, no id there): the
  object named first, its cause named, on the console too; the same cones with a material
  (positive control) pass with no such cause;
* `phong-approx explain` on the finished run, and its usage errors.
"""

from __future__ import annotations

import csv
import json
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
from phong_approx.core import breakdown, object_facts, scene_desc

from tests.pipeline import suite
from tests.run.cli import EXE, REPO, results, run

HERE = suite.HERE
RES = (96, 64)


# --- the split, against loops ------------------------------------------------------------------

def _loop_split(diff, ids, mask):
    """{id: (pixels, mean_abs, max_abs, share)} by plain loops over the pixels."""
    h, w, c = diff.shape
    acc: dict = {}
    whole = 0.0
    for y in range(h):
        for x in range(w):
            if not mask[y, x]:
                continue
            k = int(ids[y, x])
            n, s, mx = acc.get(k, (0, 0.0, 0.0))
            px = [float(v) for v in diff[y, x]]
            acc[k] = (n + 1, s + sum(px), max(mx, *px))
            whole += sum(px)
    return {k: (n, s / (c * n), mx, s / whole) for k, (n, s, mx) in acc.items()}


def test_shading_split_is_the_loops_and_shares_add_up_to_one():
    rng = np.random.default_rng(7)
    diff = rng.random((23, 31, 3)) ** 3
    ids = rng.integers(0, 6, (23, 31))
    mask = rng.random((23, 31)) > 0.2
    table = {"objects": {str(i): {"name": f"obj{i}", "materials": [f"mat{i}"], "facts": []} for i in range(1, 6)},
             "materials": {}}
    by_o, by_m = breakdown.shading_split(diff, ids, mask, table)
    want = _loop_split(diff, ids, mask)
    assert {r["object_id"] for r in by_o} == set(want)
    for r in by_o:
        n, mean, mx, share = want[r["object_id"]]
        assert r["pixels"] == n and r["mean_abs"] == pytest.approx(mean, rel=1e-12)
        assert r["max_abs"] == pytest.approx(mx, rel=1e-12) and r["share"] == pytest.approx(share, rel=1e-12)
        assert r["object"] == ("(background)" if r["object_id"] == 0 else f"obj{r['object_id']}")
    assert sum(r["share"] for r in by_o) == pytest.approx(1.0, abs=1e-12)
    assert [r["share"] for r in by_o] == sorted((r["share"] for r in by_o), reverse=True)
    assert sum(r["share"] for r in by_m) == pytest.approx(1.0, abs=1e-12)
    # bounded: the top 2 and one (other) row holding the rest, shares still adding up
    top = breakdown.shading_split(diff, ids, mask, table, top=2)[0]
    assert len(top) == 3 and top[-1]["object"] == breakdown.OTHER and top[-1]["count"] == len(want) - 2
    assert top[-1]["pixels"] == sum(want[r["object_id"]][0] for r in by_o[2:])
    assert sum(r["share"] for r in top) == pytest.approx(1.0, abs=1e-12)


def test_per_face_materials_are_counted_per_face():
    """One object, two materials on its two halves: the material split follows the material ids;
    without them (positive control) the object's material cannot be told."""
    diff = np.zeros((4, 6, 3))
    diff[:, :3] = 0.3
    diff[:, 3:] = 0.1
    ids = np.ones((4, 6), np.int64)
    mats = np.where(np.arange(6)[None, :] < 3, 11, 22).repeat(4, axis=0)
    table = {"objects": {"1": {"name": "Board", "materials": ["A", "B"], "facts": []}},
             "materials": {"11": "A", "22": "B"}}
    by_o, by_m = breakdown.shading_split(diff, ids, np.ones((4, 6), bool), table, mats)
    assert [(r["material"], r["pixels"], r["share"]) for r in by_m] == [("A", 12, pytest.approx(0.75)),
                                                                       ("B", 12, pytest.approx(0.25))]
    assert by_o[0]["material"] == "A" and by_o[0]["materials"] == ["A", "B"]
    blind = breakdown.shading_split(diff, ids, np.ones((4, 6), bool), table, None)
    assert blind[0][0]["material"] == breakdown.NO_MATERIAL_PASS and len(blind[1]) == 1


def test_coverage_split_both_ways():
    """POV-Ray alone shows object 1 on 10 pixels and object 3 on 4 more, where Cycles shows object 2
    on 6 pixels of background and object 1 on those 4: both ways counted per object."""
    ref = np.zeros((6, 10), np.int64)
    test = np.zeros((6, 10), np.int64)
    ref[0, :] = 1  # POV-Ray only: object 1 (10 px)
    test[1, :6] = 2  # Cycles only: object 2 (6 px)
    ref[2, :4], test[2, :4] = 3, 1  # both hit, different objects (4 px)
    ref[3:, :], test[3:, :] = 4, 4  # agree
    agree = ref == test
    diff = np.full((6, 10, 3), 0.5)
    table = {"objects": {str(i): {"name": f"o{i}", "materials": [f"m{i}"], "facts": []} for i in range(1, 5)},
             "materials": {}}
    by_o, by_m = breakdown.coverage_split(diff, ref, test, agree, table)
    got = {r["object"]: (r["povray_only"], r["blender_only"], r["share"]) for r in by_o}
    assert got == {"o1": (10, 4, pytest.approx(14 / 24)), "o2": (0, 6, pytest.approx(6 / 24)),
                   "o3": (4, 0, pytest.approx(4 / 24))}
    assert [r["object"] for r in by_o] == ["o1", "o2", "o3"]
    assert {r["material"]: r["pixels"] for r in by_m} == {"m1": 14, "m2": 6, "m3": 4}
    # positive control: where the ids agree there is nothing to split
    assert breakdown.coverage_split(diff, ref, ref, np.ones_like(agree), table) == ([], [])


def test_material_ids_are_exact_in_float32_and_stable():
    for name in (None, "Wood", "Ünïcode", "x" * 200):
        i = breakdown.material_id(name)
        assert 1 <= i <= 2**23 and float(np.float32(i)) == i
        key = "\x00default" if name is None else name
        assert i == (zlib.crc32(key.encode()) & (2**23 - 1)) + 1


def _plane_doc(light_z: float) -> dict:
    v = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
    obj = {"name": "Floor", "object_id": 1, "vertices": v, "normals": [[0, 0, 1]], "faces": [[0, 1, 2], [0, 2, 3]],
           "normal_indices": [[0, 0, 0], [0, 0, 0]], "material": [0, 0], "smooth": [False, False]}
    meta = {"source": "t", "scene": "t", "render": {}, "camera": {}, "warnings": [], "materials": [{"name": "M"}],
            "lights": [{"name": "Low", "type": "POINT", "color": [1, 1, 1], "location": [3.0, 0.0, light_z]},
                       {"name": "High", "type": "POINT", "color": [1, 1, 1], "location": [0.0, 0.0, 2.0]}]}
    return scene_desc.from_objects(meta, [obj])


def test_a_light_in_an_objects_plane_is_named():
    facts = object_facts.lights_in_planes(_plane_doc(0.0))
    assert list(facts) == ["1"] and len(facts["1"]) == 1 and facts["1"][0].startswith("light 'Low' lies in the plane")
    assert "2 of its triangles" in facts["1"][0]
    assert object_facts.lights_in_planes(_plane_doc(1e-3)) == {}  # positive control: just off the plane


# --- a real run ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def done(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("where")
    files = {"two-spheres": tmp / "two-spheres.blend", "cones": tmp / "cones.blend",
             "painted-cones": tmp / "painted-cones.blend"}
    suite.run_script(HERE / "make_two_spheres_blend.py", files["two-spheres"])
    for kind in ("cones", "painted-cones"):
        suite.run_script(HERE / "make_instanced_blend.py", kind, files[kind])
    out, cache = tmp / "out", tmp / "cache"
    p = run(["--blend", *map(str, files.values()), "--methods", "exact", "refit-2", "--resolution",
             f"{RES[0]}x{RES[1]}", "--cache", str(cache), "--out", str(out)])
    return {"tmp": tmp, "out": out, "cache": cache, "proc": p, "results": results(out)}


def _rec(r, scene, method, p):
    return next(x for x in r["records"] if x["scene"] == scene and x["method"] == method and x["pass"] == p)


def _exr(path) -> np.ndarray:
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    return np.asarray(buf.get_pixels(oiio.FLOAT), np.float64)


def _ids_of(cache: Path, ids: set) -> np.ndarray:
    """Cycles' object-id pass of the scene whose ids are ``ids`` (from the cache's AOV entries)."""
    for f in sorted(cache.glob("blender_aovs/*/*/objid.exr")):
        a = np.rint(_exr(f)[:, :, 0]).astype(np.int64)
        if set(np.unique(a).tolist()) == ids:
            return a
    raise AssertionError(f"no id pass with ids {ids} in {cache}")


def test_two_spheres_split_is_the_images(done):
    r, out = done["results"], done["out"]
    ids = _ids_of(done["cache"], {1, 2, 3})  # by sorted name: Backdrop 1, Glossy 2, Rough 3 (it fills the frame)
    h, w = ids.shape
    assert (w, h) == RES
    names = {1: "Backdrop", 2: "Glossy", 3: "Rough"}
    for method in ("exact", "refit-2"):
        for p in ("specular", "beauty"):
            rec = _rec(r, "two-spheres.blend", method, p)
            assert rec["coverage_mismatch"] == 0 and rec["coverage_by_object"] == []
            ref = _exr(out / "renders" / "two-spheres.blend" / "povray" / f"{p}.exr")[:, :, :3]
            test = _exr(out / "renders" / "two-spheres.blend" / method / f"{p}.exr")[:, :, :3]
            d = np.abs(test - ref)
            got = {x["object"]: x for x in rec["by_object"]}
            assert sum(x["share"] for x in rec["by_object"]) == pytest.approx(1.0, abs=1e-9)
            for k, name in names.items():
                m = ids == k
                assert got[name]["object_id"] == k and got[name]["pixels"] == int(m.sum())
                assert got[name]["mean_abs"] == pytest.approx(d[m].mean(), rel=1e-5, abs=1e-12), (method, p, name)
                assert got[name]["max_abs"] == pytest.approx(d[m].max(), rel=1e-5, abs=1e-12)
                assert got[name]["share"] == pytest.approx(d[m].sum() / d.sum(), rel=1e-5, abs=1e-9)
            assert got["Rough"]["material"] == "Rough" and got["Glossy"]["material"] == "Glossy"
            assert set(got["Backdrop"]["materials"]) == {"Left", "Right"}
            # per-face materials: the backdrop's halves are the frame's (its split is the middle column line)
            mats = {x["material"]: x for x in rec["by_material"]}
            cols = np.arange(w)[None, :]
            for name, half in (("Left", cols < w // 2), ("Right", cols >= w // 2)):
                m = (ids == 1) & half
                assert mats[name]["pixels"] == int(m.sum()) > 0
                assert mats[name]["mean_abs"] == pytest.approx(d[m].mean(), rel=1e-5, abs=1e-12)
    # refit-2's highlight error lies on the rough sphere, not the glossy one; the scene's mean is neither
    spec = {x["object"]: x for x in _rec(r, "two-spheres.blend", "refit-2", "specular")["by_object"]}
    assert spec["Rough"]["mean_abs"] > 10 * spec["Glossy"]["mean_abs"]
    whole = _rec(r, "two-spheres.blend", "refit-2", "specular")["mean_abs"]
    assert not (0.5 * whole < spec["Rough"]["mean_abs"] < 2 * whole)
    assert not (0.5 * whole < spec["Glossy"]["mean_abs"] < 2 * whole)


def test_the_failing_object_is_named_with_its_cause(done):
    r, p = done["results"], done["proc"]
    assert p.returncode == 1, p.stderr[-3000:]
    from phong_approx.blender.instances import FACT_MODIFIER_NO_MATERIAL

    rows = {(b["scene"], b["pass"]): b["ok"] for b in r["baseline"]["rows"]}
    for pas in ("beauty", "specular"):
        assert not rows[("cones.blend", pas)] and rows[("painted-cones.blend", pas)]
        top = _rec(r, "cones.blend", "exact", pas)["coverage_by_object"][0]
        assert top["object"] == "Field" and top["share"] == 1.0
        assert top["povray_only"] > 1000 and top["blender_only"] == 0
        assert FACT_MODIFIER_NO_MATERIAL in top["facts"]
        # positive control: the same cones with a material — no mismatch, no such cause
        good = _rec(r, "painted-cones.blend", "exact", pas)
        assert good["coverage_by_object"] == []
        assert all(FACT_MODIFIER_NO_MATERIAL not in x.get("facts", []) for x in good["by_object"])
    assert "100 % of the coverage mismatch is on object 'Field' (seen by POV-Ray only on" in p.stdout
    assert FACT_MODIFIER_NO_MATERIAL in p.stdout
    assert "painted-cones.blend (beauty):" not in p.stdout  # only failing scenes are explained


def test_by_object_csv_is_results_json(done):
    r, out = done["results"], done["out"]
    with open(out / "results_by_object.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    want = [(x["scene"], x["method"], x["pass"], part, i + 1, o)
            for x in r["records"] for part, key in (("shading", "by_object"), ("coverage", "coverage_by_object"))
            for i, o in enumerate(x.get(key) or [])]
    assert len(rows) == len(want) > 0
    for row, (scene, method, p, part, rank, o) in zip(rows, want, strict=True):
        assert (row["scene"], row["method"], row["pass"], row["part"], int(row["rank"])) == (scene, method, p, part, rank)
        assert row["object"] == o["object"] and int(row["pixels"]) == o["pixels"]
        assert float(row["share"]) == o["share"] and float(row["mean_abs"]) == o["mean_abs"]
        assert row["facts"] == "; ".join(o.get("facts") or [])


def _explain(*args):
    return subprocess.run([str(EXE), "explain", *map(str, args)], capture_output=True, text=True, cwd=REPO,
                          timeout=120)


def test_explain_a_finished_run(done):
    out = done["out"]
    p = _explain(out, "--scene", "cones.blend")
    assert p.returncode == 0, p.stderr
    assert "scene 'cones.blend'" in p.stdout and "two-spheres" not in p.stdout
    assert "100 % of the coverage mismatch is on object 'Field'" in p.stdout and "BASELINE FAILED" in p.stdout
    from phong_approx.blender.instances import FACT_MODIFIER_NO_MATERIAL

    assert FACT_MODIFIER_NO_MATERIAL in p.stdout
    p = _explain(out, "--scene", "two-spheres.blend", "--method", "refit-2")
    assert p.returncode == 0, p.stderr
    rec = _rec(done["results"], "two-spheres.blend", "refit-2", "specular")
    lead = rec["by_object"][0]
    assert f"{100 * lead['share']:.0f} % of the shading difference is on object {lead['object']!r}" in p.stdout
    assert "'Rough' (material 'Rough')" in p.stdout and "no known cause" in p.stdout
    assert "exact /" not in p.stdout
    # errors are messages, exit 2, naming what is wrong
    bad = _explain(out, "--scene", "nowhere.blend")
    assert bad.returncode == 2 and "'nowhere.blend'" in bad.stderr and "two-spheres.blend" in bad.stderr
    missing = done["tmp"] / "no-such-run"
    bad = _explain(missing)
    assert bad.returncode == 2 and str(missing) in bad.stderr
    empty = done["tmp"] / "empty"
    empty.mkdir()
    bad = _explain(empty)
    assert bad.returncode == 2 and "results.json" in bad.stderr
    (empty / "results.json").write_text(json.dumps({"records": "no"}))
    assert _explain(empty).returncode == 2


def test_extraction_records_each_objects_facts(tmp_path):
    """The facts the extraction records per object (scene data ``object_facts``), as the compare
    tasks name them (``extract.compare_facts``): corner-domain normals, adaptive subdivision, left
    out of the export, and the automatic key light for the scene. Objects without such a property
    (a flat cube, a subdivided one without adaptive subdivision) have none; with the left-out rule
    reverted (positive control) the hidden cube is exported and no fact says it was left out."""
    from phong_approx.blender.instances import FACT_ADAPTIVE, FACT_CORNER_NORMALS
    from phong_pipeline.stages.extract import compare_facts

    def facts(*flags):
        out = tmp_path / ("data" + "".join(flags))
        suite.run_script(HERE / "facts_check.py", out, *flags)
        doc = scene_desc.load(out)
        files = {name: (out / name).read_bytes() for name in scene_desc.data_files(scene_desc.load_meta(out))}
        got = compare_facts({"files": files})
        return doc, {o["name"]: o["facts"] for o in got["objects"]["objects"].values()}, got["scene_facts"]

    doc, named, scene = facts()
    assert named["Sharp"] == [FACT_CORNER_NORMALS]
    assert named["Adaptive"] == [FACT_ADAPTIVE]
    assert named["Plain"] == [] and named["Subsurf"] == []
    assert named["Hidden"] == ["left out of the export: not visible to camera rays"]
    assert "Hidden" not in {s["name"] for s in doc["sources"]}
    assert scene == [object_facts.AUTOMATIC_LIGHT]
    _doc, named, _scene = facts("--export-hidden")
    assert named["Hidden"] == []


def test_report_has_the_tables_under_each_scene(done):
    """The report's table of each scene, biggest share first, with the causes; exact's open."""
    import html
    import re

    text = (done["out"] / "report" / "index.html").read_text()
    r = done["results"]
    for scene in ("two-spheres.blend", "cones.blend", "painted-cones.blend"):
        block = text[text.index(f"<h3>{scene} "):]
        block = block[:block.index('<div class="scene"')] if '<div class="scene"' in block else block
        details = re.findall(r'<details class="bd" data-method="([^"]+)" data-pass="([^"]+)"( open)?>(.*?)</details>',
                             block, re.S)
        assert [(m, p) for m, p, _o, _b in details] == [(m, p) for m in ("exact", "refit-2") for p in ("beauty", "specular")]
        for m, p, opened, body in details:
            assert bool(opened) == (m == "exact")
            rec = _rec(r, scene, m, p)
            objects = re.search(r'<table class="bd-objects">.*?<tbody>(.*?)</tbody>', body, re.S).group(1)
            first = [html.unescape(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", objects, re.S)[:7]]
            assert first[4] == rec["by_object"][0]["object"]
            shares = [float(x) for x in re.findall(r"<tr><td>([0-9.]+) %</td>", objects)]
            assert shares == sorted(shares, reverse=True) and len(shares) == len(rec["by_object"])
            if scene == "cones.blend":
                cov = re.search(r'<table class="bd-coverage">.*?<tbody>(.*?)</tbody>', body, re.S).group(1)
                cells = [html.unescape(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", cov, re.S)]
                assert cells[3] == "Field" and "has no material" in cells[5]
