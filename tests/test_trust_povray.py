"""POV-Ray's confinement and limits, and the bpy host's memory limit (docs/security.md).
Real bubblewrap, real POV-Ray, real Blender, real Dask workers.

* root inside the sandbox has no capabilities (CapEff 0); the control, the same sandbox without
  ``--cap-drop ALL``, keeps them;
* without bubblewrap ``phong-approx run`` exits 2 naming it; ``--allow-unconfined`` warns and marks
  the run unconfined in results.json and the report; a worker without bubblewrap reports it itself
  and gets no POV-Ray or Blender task unless the run allows it;
* inside the sandbox the environment is its own (``--clearenv``: none of the worker's variables)
  and /tmp holds at most ``TMP_BYTES``; the controls, the same sandbox without ``--clearenv`` or
  ``--size``, hand the worker's variables in and let /tmp grow;
* POV-Ray's memory and CPU-time limits, and the bpy host's memory limit, end a job with a message
  naming the limit and the option that raises it; the controls run the same way within the limits.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from phong_approx.core import export_pov, povray_run
from phong_pipeline.stages import TaskFailed, bpy_host, worker_limits

from tests.pipeline import synthetic
from tests.run.cli import dask_run as run
from tests.run.cluster import Cluster

REPO = Path(__file__).resolve().parents[1]
SMALL = ["--scenes", "spheres", "--methods", "exact", "--resolution", "24x16", "--quiet", "--jobs", "1"]


def cap_eff(args: list[str]) -> int:
    p = subprocess.run([*args, "/usr/bin/grep", "CapEff", "/proc/self/status"], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 0, p.stderr
    return int(p.stdout.split()[1], 16)


@pytest.mark.povray
def test_no_capabilities_inside_the_sandbox(tmp_path):
    assert os.geteuid() == 0, "the control needs root: bwrap keeps root's capabilities"
    args = povray_run.sandbox_prefix(tmp_path, "/usr/bin/grep")  # the bwrap command a job runs under
    assert args[-2:] == ["--cap-drop", "ALL"]
    assert cap_eff(args) == 0
    assert cap_eff(args[:-2]) != 0  # control: without --cap-drop, root keeps its capabilities inside


def no_bwrap_path(tmp_path) -> str:
    """A PATH with POV-Ray and prlimit but no bubblewrap (as on a machine without it)."""
    d = tmp_path / "bin"
    d.mkdir()
    for tool in ("povray", "prlimit"):
        (d / tool).symlink_to(shutil.which(tool))
    assert shutil.which("bwrap", path=str(d)) is None
    return str(d)


@pytest.mark.povray
def test_without_bubblewrap_exit_2_unless_allowed(tmp_path):
    env = {"PATH": no_bwrap_path(tmp_path)}
    p = run([*SMALL, "--out", str(tmp_path / "refused")], env=env, timeout=300)
    assert p.returncode == 2 and "bubblewrap" in p.stderr and "--allow-unconfined" in p.stderr, p.stderr[-2000:]
    assert not (tmp_path / "refused" / "results.json").exists()
    out = tmp_path / "allowed"
    p = run([*SMALL, "--out", str(out), "--allow-unconfined"], env=env, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    assert "warning: --allow-unconfined: POV-Ray runs unconfined" in p.stderr
    res = json.loads((out / "results.json").read_text())
    assert res["confinement"] == {"povray": "unconfined", "unconfined": ["spheres/beauty", "spheres/specular"]}
    html = (out / "report" / "index.html").read_text()
    assert 'id="unconfined"' in html and "none (unconfined)" in html
    # control: the same run with bubblewrap is confined, and says so
    out = tmp_path / "confined"
    p = run([*SMALL, "--out", str(out)], timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    assert res["confinement"] == {"povray": "bubblewrap", "unconfined": []}
    assert 'id="unconfined"' not in (out / "report" / "index.html").read_text()


@pytest.mark.povray
def test_a_worker_without_bubblewrap_reports_it_and_gets_no_povray_task(tmp_path):
    c = Cluster(tmp_path)
    try:
        c.start_scheduler()
        c.start_worker("nobwrap", env=dict(os.environ, PATH=no_bwrap_path(tmp_path)))
        c.wait_workers(1)
        out = tmp_path / "out"
        p = run([*SMALL, "--out", str(out), "--scheduler", c.address], timeout=600)
        assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
        res = json.loads((out / "results.json").read_text())
        assert res["provenance"]["cluster"]["abilities"][next(iter(res["provenance"]["cluster"]["abilities"]))][
            "confined"] is False  # recorded by the worker itself
        msgs = {r["message"] for r in res["records"]}
        # its scenes are built in the bpy host, which it cannot confine either: nothing reaches POV-Ray
        assert any("cannot confine the bpy host" in m and "--allow-unconfined" in m for m in msgs), msgs
        out = tmp_path / "allowed"
        p = run([*SMALL, "--out", str(out), "--scheduler", c.address, "--allow-unconfined"], timeout=600)
        assert p.returncode == 0, p.stderr[-3000:]
        assert "warning: --allow-unconfined" in p.stderr
        assert json.loads((out / "results.json").read_text())["confinement"]["povray"] == "unconfined"
    finally:
        c.stop()


@pytest.mark.povray
def test_confined_write_outside_fails_and_unconfined_succeeds(tmp_path):
    """The sandbox's positive control: the same job, run without bubblewrap, does write outside."""
    outside = tmp_path / "outside"
    outside.mkdir()
    job = export_pov.write_pov(synthetic.quad_scene(), tmp_path / "job", "beauty", 9, 9)
    job["pov"].write_text(job["pov"].read_text() + f'\n#fopen F "{outside / "written.txt"}" write\n'
                          '#write (F, "x")\n#fclose F\n')
    r = povray_run.render(job["ini"])
    assert r["confined"] and not (outside / "written.txt").exists()
    exe = povray_run.find_povray()
    argv = povray_run.job_command(Path(job["ini"]).parent, exe, Path(job["ini"]).name, confined=False)
    p = subprocess.run(argv, cwd=Path(job["ini"]).parent, env=dict(os.environ, HOME=str(Path(job["ini"]).parent)),
                       capture_output=True, timeout=120)
    assert p.returncode == 0 and (outside / "written.txt").read_text() == "x"


@pytest.mark.povray
def test_povray_memory_limit_is_a_message(tmp_path):
    small = export_pov.write_pov(synthetic.quad_scene(), tmp_path / "small", "beauty", 9, 9)
    big = export_pov.write_pov(synthetic.quad_scene(), tmp_path / "big", "beauty", 1500, 1500)
    lim = {"memory_bytes": 80 << 20, "raise_with": worker_limits.RAISE_WITH}
    assert povray_run.render(small["ini"], 120, **lim)["ok"]  # control: a job within the limit renders
    r = povray_run.render(big["ini"], 120, **lim)
    assert not r["ok"] and "memory limit of 0.078125 GB" in r["message"] and "--memory-limit" in r["message"], r
    assert povray_run.render(big["ini"], 120, raise_with=worker_limits.RAISE_WITH)["ok"]  # control: the default limit


@pytest.mark.povray
def test_povray_cpu_limit_is_a_message(tmp_path):
    job = export_pov.write_pov(synthetic.quad_scene(), tmp_path / "job", "beauty", 9, 9)
    loop = "\n#declare I = 0;\n#while (I < 1e9)\n  #declare I = I + 1;\n#end\n"  # parses for minutes
    job["pov"].write_text(job["pov"].read_text() + loop)
    r = povray_run.render(job["ini"], 600, cpu_s=1, raise_with=worker_limits.RAISE_WITH)
    assert not r["ok"] and "CPU-time limit of 1 s" in r["message"] and "--timeout" in r["message"], r["message"]
    assert r["seconds"] < 590  # ended by the CPU limit, not the wall-clock one (600 s)


HEAVY = """
import sys, bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16)
bpy.context.object.modifiers.new("subdiv", "SUBSURF").render_levels = int(sys.argv[2])
bpy.ops.object.light_add(type="POINT", location=(4, -4, 6))
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[1])
"""


@pytest.fixture
def host_limit():
    keep = dict(worker_limits.LIMITS)
    yield worker_limits.LIMITS
    bpy_host.shutdown()
    worker_limits.LIMITS.update(keep)


@pytest.mark.blender
def test_bpy_host_memory_limit_is_a_message(tmp_path, host_limit):
    files = {}
    job = Path(bpy_host.workdir())  # the confined host sees its job folder only
    for name, levels in (("heavy", 9), ("light", 2)):  # level 9: a 520 MB face table, gigabytes in all
        files[name] = job / f"{name}.blend"
        subprocess.run([str(REPO / ".venv/bin/python"), "-c", HEAVY, str(files[name]), str(levels)], check=True,
                       capture_output=True, timeout=300)
    host_limit["memory_bytes"] = int(1.5 * 2**30)

    def extract(name):
        out = job / f"out-{name}"
        out.mkdir()
        return bpy_host.call("extract", {"blend": str(files[name]), "out_dir": str(out), "source": name,
                                         "auto_camera": True, "aspect": None}, f"reading {name}")

    assert "warnings" in extract("light")  # control: a file within the limit is read
    with pytest.raises(TaskFailed) as e:
        extract("heavy")
    assert "memory limit is 1.5 GB" in str(e.value) and "--memory-limit" in str(e.value), str(e.value)


def _without(args: list[str], option: str, n: int) -> list[str]:
    """``args`` without each ``option`` and the ``n`` values after it (the control's sandbox)."""
    out, i = [], 0
    while i < len(args):
        if args[i] == option:
            i += 1 + n
            continue
        out.append(args[i])
        i += 1
    return out


@pytest.mark.povray
def test_the_sandbox_has_an_environment_of_its_own(tmp_path):
    args = povray_run.sandbox_prefix(tmp_path, "/usr/bin/env")
    env = dict(os.environ, PA_WORKER_SECRET="token-123", POVINI="/elsewhere/povray.ini")
    inside = subprocess.run([*args, "/usr/bin/env"], env=env, capture_output=True, text=True, timeout=60)
    assert inside.returncode == 0, inside.stderr
    seen = dict(ln.split("=", 1) for ln in inside.stdout.splitlines())
    # (PWD: bubblewrap's own, from --chdir)
    assert seen == {**povray_run.SANDBOX_ENV, "HOME": str(tmp_path), "PWD": str(tmp_path)}, seen
    # control: the same sandbox without --clearenv and its --setenv hands the worker's environment in
    control = _without(_without(args, "--clearenv", 0), "--setenv", 2)
    leaked = subprocess.run([*control, "/usr/bin/env"], env=env, capture_output=True, text=True, timeout=60)
    assert "PA_WORKER_SECRET=token-123" in leaked.stdout and "POVINI=" in leaked.stdout


@pytest.mark.povray
def test_the_sandbox_tmp_is_capped(tmp_path):
    assert povray_run.bwrap_has_size(), "this machine's bubblewrap (0.8 on) caps a tmpfs"
    args = povray_run.sandbox_prefix(tmp_path, "/usr/bin/dd")
    mib = (povray_run.TMP_BYTES >> 20) + 16
    fill = ["/usr/bin/dd", "if=/dev/zero", "of=/tmp/fill", "bs=1M", f"count={mib}"]
    p = subprocess.run([*args, *fill], capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "No space left" in p.stderr, p.stderr
    # control: without --size, the same /tmp takes it all
    c = subprocess.run([*_without(args, "--size", 1), *fill], capture_output=True, text=True, timeout=120)
    assert c.returncode == 0 and f"{mib << 20} bytes" in c.stderr, c.stderr
