"""Big scenes (issue 19): instances stay instances end to end, scene data that grows linearly, and a
budget per scene.

Real files made by tests/pipeline/make_instanced_blend.py: ``mixed`` (every way Blender instances,
beside non-instanced duplicates) and ``scatter`` (geometry-nodes Instance on Points of one small
mesh, 100,000 times: the synthetic stand-in of a scattered forest). Real bpy, POV-Ray and Dask.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.pipeline import suite
from tests.run.cli import results, run, run_env

HERE = suite.HERE
N_BIG = 100_000


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("instanced")
    out = {"mixed": d / "mixed.blend", "scatter": d / "scatter100k.blend"}
    suite.run_script(HERE / "make_instanced_blend.py", "mixed", out["mixed"])
    suite.run_script(HERE / "make_instanced_blend.py", "scatter", out["scatter"], N_BIG)
    return out


def _check(blend, out, *flags) -> dict:
    p = suite.run_script(HERE / "real_file_check.py", blend, out, 160, *flags, timeout=600)
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_each_instance_has_its_own_id_and_materials_as_in_blenders_render(files, tmp_path):
    """Collection, geometry-nodes and particle instances, linked duplicates with their own object
    materials and an Array modifier: one mesh each stored once, and per instance the object id and
    materials Blender renders, pixel for pixel (coverage per object against Cycles' id pass)."""
    r = _check(files["mixed"], tmp_path / "ok")
    count: dict = {}
    mats: dict = {}
    meshes: dict = {}
    for i in r["instances"]:
        count[i["name"]] = count.get(i["name"], 0) + 1
        mats.setdefault(i["name"], set()).add(tuple(i["materials"]))
        meshes.setdefault(i["name"], set()).add(i["mesh"])
    # collection instances (2 empties + particles picking from the collection), GN (3×3), particles (7)
    assert count == {"Ball": 4, "Block": 3, "Twin A": 1, "Twin B": 1, "Bed": 9, "Seed": 7, "Rail": 1}, count
    assert r["meshes"] == 6 < r["objects"] == 26  # each distinct mesh once
    assert meshes["Twin A"] == meshes["Twin B"]  # one mesh, two objects …
    assert mats["Twin A"] == {("Grey",)} and mats["Twin B"] == {("Blue",)}  # … each with its own material
    assert mats["Block"] == {("Green",)}  # the object's slot, not the mesh's Yellow
    assert mats["Ball"] == {("Red",)} and mats["Bed"] == {("Orange",)} and mats["Seed"] == {("Purple",)}
    assert len(meshes["Bed"]) == len(meshes["Seed"]) == 1
    # against Blender's own render: every object covers the same pixels in both renderers
    assert r["ids_seen"]["povray"] == r["ids_seen"]["blender"]
    shown = {i["object_id"] for i in r["instances"]}
    assert shown <= set(int(k) for k in r["per_object"]), (shown, r["per_object"])
    for oid, (pov, cycles) in r["per_object"].items():
        assert pov == cycles, (oid, pov, cycles)
        assert oid == "0" or pov > 10, (oid, pov)  # each object is really on screen
    for p, v in r["passes"].items():
        assert v["coverage"]["coverage_mismatch"] == 0 and v["shading"]["mean_abs"] <= 1e-4, (p, v)
        assert v["full"]["fail_fraction"] == 0, (p, v)
    # positive control: every instance of a mesh exported with its first instance's binding
    bad = _check(files["mixed"], tmp_path / "bad", "--one-binding-per-mesh")
    twin_b = str(next(i["object_id"] for i in r["instances"] if i["name"] == "Twin B"))
    assert bad["per_object"].get(twin_b, [0, 0])[0] == 0 < bad["per_object"][twin_b][1]
    assert bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.005
    assert bad["passes"]["beauty"]["full"]["mean_abs"] > 1e-4  # Blue drawn Grey


@pytest.fixture(scope="module")
def big_batch(files, tmp_path_factory):
    """The issue's batch: the 100,000-instance file and the mixed one, every method, default size."""
    d = tmp_path_factory.mktemp("big-batch")
    t0 = time.perf_counter()
    p = run(["--blend", str(files["scatter"]), str(files["mixed"]), "--out", str(d / "out")],  # progress shown
            env=run_env(d), timeout=900)
    return {"out": d / "out", "proc": p, "seconds": time.perf_counter() - t0, "dir": d}


def test_100k_instances_complete_and_pass_the_baseline_in_one_batch(big_batch):
    p, out = big_batch["proc"], big_batch["out"]
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    r = results(out)
    assert r["baseline_ok"]
    assert {x["scene"] for x in r["records"]} == {"scatter100k.blend", "mixed.blend"}
    assert all(x["status"] == "ok" for x in r["records"])
    # the cached scene data is a few MB, not a copy of the mesh per instance (20 triangles × 100k)
    entries = [e for e in (out / "cache" / "scene_data").glob("*/*") if e.is_dir()]
    sizes = sorted(sum(f.stat().st_size for f in e.rglob("*") if f.is_file()) for e in entries)
    assert len(sizes) == 2 and sizes[-1] < 8e6, sizes
    # the long extraction's progress reached the client's display (stages.publish_progress)
    assert re.search(r"scatter100k\.blend'?: [0-9,]+ instances read", p.stderr), p.stderr[-3000:]
    assert "exporting 100,000 instances" in p.stderr
    print(f"100k-instance batch, every method at the default size: {big_batch['seconds']:.1f} s; "
          f"scene data {sizes[-1] / 1e6:.1f} MB")


def test_a_scene_over_the_triangle_budget_fails_alone_with_the_limit_named(big_batch, files):
    d = big_batch["dir"]
    cache = big_batch["out"] / "cache"
    out = d / "budget"
    t0 = time.perf_counter()
    p = run(["--blend", str(files["scatter"]), str(files["mixed"]), "--methods", "exact", "--out", str(out),
             "--cache", str(cache), "--quiet", "--max-triangles", "1000000", "--resolution", "321"], env=run_env(d))
    took = time.perf_counter() - t0
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    by = {(x["scene"], x["pass"]): x for x in results(out)["records"]}
    for ps in ("beauty", "specular"):
        assert by[("mixed.blend", ps)]["status"] == "ok"  # the batch goes on
        msg = by[("scatter100k.blend", ps)]["message"]
        assert by[("scatter100k.blend", ps)]["status"] == "error"
        for needle in ("triangles after instancing", "2,000,000", "1,000,000", "--max-triangles"):
            assert needle in msg, msg
    # no traceback of ours (Dask's shutdown may print its own multiprocessing noise under load)
    assert not re.search(r"Traceback[\s\S]*(phong_pipeline|phong_approx)", p.stderr), p.stderr[-3000:]
    # positive control: the same scene without that budget, under a 1 s time limit, runs past it
    out2 = d / "no-budget"
    p = run(["--blend", str(files["scatter"]), "--methods", "exact", "--out", str(out2), "--cache", str(cache),
             "--quiet", "--resolution", "321", "--timeout", "1"], env=run_env(d))
    assert p.returncode == 1
    msgs = {x["message"] for x in results(out2)["records"]}
    # one POV-Ray run renders the scene's three passes: its limit is 1 s per pass, and says so
    assert any("1 s per pass × 3 passes" in m and "--timeout" in m or "time limit (--timeout" in m for m in msgs), msgs
    print(f"over budget: the run took {took:.1f} s")


def test_a_file_that_makes_blender_hang_costs_its_own_scene(tmp_path, files):
    marker = tmp_path / "hangs.log"
    env = run_env(tmp_path, hang="hangme")
    env["PHONG_APPROX_TEST_CRASH_LOG"] = str(marker)
    hang = tmp_path / "hangme.blend"
    hang.write_bytes(files["mixed"].read_bytes())
    out = tmp_path / "out"
    p = run(["--blend", str(files["mixed"]), str(hang), "--methods", "exact", "--resolution", "48", "--out",
             str(out), "--quiet", "--read-timeout", "20"], env=env, timeout=300)
    assert p.returncode == 1 and (out / "results.json").is_file(), p.stdout[-3000:] + p.stderr[-3000:]
    r = results(out)
    scenes = {s["name"]: s for s in r["scenes"]}
    err = scenes["hangme.blend"]["error"]
    for needle in ("Blender's reading of the file", "20 s", "--read-timeout"):
        assert needle in err, err
    assert all(x["status"] == "ok" for x in r["records"] if x["scene"] == "mixed.blend")
    assert marker.read_text().startswith("hang ")  # the hang really happened
    # positive control: the same request without a time limit does not come back, and not because its
    # Blender was slow to start: within the wait it reached the hang (the marker written anew)
    marker.unlink()
    probe = (f"import sys; sys.path.insert(0, {str(suite.REPO)!r})\n"
             "from phong_pipeline.stages import bpy_host\n"
             f"bpy_host.call('extract', {{'blend': {str(hang)!r}, 'out_dir': {str(tmp_path / 'x')!r}, "
             f"'source': {str(hang)!r}, 'auto_camera': True, 'aspect': None}}, 'reading')\n")
    with pytest.raises(subprocess.TimeoutExpired):
        subprocess.run([sys.executable, "-c", probe], env=env, timeout=60, capture_output=True)
    assert marker.is_file() and marker.read_text().startswith("hang "), "the control never reached the hang"
    Path(tmp_path / "x").mkdir(exist_ok=True)


def test_a_long_extraction_reports_its_progress(files, tmp_path):
    """The bpy host relays the gather's progress (instances read, about every second) before its
    answer; the run prints it under the bars (stages.publish_progress → Progress.note)."""
    probe = (f"import json, shutil, sys; sys.path.insert(0, {str(suite.REPO)!r})\n"
             "from phong_pipeline.stages import bpy_host\n"
             "seen = []\n"
             # the confined host sees its job folder only
             f"job = shutil.copy({str(files['scatter'])!r}, bpy_host.workdir())\n"
             "got = bpy_host.call('extract', {'blend': job, 'out_dir': job + '.x', "
             f"'source': 'scatter', 'auto_camera': True, 'aspect': None}}, 'reading', timeout=600, "
             "on_progress=seen.append)\n"
             "bpy_host.shutdown()\n"
             "print(json.dumps(seen))\n")
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=600,
                       env=suite.child_env())
    assert p.returncode == 0, p.stderr[-3000:]
    seen = json.loads(p.stdout.strip().splitlines()[-1])
    assert seen, "no progress from a 100,000-instance extraction"
    done = [m["done"] for m in seen]
    assert all(m["what"] == "instances read" for m in seen)
    assert done == sorted(done) and 0 < done[-1] <= N_BIG + 10


def test_a_blender_binary_is_held_to_the_time_limit(files, tmp_path):
    """--blender PATH renders in a Blender process of its own: killed at the run's --timeout, with a
    message naming the limit; the same job without the limit renders (positive control)."""
    from phong_pipeline.workers import blender as render_blender

    shim = tmp_path / "blender"
    shim.write_text(f"#!/bin/sh\nexec {sys.executable} {HERE / 'bpy_as_blender.py'} \"$@\"\n")
    shim.chmod(0o755)
    job = {"blend": str(files["mixed"]), "method": "exact", "width": 32, "height": 20}
    (r,) = render_blender.render_batch([dict(job, out_dir=str(tmp_path / "a"))], blender=str(shim), timeout=0.5)
    assert not r["ok"] and "over the time limit (--timeout" in r["message"] and "0.5 s" in r["message"], r
    (r,) = render_blender.render_batch([dict(job, out_dir=str(tmp_path / "b"))], blender=str(shim))
    assert r["ok"], r["message"]


def test_materials_set_by_geometry_nodes_are_compared(tmp_path):
    """Cones made and painted inside a geometry node tree (Set Material) on an object without
    material: the Blender stage converts the tree's material as it converts slots, so the instances
    match (positive control: slots only, Cycles renders the file's own shader and no id). Cones with
    no material at all on an object without one get the default material in an object-linked slot,
    which reaches them (positive control: without it Cycles' built-in surface, no id, coverage fails)."""
    files = {}
    for kind in ("painted-cones", "cones"):
        files[kind] = tmp_path / f"{kind}.blend"
        suite.run_script(HERE / "make_instanced_blend.py", kind, files[kind])
    r = _check(files["painted-cones"], tmp_path / "ok")
    assert r["warnings"] == [] and r["objects"] == 12 and r["meshes"] == 1
    assert all(pov == cycles for pov, cycles in r["per_object"].values()) and len(r["per_object"]) == 2
    for v in r["passes"].values():
        assert v["coverage"]["coverage_mismatch"] == 0 and v["shading"]["mean_abs"] <= 1e-4, v
    bad = _check(files["painted-cones"], tmp_path / "bad", "--slots-only")
    assert bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.1
    bare = _check(files["cones"], tmp_path / "bare")
    assert not [w for w in bare["warnings"] if "'Field'" in w], bare["warnings"]  # no material anywhere: the default
    assert all(pov == cycles for pov, cycles in bare["per_object"].values()) and len(bare["per_object"]) == 2
    for v in bare["passes"].values():
        assert v["coverage"]["coverage_mismatch"] == 0 and v["shading"]["mean_abs"] <= 1e-4, v
    old = _check(files["cones"], tmp_path / "bare-old", "--made-geometry-bare")
    assert old["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.1
