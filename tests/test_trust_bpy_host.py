"""The bpy host runs in bubblewrap (docs/security.md): a .blend cannot reach outside its job folder.
Real bubblewrap, real bpy.

* a hostile file (tests/pipeline/make_reader_blend.py: a geometry-nodes Import OBJ node aimed at a
  file in another folder) opened and evaluated by plain bpy inside the host's sandbox
  (``bpy_host.host_command``) leaves that file's access time at 1970; the positive control, the
  same command unconfined, reads it;
* inside the sandbox: no file of ``$HOME``, of the folder the run started in or of the user's other
  folders, no writes outside the job folder, no network (a server on the machine's loopback
  cannot be reached), no other process, only the job folder in ``/dev/shm``; the control,
  unconfined, sees, writes and reaches them all;
* the pipeline's own host (``bpy_host.call``) is that sandbox: its process has network, PID and
  mount namespaces of its own and sees the job folder but not the test's; a crash in it is still
  "Blender crashed (signal 11)"; the control (``bpy_sandbox.CONTROL_ENV``) shares ours;
* the host outlives the task thread that started it, and ends when its worker is killed; the job
  folder goes when the worker ends normally (the control, ``os._exit``, leaves it for the sweep);
* ``--allow-external-paths``: outside files readable, still nothing writable and no network;
* a ``--blender`` binary runs in the same sandbox with the memory and CPU-time limits (the control,
  unconfined, shares our network namespace), and its crash is still "crashed (signal 11)";
* what confinement costs at start-up (printed: ``-s`` shows it).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from phong_pipeline.stages import TaskFailed, bpy_host, bpy_sandbox, worker_limits

from tests.pipeline import suite

TIERS = {"blender", "povray"}  # bpy, in bubblewrap (tests/tiers.py counts bwrap as POV-Ray's)
PY = [sys.executable, "-P", "-c"]
OPEN = """import sys, bpy
bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
bpy.context.evaluated_depsgraph_get()
print("opened")
"""

@pytest.fixture
def host():
    """The worker's host state, restored (and the host stopped, its job folder removed) afterwards."""
    keep = dict(worker_limits.LIMITS)
    yield worker_limits.LIMITS
    bpy_host.shutdown()
    worker_limits.LIMITS.update(keep)


def sandboxed(argv: list[str], confined: bool, env: dict | None = None, timeout=300) -> subprocess.CompletedProcess:
    """``argv`` in the bpy host's own sandbox (its command line, prlimit and environment), or unconfined."""
    e = bpy_host.host_env(False)
    e.update(env or {})
    cmd = bpy_host.host_command(e, worker_limits.LIMITS["memory_bytes"], False, confined, argv)
    return subprocess.run(cmd, env=e, capture_output=True, text=True, timeout=timeout, cwd=bpy_host.workdir())


@pytest.mark.parametrize("confined", [True, False])
def test_a_hostile_file_reads_no_file_outside_the_job(tmp_path, host, confined):
    target = tmp_path / "outside" / "secret.obj"
    target.parent.mkdir()
    target.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n")
    made = tmp_path / "file" / "hostile.blend"
    made.parent.mkdir()
    suite.run_script(suite.HERE / "make_reader_blend.py", "import_obj", made, target)
    blend = shutil.copy(made, bpy_host.workdir())  # the working copy, in the job folder
    os.utime(target, (0, target.stat().st_mtime))  # 1970: relatime moves it on any read
    p = sandboxed([*PY, OPEN, blend], confined, env=suite.child_env())
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    if confined:
        assert target.stat().st_atime == 0  # not read
    else:  # the control: plain bpy outside the sandbox reads the OBJ on open
        assert target.stat().st_atime > 0


PROBE = """import json, os, socket, sys
home, user, cwd_file, port = sys.argv[1:5]
seen = {"home": os.path.exists(home), "user": os.path.exists(user), "cwd": os.path.exists(cwd_file)}
try:
    open(os.path.join(os.path.dirname(user), "written"), "w").write("x")
    seen["wrote"] = True
except OSError:
    seen["wrote"] = False
try:
    socket.create_connection(("127.0.0.1", int(port)), timeout=5).close()
    seen["net"] = True
except OSError:
    seen["net"] = False
seen["pids"] = sorted(int(p) for p in os.listdir("/proc") if p.isdigit())
seen["shm"] = sorted(os.listdir("/dev/shm"))
seen["safe_path"] = bool(sys.flags.safe_path)
seen["env"] = sorted(os.environ)
print(json.dumps(seen))
"""


@pytest.mark.parametrize("confined", [True, False])
def test_the_confined_host_sees_no_home_no_network_no_other_process(tmp_path, host, monkeypatch, confined):
    home, user, cwd = tmp_path / "home", tmp_path / "documents", tmp_path / "download"
    for d in (home, user, cwd):
        d.mkdir()
    (home / ".netrc").write_text("machine example.org password hunter2\n")
    (user / "thesis.txt").write_text("mine\n")
    (cwd / "json.py").write_text("raise SystemExit('planted')\n")
    monkeypatch.setenv("HOME", str(home))  # the worker's $HOME
    monkeypatch.setenv("PA_WORKER_SECRET", "token-123")
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    accept = threading.Thread(target=lambda: server.accept(), daemon=True)
    accept.start()
    try:
        p = sandboxed([*PY, PROBE, str(home / ".netrc"), str(user / "thesis.txt"), str(cwd / "json.py"), str(port)],
                      confined)
    finally:
        server.close()
    assert p.returncode == 0, p.stderr[-3000:]
    seen = json.loads(p.stdout.strip().splitlines()[-1])
    assert seen["safe_path"]
    if confined:
        assert not (seen["home"] or seen["user"] or seen["cwd"] or seen["wrote"] or seen["net"]), seen
        assert not (user / "written").exists()
        assert seen["pids"] == [1, 2], seen["pids"]  # bubblewrap's init and the probe: nothing of ours
        assert seen["shm"] == [Path(bpy_host.workdir()).name] or not bpy_host.workdir().startswith("/dev/shm/")
        assert "PA_WORKER_SECRET" not in seen["env"] and "HOME" in seen["env"]
    else:  # the control: unconfined, the same probe reaches all of it
        assert seen["home"] and seen["user"] and seen["cwd"] and seen["wrote"] and seen["net"], seen
        assert (user / "written").read_text() == "x" and os.getpid() in seen["pids"]
        assert "PA_WORKER_SECRET" in seen["env"]


def _host_process(bwrap_pid: int) -> int:
    """The host's Python inside the sandbox started as ``bwrap_pid`` (its session's python)."""
    for _ in range(100):
        for p in Path("/proc").iterdir():
            try:
                if p.name.isdigit() and os.getsid(int(p.name)) == bwrap_pid and \
                        b"phong_pipeline.stages.bpy_host" in (p / "cmdline").read_bytes() and \
                        not (p / "exe").resolve().name.startswith("bwrap"):
                    return int(p.name)
            except OSError:
                continue
        time.sleep(0.1)
    raise AssertionError("no host process")


def _build(tmp: Path) -> str:
    blend = str(Path(bpy_host.workdir()) / "spheres.blend")
    bpy_host.call("build", {"name": "spheres", "blend": blend}, "building spheres")
    return blend


@pytest.mark.parametrize("confined", [True, False])
def test_the_pipelines_host_is_confined(tmp_path, host, monkeypatch, confined):
    if not confined:
        monkeypatch.setenv(bpy_sandbox.CONTROL_ENV, "1")
    assert Path(_build(tmp_path)).is_file()
    proc = bpy_host.host_process()
    inner = _host_process(proc.pid)
    ours = {k: os.readlink(f"/proc/self/ns/{k}") for k in ("net", "pid", "mnt")}
    theirs = {k: os.readlink(f"/proc/{inner}/ns/{k}") for k in ("net", "pid", "mnt")}
    root = Path(f"/proc/{inner}/root")
    if confined:
        assert all(theirs[k] != ours[k] for k in ours), (ours, theirs)
        assert (root / bpy_host.workdir().lstrip("/")).is_dir() and not (root / str(tmp_path).lstrip("/")).exists()
        assert Path(proc.args[0]).name == "prlimit" and any(Path(a).name == "bwrap" for a in proc.args)
    else:  # the control: the unconfined host shares our namespaces and sees the test's folder
        assert theirs == ours and (root / str(tmp_path).lstrip("/")).is_dir()


def test_a_crash_in_the_confined_host_is_a_crash(tmp_path, host):
    """bubblewrap exits 128 + the signal that ended the host: still "crashed (signal 11)"."""
    blend = _build(tmp_path)
    inner = _host_process(bpy_host.host_process().pid)
    out = str(Path(bpy_host.workdir()) / "out")
    err = {}

    def extract():
        try:
            bpy_host.call("extract", {"blend": blend, "out_dir": out, "source": "spheres", "auto_camera": True,
                                      "aspect": None}, "reading spheres")
        except TaskFailed as e:
            err["message"] = str(e)

    t = threading.Thread(target=extract)
    t.start()
    time.sleep(0.3)  # the request is on its way: the host dies while serving it
    os.kill(inner, signal.SIGSEGV)
    t.join(120)
    assert "Blender crashed (signal 11) while reading spheres" in err.get("message", ""), err


def test_what_confinement_costs_at_start_up(host):
    """The host's start-up (Python, then ``import bpy``) confined and not: printed, and bounded."""
    took = {}
    for confined in (True, False, True, False):
        t0 = time.perf_counter()
        p = sandboxed([*PY, "import bpy"], confined)
        assert p.returncode == 0, p.stderr[-2000:]
        took.setdefault(confined, []).append(time.perf_counter() - t0)
    cost = min(took[True]) - min(took[False])
    print(f"bpy host start-up: confined {min(took[True]):.2f} s, unconfined {min(took[False]):.2f} s "
          f"(bubblewrap: {cost:+.2f} s)")
    assert cost < 1.0, took  # a sandbox costs a fraction of a second, not Blender's start-up again


def test_the_host_outlives_the_thread_that_started_it(tmp_path, host):
    """A worker starts its host from a task's thread, which ends with its task: the next request
    (from another thread) is served by the same host."""
    t = threading.Thread(target=_build, args=(tmp_path,))
    t.start()
    t.join()
    first = bpy_host.host_process()
    time.sleep(1.0)
    assert first.poll() is None
    _build(tmp_path)
    assert bpy_host.host_process() is first


KILLED_WORKER = """import sys, time
from pathlib import Path
from phong_pipeline.stages import bpy_host
blend = str(Path(bpy_host.workdir()) / "s.blend")
bpy_host.call("build", {"name": "spheres", "blend": blend}, "building")
print(bpy_host.host_process().pid, flush=True)
time.sleep(600)
"""


def test_a_killed_worker_leaves_no_host(tmp_path):
    """The worker dies (SIGKILL): its confined host sees its stdin hang up and ends."""
    w = subprocess.Popen([*PY, KILLED_WORKER], stdout=subprocess.PIPE, text=True, env=suite.child_env())
    try:
        bwrap = int(w.stdout.readline())
        inner = _host_process(bwrap)
    finally:
        w.kill()
        w.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and Path(f"/proc/{inner}").exists():
        time.sleep(0.1)
    assert not Path(f"/proc/{inner}").exists() or "Z" in Path(f"/proc/{inner}/stat").read_text().split()[2]


def test_allowed_external_paths_are_readable_but_nothing_is_writable(tmp_path, host):
    """``--allow-external-paths``: the confined host sees the file system read-only (the outside
    files the user allowed), still writes only its job folder and has no network."""
    user = tmp_path / "documents"
    user.mkdir()
    (user / "wood.png").write_bytes(b"an outside texture")
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    try:
        e = bpy_host.host_env(True)
        cmd = bpy_host.host_command(e, None, True, True, [*PY, PROBE, "/nonexistent", str(user / "wood.png"),
                                                          "/nonexistent", str(port)])
        p = subprocess.run(cmd, env=e, capture_output=True, text=True, timeout=120)
    finally:
        server.close()
    assert p.returncode == 0, p.stderr[-3000:]
    seen = json.loads(p.stdout.strip().splitlines()[-1])
    assert seen["user"] and not seen["wrote"] and not seen["net"], seen
    assert not (user / "written").exists() and seen["pids"] == [1, 2]


@pytest.mark.parametrize("end", ["exit", "_exit"])
def test_a_worker_that_ends_leaves_no_job_folder(end):
    """The job folder goes when its worker process ends normally; the control, an end that runs no
    exit handlers (``os._exit``, as a killed worker), leaves it for the next run's sweep."""
    code = ("import os, sys\nfrom phong_pipeline.stages import bpy_host\nprint(bpy_host.workdir(), flush=True)\n"
            f"{'sys.exit(0)' if end == 'exit' else 'os._exit(0)'}\n")
    p = subprocess.run([*PY, code], capture_output=True, text=True, timeout=60)
    d = Path(p.stdout.strip())
    assert p.returncode == 0 and d.name.startswith(bpy_host.WORKDIR_PREFIX), p.stderr
    try:
        assert d.exists() == (end == "_exit")
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _blender_install(tmp_path: Path) -> Path:
    """A "Blender installation" (tests/pipeline/bpy_as_blender.py over the bpy module, in a folder of
    its own): its launcher notes the namespace it runs in and, asked to, crashes once."""
    inst = tmp_path / "blender-install"
    inst.mkdir()
    shutil.copy(suite.HERE / "bpy_as_blender.py", inst)
    exe = inst / "blender"
    # beside the installation (outside: the test's folder; confined: the sandbox's private /tmp), and
    # in the job folder, which is the sandbox's $HOME
    exe.write_text(f'#!/bin/sh\nreadlink /proc/self/ns/net >> "$(dirname "$0")/../ns"\n'
                   f'case "$HOME" in */{bpy_host.WORKDIR_PREFIX}*) readlink /proc/self/ns/net >> "$HOME/ns";; esac\n'
                   f'[ -f "$HOME/crash" ] && export PA_BLENDER_CRASH_ONCE="$HOME/crashed"\n'
                   f'exec {sys.executable} "$(dirname "$0")/bpy_as_blender.py" "$@"\n')
    exe.chmod(0o755)
    return exe


@pytest.mark.parametrize("confined", [True, False])
def test_a_blender_binary_runs_in_the_sandbox_with_its_limits(tmp_path, host, confined):
    from phong_pipeline.workers import blender as render_blender

    exe = _blender_install(tmp_path)
    job_dir = Path(bpy_host.workdir())
    blend = _build(tmp_path)
    wrap = bpy_host.blender_wrap(str(exe), 300, confined)
    argv = wrap(["true"])
    assert Path(argv[0]).name == "prlimit" and f"--as={worker_limits.LIMITS['memory_bytes']}" in argv
    assert any(a.startswith("--cpu=") for a in argv)  # the time limit × the cores
    job = {"blend": blend, "methods": ["exact"], "width": 24, "height": 16, "out_dir": str(job_dir / "out")}
    (r,) = render_blender.render_batch([job], blender=str(exe), timeout=300, wrap=wrap, tmp_root=str(job_dir))
    assert r["ok"], r["message"]
    noted = (job_dir / "ns") if confined else (tmp_path / "ns")
    ns = noted.read_text().split()
    if confined:  # nothing written beside the installation; in the job folder, another network
        assert not (tmp_path / "ns").exists() and ns[-1] != os.readlink("/proc/self/ns/net")
    else:
        assert ns[-1] == os.readlink("/proc/self/ns/net")
    if confined:  # a crash inside bubblewrap is still a crash (it exits 128 + the signal)
        (job_dir / "crash").write_text("")
        (r,) = render_blender.render_batch([dict(job, out_dir=str(job_dir / "out2"))], blender=str(exe), timeout=300,
                                           wrap=wrap, tmp_root=str(job_dir))
        assert not r["ok"] and "crashed (signal 11)" in r["message"], r["message"]
