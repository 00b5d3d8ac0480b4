"""The two render stages on their own: POV-Ray jobs (errors, time limit, missing binary) and the
Blender batch (in-process and through a Blender command line, one process per batch)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from phong_approx.core import export_pov
from phong_pipeline.workers import povray

from tests.pipeline import suite, synthetic


@pytest.mark.povray
def test_povray_version():
    assert povray.povray_version().startswith("3.7")


@pytest.mark.povray
def test_povray_version_is_asked_once_per_binary(tmp_path, monkeypatch):
    import os
    import shutil

    exe = tmp_path / "bin" / "povray"
    exe.parent.mkdir()
    shutil.copy2(povray.povray_exe(), exe)
    monkeypatch.setenv("PHONG_APPROX_POVRAY", str(exe))
    memo = tmp_path / "cache"
    memo.mkdir()
    povray.povray_version.cache_clear()
    try:
        real = povray.povray_version(memo)
        assert real.startswith("3.7")
        kept = json.loads((memo / "povray-version.json").read_text())
        assert kept["version"] == real and kept["stamp"][0] == str(exe.resolve())
        # the memo is what a new process reads (its answer, not POV-Ray's, comes back)...
        (memo / "povray-version.json").write_text(json.dumps(kept | {"version": "memo"}))
        povray.povray_version.cache_clear()
        assert povray.povray_version(memo) == "memo"
        # ...until the binary changes: another mtime is asked again
        os.utime(exe, ns=(0, 10**9))
        povray.povray_version.cache_clear()
        assert povray.povray_version(memo) == real
    finally:
        povray.povray_version.cache_clear()


@pytest.mark.povray
def test_parse_error_is_reported_with_povrays_message_and_the_next_job_goes_on(tmp_path):
    data = synthetic.quad_scene()
    data["scene"] = "broken-quad"
    bad = export_pov.write_pov(data, tmp_path / "bad", "beauty", 9, 9)
    bad["pov"].write_text(bad["pov"].read_text() + "\nsphere { <0, 0, 0>, 1 pigment { rgb <1, 0, 0> \n")
    data2 = synthetic.quad_scene()
    good = export_pov.write_pov(data2, tmp_path / "good", "beauty", 9, 9)
    r_bad = povray.render(bad["ini"])
    r_good = povray.render(good["ini"])
    assert not r_bad["ok"] and r_bad["image"] is None
    assert "broken-quad" in r_bad["message"]
    assert "Parse Error" in r_bad["message"]  # POV-Ray's own words
    assert "Parse Error" in r_bad["log"].read_text()
    assert r_good["ok"] and r_good["image"].is_file()
    # a job folder can be given instead of the .ini
    assert povray.render(tmp_path / "good", pass_name="beauty")["ok"]


@pytest.mark.povray
def test_povray_job_is_confined_to_its_folder(tmp_path):
    # POV-Ray 3.7's own I/O restrictions are not enforced by Debian's build: the sandbox must be there
    assert povray.sandbox_available(), "bwrap missing or unable to create namespaces"
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.inc").write_text("#declare Secret = 1;\n")
    job = export_pov.write_pov(synthetic.quad_scene(), tmp_path / "job", "beauty", 9, 9)
    pov = job["pov"].read_text()
    job["pov"].write_text(pov + f'\n#fopen F "{outside / "written.txt"}" write\n#write (F, "x")\n#fclose F\n')
    r = povray.render(job["ini"])
    assert r["confined"]
    assert not (outside / "written.txt").exists()
    job["pov"].write_text(pov + f'\n#include "{outside / "secret.inc"}"\n')
    r = povray.render(job["ini"])
    assert r["confined"] and not r["ok"]
    assert "Cannot open include file" in r["message"]
    job["pov"].write_text(pov)  # the job itself still renders, writing inside its folder
    r = povray.render(job["ini"])
    assert r["ok"] and r["image"].parent == job["pov"].parent


def _running_in(folder) -> list:
    """Processes whose command line names ``folder`` (a POV-Ray job's sandbox binds it)."""
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and str(folder) in (d / "cmdline").read_bytes().decode(errors="replace"):
                out.append(int(d.name))
        except OSError:
            pass
    return out


@pytest.mark.povray
def test_time_limit_and_missing_job(tmp_path):
    data = synthetic.quad_scene()
    job = export_pov.write_pov(data, tmp_path, "specular", 64, 64)
    r = povray.render(job["ini"], timeout_s=0.001)
    assert not r["ok"] and "time limit" in r["message"]
    # nothing of the job is left running: neither POV-Ray nor its sandbox (bwrap's inner process
    # outlived a kill of the outer one and rendered on, orphaned, before the whole group was killed)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and _running_in(tmp_path):
        time.sleep(0.1)
    assert not _running_in(tmp_path)
    r = povray.render(tmp_path / "nothing.ini")
    assert not r["ok"] and "does not exist" in r["message"]


def test_missing_povray_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("PHONG_APPROX_POVRAY", raising=False)
    with pytest.raises(povray.PovrayMissing, match="povray not found"):
        povray.render(tmp_path / "x.ini")


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    out, _res = suite.baseline_results()  # reuses its cached scene .blend files
    d = tmp_path_factory.mktemp("stages")
    p = suite.run_script(suite.HERE / "stage_checks.py", d, out / "cache")
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_blender_batch_reports_a_bad_file_and_goes_on(stages):
    res = stages["inprocess"]
    assert [r["ok"] for r in res] == [True, False, True, True, True]
    assert "broken.blend" in res[1]["message"]
    assert sorted(stages["progress"]) == list(range(5))
    assert all(r["seconds"] > 0 for r in res if r["ok"])  # a render takes time: a zero is a timer not read


def test_blender_batch_writes_float_passes(stages):
    f = stages["files"]
    for d in ("t-exact", "t-schlick", "s-aa", "s-exact"):
        assert f[f"{d}/beauty"]["channels"] == ["R", "G", "B"] and f[f"{d}/beauty"]["float"]
        assert f[f"{d}/specular"]["channels"] == ["R", "G", "B"] and f[f"{d}/specular"]["float"]
        assert f[f"{d}/x"]["channels"] == ["X"] and f[f"{d}/x"]["shape"] == [54, 96, 1]
        assert f[f"{d}/beauty"]["shape"] == [54, 96, 3]
        assert f[f"{d}/specular"]["max"] > 0.05  # a highlight is there
        assert not f[f"{d}/leftover_multilayer"]
    assert stages["schlick_vs_exact"] > 1e-3  # the method switch changes the specular pass
    aa = stages["aa_vs_centre"]
    assert aa["max"] > 0.02 and aa["mean"] < 0.01  # edges smoothed, the rest the same


def test_blender_binary_mode_uses_one_process_per_batch(stages):
    sub = stages["subprocess"]
    assert [r["ok"] for r in sub] == [True, False, True]
    assert "broken.blend" in sub[1]["message"]
    assert sorted(stages["subprocess_progress"]) == [0, 1, 2]
    renders = [ln for ln in stages["invocations"] if "--python" in ln]
    assert len(renders) == 1 and "-b --factory-startup" in renders[0]
    assert stages["sub_vs_inprocess"] == 0.0
    assert stages["version_bpy"] == stages["version_path"]
    assert "no-such-blender" in stages["missing_blender"]
