"""`phong-approx run` under bad input and bad conditions: one bad member costs only itself.

Real runs (bpy, povray, the embedded Dask cluster) at tiny sizes. Faults are real: a truncated
.blend, a bpy process that dies of SIGSEGV while extracting (tests/run/inject.py), a Blender binary
that segfaults on one job, a full disk (a tmpfs), two runs at once on one folder.
"""

from __future__ import annotations

import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from tests.pipeline import suite
from tests.run.cli import EXE, REPO, results, run, run_env
from tests.run.records import differences, records

RES = "40x30"


@pytest.fixture(scope="module")
def user_blend(tmp_path_factory):
    d = tmp_path_factory.mktemp("user")
    p = d / "good.blend"
    suite.run_script(REPO / "tests" / "pipeline" / "make_user_blend.py", p)
    return p


def _by(out):
    return {(x["scene"], x["method"], x["pass"]): x for x in results(out)["records"]}


def test_bad_members_cost_only_themselves(tmp_path, user_blend):
    trunc = tmp_path / "truncated.blend"
    trunc.write_bytes(user_blend.read_bytes()[:4096])  # a broken download: header, then nothing
    crash = tmp_path / "crashme.blend"
    shutil.copy(user_blend, crash)
    marker = tmp_path / "crashes.log"
    out = tmp_path / "out"
    env = run_env(tmp_path, crash="crashme")
    env["PHONG_APPROX_TEST_CRASH_LOG"] = str(marker)
    p = run(["--scenes", "spheres", "--blend", str(user_blend), str(trunc), str(crash), "--methods", "exact",
             "schlick", "--resolution", RES, "--quiet", "--out", str(out)], env=env)
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    assert "Traceback" not in p.stderr
    r = results(out)
    scenes = {s["name"]: s for s in r["scenes"]}
    assert scenes["truncated.blend"]["error"] and str(trunc) in scenes["truncated.blend"]["error"]
    assert "Blender crashed (signal 11) while reading" in scenes["crashme.blend"]["error"]
    assert str(crash) in scenes["crashme.blend"]["error"]
    # the crash happened once: no retry on other workers (the worker itself did not die)
    assert len(marker.read_text().splitlines()) == 1
    by = _by(out)
    for s in ("spheres", "good.blend"):
        for m in ("exact", "schlick"):
            for ps in ("beauty", "specular"):
                assert by[(s, m, ps)]["status"] == "ok" and by[(s, m, ps)]["mean_abs"] is not None
    for s in ("truncated.blend", "crashme.blend"):
        assert all(by[(s, m, ps)]["status"] == "error" for m in ("exact", "schlick") for ps in ("beauty", "specular"))
    assert r["baseline"]["rows"] and not r["baseline_ok"]
    html = (out / "report" / "index.html").read_text()
    assert "Blender crashed (signal 11)" in html and "truncated.blend" in html
    # warnings of the good file (its node-fed roughness) reach results.json
    assert any("'Blue'" in w and "Roughness" in w for w in scenes["good.blend"]["warnings"])


def test_unwritable_out_and_cache_exit_2(tmp_path):
    f = tmp_path / "a-file"
    f.write_text("x")
    p = run(["--scenes", "spheres", "--out", str(f / "out")])
    assert p.returncode == 2 and "--out" in p.stderr and str(f / "out") in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    p = run(["--scenes", "spheres", "--out", str(tmp_path / "o"), "--cache", str(f / "c")])
    assert p.returncode == 2 and "--cache" in p.stderr and str(f / "c") in p.stderr, p.stderr


def _entries_complete(cache: Path) -> list:
    """Cache folders that are not whole entries (no manifest) or leftover temporary folders."""
    bad = []
    for kind in cache.iterdir() if cache.is_dir() else []:
        for d in kind.glob("*/*"):
            if d.name.endswith(".tmp") or not (d / "manifest.json").is_file():
                bad.append(d)
    return bad


def test_disk_full_mid_run_then_resume(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(disk)], capture_output=True, text=True)
    # never a skip: a machine where this cannot run is one where the guarantee is not tested
    assert m.returncode == 0, f"cannot mount a 3 MB tmpfs for the full-disk test (run the tests as root): {m.stderr}"
    try:
        args = ["--scenes", "spheres", "--methods", "exact", "schlick", "--resolution", RES, "--quiet",
                "--out", str(disk / "out")]
        p = run(args)
        assert p.returncode == 1, p.stdout[-2000:] + p.stderr[-2000:]
        assert "no space left on the device" in p.stderr and "Traceback" not in p.stderr
        assert "run the same command again" in p.stderr
        assert not _entries_complete(disk / "out" / "cache")
        assert not (disk / "out" / "results.json").exists()
        subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
        p = run(args)
        assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
        clean = tmp_path / "clean"
        p = run([*args[:-1], str(clean)])
        assert p.returncode == 0
        assert not differences(records(disk / "out"), records(clean))
    finally:
        subprocess.run(["umount", "-l", str(disk)])


def test_two_runs_at_once_on_one_folder(tmp_path):
    out = tmp_path / "out"
    args = ["--scenes", "spheres", "torus", "--methods", "exact", "paper-quadratic", "--resolution", RES,
            "--quiet", "--out", str(out), "--jobs", "1"]
    log = tmp_path / "stores.log"
    env = run_env(tmp_path, store_log=str(log))
    procs = [subprocess.Popen([str(EXE), "run", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env, cwd=REPO) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (o, e) in zip(procs, outs, strict=True):
        assert p.returncode == 0, o[-2000:] + e[-2000:]
    assert not _entries_complete(out / "cache")
    events: dict = {}
    for line in log.read_text().splitlines():
        pid, t, kind, key, how = line.split()
        events.setdefault(int(pid), []).append((float(t), kind, key, how))
    assert sorted(events) == sorted(p.pid for p in procs), events.keys()  # both runs stored entries
    (a, b) = events.values()
    # they overlapped: each stored an entry before the other stored its last
    assert min(t for t, *_ in a) < max(t for t, *_ in b) and min(t for t, *_ in b) < max(t for t, *_ in a)
    stored = {(k, key) for ev in (a, b) for _t, k, key, _h in ev}
    assert all((out / "cache" / k).is_dir() for k, _ in stored)
    clean = tmp_path / "clean"
    assert run([*args[:-3], str(clean)]).returncode == 0
    assert not differences(records(out), records(clean))


def test_blender_binary_that_dies_costs_one_scene(tmp_path):
    """--blender PATH: Blender segfaults rendering one scene; that scene fails, the other is complete."""
    shim = tmp_path / "blender"
    log = tmp_path / "invocations.log"
    shim.write_text(f"#!/bin/sh\nexec {sys.executable} {REPO / 'tests' / 'pipeline' / 'bpy_as_blender.py'} \"$@\"\n")
    shim.chmod(shim.stat().st_mode | stat.S_IEXEC)
    env = run_env(tmp_path)
    env.update(PA_BLENDER_LOG=str(log), PA_BLENDER_CRASH_ONCE=str(tmp_path / "crashed"))
    # unconfined: the shim runs the tests' bpy_as_blender.py and writes their logs, which its sandbox hides
    env["PHONG_APPROX_CONTROL_UNCONFINED_BPY"] = "1"
    out = tmp_path / "out"
    p = run(["--scenes", "spheres", "torus", "--methods", "exact", "schlick", "--resolution", RES,
             "--quiet", "--out", str(out), "--blender", str(shim), "--jobs", "1"], env=env)
    assert p.returncode == 1, p.stdout[-2000:] + p.stderr[-2000:]
    assert (tmp_path / "crashed").is_file()  # the crash happened
    by = _by(out)
    state = {s: {by[(s, m, ps)]["status"] for m in ("exact", "schlick") for ps in ("beauty", "specular")}
             for s in ("spheres", "torus")}
    assert sorted(state.values(), key=sorted) == [{"error"}, {"ok"}], state
    bad = next(s for s, v in state.items() if v == {"error"})
    msgs = {by[(bad, m, ps)]["message"] for m in ("exact", "schlick") for ps in ("beauty", "specular")}
    assert all("crashed (signal 11)" in m and repr(bad) in m for m in msgs), msgs
    rows = [r for r in results(out)["baseline"]["rows"] if r["scene"] != bad]
    assert rows and all(r["ok"] for r in rows)
