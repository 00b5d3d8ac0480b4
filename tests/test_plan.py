"""plan.py: every result's key covers exactly the code and versions that make it (no bpy, no renders)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from phong_pipeline.client import cache, config, plan
from phong_pipeline.stages import plumbing, registry

PIPE = Path(plan.__file__).resolve().parents[1]
ADDON = PIPE.parent.parent / "addon"


def _cfg(tmp_path, *extra):
    p = argparse.ArgumentParser()
    config.add_arguments(p)
    return config.from_args(p.parse_args(["--scenes", "spheres", "--methods", "exact", "schlick", "--out",
                                          str(tmp_path / "out"), *extra]))


VERSIONS = {"bpy": "5.0.1", "blender": "5.0.1", "povray": "3.7.0.10"}


def _keys(tmp_path, versions=VERSIONS, codes=None, *extra) -> dict:
    cfg = _cfg(tmp_path, *extra)
    p = plan.make_plan(cfg, plan.scene_items(cfg), cache.Store(cfg.cache), versions, codes or plan.code_versions())
    return {(n.stage, n.method, n.pass_name): k for k, n in p.nodes.items()}


def _codes_with_edited(monkeypatch, *files) -> dict:
    """code_versions() as if ``files`` had been edited (their content hash changed)."""
    real = cache.hash_file
    missing = [str(f) for f in files if not Path(f).is_file()]
    assert not missing, f"no such files (the layout moved them?): {missing}"  # else the test proves nothing
    edited = {str(Path(f).resolve()) for f in files}

    def fake(path):
        h = real(path)
        return ("edited" + h)[:64] if str(Path(path).resolve()) in edited else h

    monkeypatch.setattr(cache, "hash_file", fake)
    try:
        return plan.code_versions()
    finally:
        monkeypatch.setattr(cache, "hash_file", real)


def _changed(a: dict, b: dict) -> set:
    return {k[0] if k[0] in ("scene", "extract") else k for k in a if a[k] != b[k]}


def test_shared_aovs_alone_missing_renders_exact(tmp_path):
    """Every method cached but the scene's shared AOVs: one render of exact, for the AOVs alone."""
    cfg = _cfg(tmp_path)
    store = cache.Store(cfg.cache)
    p = plan.make_plan(cfg, plan.scene_items(cfg), store, VERSIONS, plan.code_versions())
    for n in p.nodes.values():
        if n.stage != "aovs":
            store.put(n.kind, n.key, {"f": b"x"})
    p = plan.make_plan(cfg, plan.scene_items(cfg), store, VERSIONS, plan.code_versions())
    assert [(t.stage, t.kwargs["methods"]) for t in p.tasks if t.stage == "blender"] == [("blender", ["exact"])]
    (render,) = [t for t in p.tasks if t.stage == "blender"]
    assert [p.nodes[k].stage for k in render.nodes] == ["aovs"]


def test_whole_plan_is_known_up_front_and_nothing_cached_means_every_task(tmp_path):
    cfg = _cfg(tmp_path)
    p = plan.make_plan(cfg, plan.scene_items(cfg), cache.Store(cfg.cache), VERSIONS, plan.code_versions())
    stages = sorted(t.stage for t in p.tasks)
    # POV-Ray: ONE run for beauty, specular and the id pass (coverage); ONE Blender render for both
    # methods; comparisons: one task per scene, split by method to give each of the --jobs workers one
    assert stages == sorted(["scene", "extract", "povray", "blender"] + ["compare"] * cfg.jobs)
    (pov,) = [t for t in p.tasks if t.stage == "povray"]
    assert pov.kwargs["passes"] == ["beauty", "specular", "id"] and [p.nodes[k].pass_name for k in pov.nodes] == pov.kwargs["passes"]
    # the control: anti-aliased, the id pass (never anti-aliased) is a run of its own
    cfg_aa = _cfg(tmp_path, "--antialias")
    p_aa = plan.make_plan(cfg_aa, plan.scene_items(cfg_aa), cache.Store(cfg_aa.cache), VERSIONS, plan.code_versions())
    assert sorted((t.kwargs["passes"], t.kwargs["antialias"]) for t in p_aa.tasks if t.stage == "povray") == [
        (["beauty", "specular"], True), (["id"], False)]
    render = next(t for t in p.tasks if t.stage == "blender")
    assert render.kwargs["methods"] == ["exact", "schlick"] and len(render.nodes) == 3  # two methods and the shared AOVs
    compares = [t for t in p.tasks if t.stage == "compare"]
    items = sorted(tuple(i) for t in compares for i in t.kwargs["items"])
    assert items == sorted((m, q) for m in ("exact", "schlick") for q in plan.PASSES)
    assert sorted(k for t in compares for k in t.nodes) == sorted(k for k, n in p.nodes.items() if n.stage == "compare")
    one = plan.make_plan(_cfg(tmp_path, "--jobs", "1"), plan.scene_items(cfg), cache.Store(cfg.cache), VERSIONS,
                         plan.code_versions())
    assert [len(t.nodes) for t in one.tasks if t.stage == "compare"] == [4]  # one scene, one worker: one task
    # tasks come in dependency order (an input's task before its consumers)
    seen = set()
    for t in p.tasks:
        for a in plan.refs_in(t.kwargs):
            if a.key in p.nodes and p.nodes[a.key].needed:
                assert a.key in seen, (t.stage, p.nodes[a.key].stage)
        seen.update(t.nodes)


def test_summary_and_report_edits_keep_every_key(tmp_path, monkeypatch):
    base = _keys(tmp_path)
    codes = _codes_with_edited(monkeypatch, PIPE / "client" / "results.py", PIPE / "client" / "report.py", PIPE / "commands" / "run.py",
                               PIPE / "client" / "executor.py", PIPE / "client" / "templates" / "report.html.j2",
                               PIPE / "client" / "report_pixels.py", PIPE / "client" / "templates" / "report.js",
                               # the extension's Compare with POV-Ray: no stage runs it
                               ADDON / "blender" / "compare.py", ADDON / "blender" / "compare_job.py",
                               ADDON / "blender" / "pov_ops.py")
    assert _keys(tmp_path, VERSIONS, codes) == base


POV = {("povray", None, "beauty"), ("povray", None, "specular"), ("povray", None, "id")}
CYCLES = {("blender", "exact", None), ("blender", "schlick", None), ("aovs", None, None)}
BPY = {"scene", "extract"} | POV | CYCLES  # a .blend's build or extraction: everything made of it


@pytest.mark.parametrize("edited, changes", [
    # the gather: the extraction (and what is made of it) and the build (its quiet Blender context)
    (ADDON / "blender" / "scene_data.py", BPY),
    (PIPE / "workers" / "blender.py", CYCLES),
    (ADDON / "blender" / "render_contract.py", CYCLES),
    (ADDON / "core" / "export_pov.py", POV),
    (ADDON / "core" / "pov_mesh.py", POV),
    (PIPE / "stages" / "povray.py", POV),
    (PIPE / "workers" / "povray.py", POV),
    # the panoramic camera: its clip test is the extraction's warnings, its SDL the POV-Ray passes'
    (ADDON / "core" / "panorama.py", BPY),
    # Cycles' other panoramas as POV-Ray's mesh camera: its SDL the POV-Ray passes'; the gather reads
    # its constants alone (the panorama types and their parameters)
    (ADDON / "core" / "mesh_camera.py", POV),
    # POV-Ray's runner, and the bubblewrap checks the bpy host's sandbox shares (stages.bpy_sandbox)
    (ADDON / "core" / "povray_run.py", BPY),
    # the image writers of POV-Ray's EXR and preview live beside the comparisons' metrics
    (PIPE / "compare" / "metrics.py", POV),
    (ADDON / "core" / "compare_metrics.py", POV),  # metrics imports it whole
    (PIPE / "compare" / "prediction.py", set()),
    (PIPE / "compare" / "flipcore.c", set()),  # the comparisons' alone: read beside flip_kernel.py
    (PIPE / "compare" / "flip_setup.py", set()),
    (PIPE / "compare" / "flip_kernel.py", set()),
    (PIPE / "stages" / "compare.py", set()),
    (ADDON / "core" / "breakdown.py", set()),  # the split by object: the comparisons alone
    # the passes, the exponent's floor and the fail threshold are constants the others read; its
    # functions (the material ids) Cycles' alone (a constant's own edit: test_code_graph)
    (ADDON / "core" / "contract.py", CYCLES),
    (ADDON / "core" / "coverage.py", BPY),
    # the error palette: the material's ramp (every bpy host builds it) and the heatmaps
    (ADDON / "core" / "palette.py", BPY),
    (ADDON / "blender" / "auto_frame.py", BPY),
    (PIPE / "workers" / "scenes.py", BPY),  # the built-in scenes: their builds, and all made of them
    (ADDON / "blender" / "instances.py", {"scene", "extract"} | POV | CYCLES),
])
def test_edits_invalidate_what_they_make(tmp_path, monkeypatch, edited, changes):
    base = _keys(tmp_path)
    new = _keys(tmp_path, VERSIONS, _codes_with_edited(monkeypatch, edited))
    got = _changed(base, new)
    compares = {k for k in got if isinstance(k, tuple) and k[0] == "compare"}
    assert got - compares == changes
    # comparisons follow their inputs, and metrics.py is theirs alone
    assert compares == {k for k in base if k[0] == "compare"}


def test_blender_version_invalidates_extraction_and_renders_not_povray_code(tmp_path):
    base = _keys(tmp_path)
    new = _keys(tmp_path, {**VERSIONS, "bpy": "5.0.2", "blender": "5.0.2"})
    got = _changed(base, new)
    assert {"extract", ("blender", "exact", None), ("blender", "schlick", None)} <= got
    pov = _keys(tmp_path, {**VERSIONS, "povray": "3.8"})
    assert _changed(base, pov) - {k for k in base if k[0] == "compare"} == {
        ("povray", None, "beauty"), ("povray", None, "specular"), ("povray", None, "id")}


def test_slug_is_safe_for_hostile_names():
    for name in ("../../etc/passwd", "a/b", "x" * 1000, "名前.blend", "\x01\x02", ".hidden", ""):
        s = plan.slug(name)
        assert "/" not in s and not s.startswith(".") and len(s) <= 90 and s
    assert plan.slug("spheres") == "spheres"
    assert plan.slug("a/b") != plan.slug("a_b")


def test_stage_registry_is_what_plan_executor_and_run_read(tmp_path):
    """Every node and task of a plan takes its cache kind, task function and worker needs from its
    stages.registry entry; every entry has a code version and a plumbing object."""
    cfg = _cfg(tmp_path)
    p = plan.make_plan(cfg, plan.scene_items(cfg), cache.Store(cfg.cache), VERSIONS, plan.code_versions())
    assert {n.stage for n in p.nodes.values()} == set(registry.STAGES)
    for n in p.nodes.values():
        assert n.kind == registry.get(n.stage).kind
    for t in p.tasks:
        s = registry.get(t.stage)
        assert (t.fn, t.needs) == (s.task, s.needs) and callable(plan.task_function(t.fn))
    assert set(plan.code_versions()) == set(registry.STAGES)
    assert len({s.kind for s in registry.STAGES.values()}) == len(registry.STAGES)
    for s in registry.STAGES.values():
        assert isinstance(s.hooks(), plumbing.Plumbing), s
    # a stage no entry has: a message naming the known ones (was a bare KeyError in the executor)
    with pytest.raises(KeyError, match="no stage 'bogus' in stages.registry.*scene, extract"):
        registry.get("bogus")
