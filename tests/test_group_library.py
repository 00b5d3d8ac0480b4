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
    # a stale group of that name is renamed aside (render_contract.rename_aside_own_names): ours is appended
    assert r["stale"] == {"built": 5, "appended": 5}
    # a folder others may write, then a file another user owns: refused (never loaded), built instead
    assert r["shared_folder"] == {"built": 6, "appended": 5, "refused": 1}, r["shared_folder"]
    assert r["foreign_file"]["refused"] == 2 and r["foreign_file"]["built"] == 7, r["foreign_file"]
    assert r["foreign_file"]["appended"] == 6  # the positive control: the other, trusted file loads
    for k, worst in r["diff"].items():
        assert worst <= 1e-7, (k, worst)  # Cycles' run-to-run noise at most
    assert r["control"] > 1e-3  # the check can fail: another method's pass is far off


def test_host_folder_is_private_and_sweeps_dead_processes_scratch_only(tmp_path, monkeypatch):
    from phong_approx.core import private
    from phong_pipeline import stages

    monkeypatch.setattr(stages, "scratch_root", lambda: str(tmp_path))
    dead = subprocess.Popen(["true"])
    dead.wait()
    for name in (private.tagged(bpy_host.GROUPS_PREFIX, dead.pid), private.tagged("pa-povray-", dead.pid) + "abc",
                 private.tagged("pa-scene-", dead.pid) + "x"):
        (tmp_path / name).mkdir()  # a killed run's scratch: removed
    live = [private.tagged(bpy_host.GROUPS_PREFIX, os.getppid()), private.tagged("pa-povray-", os.getppid()) + "y"]
    # ... a live process', a dead one's named without its PID namespace (an older version's, or
    # from a namespace where the pid means another process): kept
    live += [f"pa-povray-{dead.pid}-abc", f"pa-scene-{dead.pid}n{private.pid_namespace() + 1}-x"]
    for name in live:
        (tmp_path / name).mkdir()
    (tmp_path / "pa-compare-x").mkdir()  # no pid: not ours to judge
    theirs = tmp_path / (private.tagged("pa-data-", dead.pid) + "z")  # another user's, of a dead pid: left alone
    theirs.mkdir()
    os.chown(theirs, 65534, 65534)
    target = tmp_path / "victim"
    target.mkdir()
    link = private.tagged("pa-blender-", dead.pid) + "l"
    (tmp_path / link).symlink_to(target)  # a symlink: never followed
    (tmp_path / "sem.mp-stale").write_bytes(b"\0" * 32)  # a killed worker's semaphore: mapped by no one
    path = bpy_host.group_library()
    name = os.path.basename(path)
    assert name.startswith(private.tagged(bpy_host.GROUPS_PREFIX)) and len(name) > len(
        private.tagged(bpy_host.GROUPS_PREFIX))  # unpredictable
    assert os.stat(path).st_mode & 0o777 == 0o700
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([*live, name, "pa-compare-x", theirs.name, "victim", link]), left
    assert target.is_dir()


def test_private_check_refuses_what_others_could_have_written(tmp_path):
    from phong_approx.core import private

    d = tmp_path / "lib"
    d.mkdir(mode=0o700)
    f = d / "x.blend"
    f.write_bytes(b"x")
    assert private.why_untrusted(d, private=True) is None and private.why_untrusted(f) is None
    os.chmod(d, 0o755)
    assert "mode 755" in private.why_untrusted(d, private=True)
    os.chmod(f, 0o666)
    assert "mode 666" in private.why_untrusted(f)
    os.chmod(f, 0o644)
    os.chown(f, 65534, 65534)
    assert "belongs to user 65534" in private.why_untrusted(f)
    (tmp_path / "link").symlink_to(d)
    assert "symbolic link" in private.why_untrusted(tmp_path / "link", private=True)


def test_a_files_own_copies_of_our_groups_and_world_are_never_used(tmp_path):
    """A .blend shipping the comparison's groups under their names and digests with the exact
    highlight scaled by 1.5 inside, and a "Phong Approx black" world that emits white, renders as
    the clean file does; the positive control (the guard off) shows both taking effect."""
    out, _res = suite.baseline_results()
    p = suite.run_script(suite.HERE / "tampered_groups_check.py", tmp_path, out / "cache", timeout=600)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert all(v == 0.0 for v in r["tampered"].values()), r["tampered"]
    assert r["control"]["exact/specular"] > 0.1 and r["control"]["exact/beauty"] > 0.1, r["control"]
    assert r["combined_background"] == {"clean": 0.0, "tampered": 0.0, "control": 1.0}
    assert "Phong Approx Specular: exact" in r["moved"] and "Phong Approx black" in r["moved"]
    assert any(m.startswith("Phong Approx Specular Set: ") for m in r["moved"]), r["moved"]
