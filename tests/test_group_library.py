"""Compare groups built once per process and appended into later files (comparison.use_group_library,
the bpy host's folder of them): the same pixels, fewer builds, and no folder left behind."""

from __future__ import annotations

import json
import os
import subprocess

from phong_pipeline.stages import bpy_host

from tests.pipeline import suite


def test_appended_groups_render_the_built_groups_pixels(tmp_path):
    out, _res = suite.baseline_results()  # reuses its cached scene .blend files
    p = suite.run_script(suite.HERE / "group_library_checks.py", tmp_path, out / "cache", timeout=600)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["off"] == {"built": 3, "appended": 0}  # no library: every file builds its group
    # on: one build per light count (spheres and torus have one light, two-lights two), then appends
    assert r["on"] == {"built": 5, "appended": 1}
    assert r["on_again"] == {"built": 5, "appended": 4}
    assert len([f for f in r["library_files"] if f.endswith(".blend")]) == 2
    assert r["stale"] == {"built": 6, "appended": 4}  # a stale group of that name is rebuilt, not doubled
    for k, worst in r["diff"].items():
        assert worst <= 1e-7, (k, worst)  # Cycles' run-to-run noise at most
    assert r["control"] > 1e-3  # the check can fail: another method's pass is far off


def test_host_folder_sweeps_dead_hosts_folders_only(tmp_path, monkeypatch):
    from phong_pipeline import stages

    monkeypatch.setattr(stages, "scratch_root", lambda: str(tmp_path))
    dead = subprocess.Popen(["true"])
    dead.wait()
    (tmp_path / f"{bpy_host.GROUPS_PREFIX}{dead.pid}").mkdir()
    (tmp_path / f"{bpy_host.GROUPS_PREFIX}{os.getppid()}").mkdir()  # a live process' folder
    (tmp_path / "pa-compare-x").mkdir()  # not a group folder
    path = bpy_host.group_library()
    assert path == str(tmp_path / f"{bpy_host.GROUPS_PREFIX}{os.getpid()}") and os.path.isdir(path)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([f"{bpy_host.GROUPS_PREFIX}{os.getppid()}", f"{bpy_host.GROUPS_PREFIX}{os.getpid()}",
                           "pa-compare-x"])
