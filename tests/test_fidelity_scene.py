"""Users' files the comparison must take as they are, each class on a small synthetic .blend
(tests/pipeline/make_fidelity_blends.py) through the real stages (bpy/Cycles, POV-Ray, OpenImageIO),
each with its positive control (the old behaviour fails the same assertion)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from tests.pipeline import suite
from tests.run.cli import results, run, run_env

WIDTH = 48


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fidelity")
    out = {"dir": d}
    for kind in ("nothing", "nothing-camera", "ball"):
        out[kind] = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_fidelity_blends.py", kind, out[kind])
    return out


def _run(files, out: Path, *blends, env=None):
    p = run(["--blend", *map(str, blends), "--methods", "exact", "--resolution", str(WIDTH), "--quiet",
             "--out", str(out), "--cache", str(out / "cache")], env=env)
    return p, (results(out) if (out / "results.json").is_file() else None)


def test_a_file_that_renders_nothing_is_skipped_not_failed(files):
    d = files["dir"]
    p, r = _run(files, d / "skip", files["nothing"], files["nothing-camera"], files["ball"])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert r["ok"] and r["baseline_ok"] and r["errors"] == []
    scenes = {s["name"]: s for s in r["scenes"]}
    for kind, holds in (("nothing", "1 armature, 1 empty"), ("nothing-camera", "1 armature, 1 camera, 1 empty, 1 light")):
        s = scenes[f"{kind}.blend"]
        assert s["error"] is None and s["skipped"].startswith(f"{files[kind]}: skipped: nothing to render")
        assert holds in s["skipped"], s["skipped"]
        assert {x["status"] for x in r["records"] if x["scene"] == f"{kind}.blend"} == {"skipped"}
        # the console names the file
        assert f"skipped: {files[kind]}: nothing to render" in p.stdout.replace("\n", " "), p.stdout
    assert r["baseline"]["skipped"] == ["nothing.blend", "nothing-camera.blend"]
    assert [x["scene"] for x in r["baseline"]["rows"]] == ["ball.blend", "ball.blend"]
    assert all(x["ok"] for x in r["baseline"]["rows"])
    assert r["provenance"]["counts"]["extract"]["skipped"] == 2
    assert r["provenance"]["counts"]["extract"]["failed"] == 0
    html = (d / "skip" / "report" / "index.html").read_text()
    assert len(re.findall(r'class="warnbox">[^<]*: skipped: nothing to render', html)) == 2  # the scenes' notes
    # a run of skipped files alone: nothing failed, exit 0
    p, r = _run(files, d / "skip-alone", files["nothing"])
    assert p.returncode == 0 and r["ok"] and r["skipped"], p.stdout[-2000:] + p.stderr[-2000:]


def test_skipping_positive_control(files, tmp_path):
    """Before: the file without a camera was an error of the run (exit 1)."""
    env = run_env(tmp_path, no_skip="1")
    p, r = _run(files, files["dir"] / "skip-old", files["nothing"], files["ball"], env=env)
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    s = {s["name"]: s for s in r["scenes"]}["nothing.blend"]
    assert s["skipped"] is None and "nothing to frame" in s["error"]
    assert {x["status"] for x in r["records"] if x["scene"] == "nothing.blend"} == {"error"}
    assert not r["ok"]


def _user_folder(root: Path) -> dict:
    """A "user" folder (made anew) with files in the config/ and data/ subfolders Mantaflow clears; returns
    its listing."""
    shutil.rmtree(root, ignore_errors=True)
    for sub in ("config", "data"):
        (root / sub).mkdir(parents=True, exist_ok=True)
        (root / sub / f"{sub}-keep.txt").write_text(f"the user's own {sub}\n")
    return _listing(root)


def _listing(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def fluids(tmp_path_factory):
    """An unbaked liquid and an unbaked smoke domain, each with its cache folder an absolute path into a
    "user" folder outside the job (made after the file, so the script's own writes cannot hide anything)."""
    d = tmp_path_factory.mktemp("fluid")
    out = {"dir": d}
    for kind in ("liquid", "smoke"):
        out[kind] = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_fidelity_blends.py", f"fluid-{kind}", out[kind], d / f"user-{kind}")
        assert not (d / f"user-{kind}").exists()
    return out


def test_fluid_domains_are_left_out_and_the_user_cache_folder_untouched(fluids):
    d = fluids["dir"]
    before = {k: _user_folder(d / f"user-{k}") for k in ("liquid", "smoke")}
    p, r = _run(fluids, d / "fl", fluids["liquid"], fluids["smoke"])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert r["baseline_ok"] and r["errors"] == []
    for k, kind in (("liquid", "liquid"), ("smoke", "smoke/fire")):
        assert _listing(d / f"user-{k}") == before[k], k  # nothing written, nothing deleted
        s = {s["name"]: s for s in r["scenes"]}[f"{k}.blend"]
        assert s["compared"]["left_out"] == [{"name": "Domain", "why": f"a fluid simulation domain ({kind})"}]
        assert s["compared"]["objects"] == 3  # Ball, Floor, Flow (as its own mesh)
        assert [w for w in s["warnings"] if "'Domain'" in w and "fluid simulation domain" in w]
        assert [w for w in s["warnings"] if "'Flow' (flow)" in w and "turned off" in w]
        rows = [x for x in r["baseline"]["rows"] if x["scene"] == f"{k}.blend"]
        assert len(rows) == 2 and all(x["ok"] and x["coverage_mismatch"] == 0 for x in rows), rows


def test_fluid_positive_control_through_the_pipeline(fluids, tmp_path):
    """Simulations left on: Mantaflow deletes the user's config/ and data/ files and writes its own there,
    and the smoke domain's box, which POV-Ray draws and Cycles does not, fails the coverage."""
    d = fluids["dir"]
    before = {k: _user_folder(d / f"user-{k}") for k in ("liquid", "smoke")}
    p, r = _run(fluids, d / "fl-old", fluids["liquid"], fluids["smoke"], env=run_env(tmp_path, simulations_on="1"))
    for k in ("liquid", "smoke"):
        after = _listing(d / f"user-{k}")
        assert after != before[k] and not set(before[k]) <= set(after), (k, sorted(after))
    assert p.returncode == 1 and not r["baseline_ok"]
    rows = [x for x in r["baseline"]["rows"] if x["scene"] == "smoke.blend"]
    assert rows and all(x["coverage_mismatch"] > 0.05 for x in rows), rows


@pytest.mark.parametrize("kind", ["liquid", "smoke"])
def test_fluid_positive_control_in_plain_blender(fluids, kind):
    """Plain bpy (``open_mainfile``, a frame forward and back, the usual exit) runs Mantaflow: it writes into
    the user's cache folder and Blender aborts (SIGABRT) as it frees the solver; opened as the stages open
    files, nothing there changes and Blender exits cleanly."""
    d = fluids["dir"]
    before = _user_folder(d / f"user-{kind}")
    ok = suite.run_python(suite.HERE / "fluid_open_check.py", "guarded", fluids[kind])
    assert ok.returncode == 0 and "opened 0" in ok.stdout and "stepped" in ok.stdout, ok.stdout + ok.stderr[-2000:]
    assert _listing(d / f"user-{kind}") == before
    plain = suite.run_python(suite.HERE / "fluid_open_check.py", "plain", fluids[kind])
    assert plain.returncode == -6 and "opened 2" in plain.stdout, (plain.returncode, plain.stdout, plain.stderr[-2000:])
    assert set(_listing(d / f"user-{kind}")) - set(before), "Mantaflow wrote nothing"


def _check(blend, out, *flags):
    return suite.real_file_check(blend, out, 64, *flags)


def _passes(res, part="full"):
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    for p in ("beauty", "specular"):
        assert res["passes"][p]["ref_max"] > 0.05
        assert res["passes"][p][part]["mean_abs"] <= 1e-4, p
        assert res["passes"][p][part]["fail_fraction"] <= 0.002, p
        assert res["passes"][p]["coverage"]["coverage_mismatch"] == 0, p


def test_geometry_made_without_a_material_gets_the_comparison_material(tmp_path):
    """A tube that geometry nodes build (Curve to Mesh, no Set Material) on a mesh with a material, one on
    an object whose only slot is empty, and tubes the nodes instance: each is shown by both renderers with
    the default material (what the evaluated object's slots give), every object id in both id passes."""
    blend = tmp_path / "gn.blend"
    suite.run_script(suite.HERE / "make_fidelity_blends.py", "gn-no-material", blend)
    res = _check(blend, tmp_path / "gn")
    _passes(res)
    ids = {i["name"]: i["object_id"] for i in res["instances"]}
    assert sorted(ids) == ["Ball", "Bare tube", "Rings", "Tube"]
    for name in ("Tube", "Bare tube", "Rings"):
        assert {tuple(i["materials"]) for i in res["instances"] if i["name"] == name} == {(None,)}, name
        pov, cycles = res["per_object"][str(ids[name])]
        assert pov == cycles > 50, (name, pov, cycles)
    said = {w.split("'")[1] for w in res["warnings"] if "the geometry its modifiers make has no material" in w}
    assert said == {"Tube", "Rings"}, res["warnings"]  # the objects whose own material does not reach it
    # positive control: without the object-linked slot Cycles shades them with its default surface (no id)
    bad = _check(blend, tmp_path / "gn-old", "--made-geometry-bare")
    assert bad["rc"] == 0 and bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.05
    assert not {ids["Tube"], ids["Bare tube"], ids["Rings"]} & set(bad["ids_seen"]["blender"])


def test_adaptive_subdivision_is_turned_off_and_said(tmp_path):
    """Cycles' adaptive subdivision dices the surface at render time, finer than the Subdivision modifier's
    render level the extraction reads; turned off in the working copy, both renderers show the modifier's mesh."""
    blend = tmp_path / "adaptive.blend"
    suite.run_script(suite.HERE / "make_fidelity_blends.py", "adaptive", blend)
    res = _check(blend, tmp_path / "ad")
    _passes(res)
    said = sorted(w.split("'")[1] for w in res["warnings"] if "adaptive subdivision turned off" in w)
    assert said == ["Bumps", "Soft cube"] and all("render level 1" in w for w in res["warnings"]
                                                   if "adaptive subdivision" in w), res["warnings"]
    assert res["triangles"] == 2 * 4 * (6 + 25)  # level 1: each quad of the cube and the 5×5 grid in four
    bad = _check(blend, tmp_path / "ad-old", "--adaptive-kept")  # positive control: Cycles dices them itself
    assert bad["rc"] == 0 and bad["triangles"] == res["triangles"]
    assert bad["passes"]["beauty"]["shading"]["mean_abs"] > 1e-3
    assert bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.005


def test_what_povray_cannot_draw_is_left_out_of_both_renderers(tmp_path):
    """A point cloud, a hair curves object, a volume and hair particle strands: Cycles drew them, POV-Ray
    cannot; left out of Blender's render too, each named in a warning and in ``left_out``."""
    blend = tmp_path / "unexported.blend"
    suite.run_script(suite.HERE / "make_fidelity_blends.py", "unexported", blend)
    res = _check(blend, tmp_path / "ux")
    _passes(res)
    assert res["object_names"] == ["Ball", "Lawn"]  # the emitter of the strands still shows
    want = [{"name": "Dots", "why": "a point cloud"}, {"name": "Fog", "why": "a volume"},
            {"name": "Fur", "why": "a hair curves object"}, {"name": "Lawn: Grass", "why": "hair strands (a particle system)"}]
    assert res["compared"]["left_out"] == want
    for item in want:
        assert [w for w in res["warnings"] if w.startswith(f"'{item['name']}': ") and "left out of both" in w], item
    bad = _check(blend, tmp_path / "ux-old", "--unexported-shown")  # positive control: Cycles alone draws them
    assert bad["rc"] == 0 and bad["passes"]["beauty"]["coverage"]["coverage_mismatch"] > 0.01
    assert bad["passes"]["beauty"]["full"]["mean_abs"] > 1e-3
