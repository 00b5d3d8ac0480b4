"""A run's scratch is private: nothing in a shared temporary folder is used (README "Security and
failure behaviour").

Another local user can make ``$TMPDIR/dask-scratch-space`` first, world-writable: Dask's workers
then put their folders and spilled data there, and purge what they take for stale workers' folders.
Here the shared temporary folder holds such a ``dask-scratch-space`` with a planted worker folder
(a file inside, an unlocked ``.dirlock`` beside it, as a dead worker leaves them).

Every Python process of the run (the client, the embedded cluster's workers, the pixel pool)
records, through an audit hook in a ``sitecustomize`` on ``PYTHONPATH``, every path under the shared
folder it opens, makes, lists or removes. ``phong-approx run`` touches nothing there but its own
private folder (``pa-run-<pid>n<ns>-…``, 0700) and the folder itself (the sweep lists it), leaves no
trace, and keeps the planted folder as it was; Dask's scratch and its TLS key files are inside the
private folder. The positive control is the same run with the private folder off
(``private.CONTROL_ENV``): Dask's workers use the shared ``dask-scratch-space``, delete the planted
folder, and write the TLS key files into the shared folder.

A run killed (SIGKILL, its whole process group) while Dask's TLS key file exists leaves its private
folder with the key; the next run removes it at its start (the pid in the name is gone) and keeps a
live process' folder. The control: a run without the private folder, and so without the sweep,
leaves the key there.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import time
from pathlib import Path

import pytest
from phong_approx.core import child_proc, private
from phong_pipeline.commands.run import RUN_TMP_PREFIX

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
# every path under $PA_SHARED_TMP that a Python process touches, one JSON line each (os.write on an
# fd opened once: neither raises an audit event, so the hook never calls itself)
PROBE = """import json, os, sys
_root, _log = os.environ.get("PA_SHARED_TMP"), os.environ.get("PA_PROBE_LOG")
if _root and _log:
    _fd = os.open(_log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
    _root = os.path.realpath(_root)
    _events = {"open": 0, "os.mkdir": 0, "os.listdir": 0, "os.scandir": 0, "os.remove": 0, "os.rmdir": 0,
               "os.rename": 0, "tempfile.mkdtemp": 0, "tempfile.mkstemp": 0, "shutil.rmtree": 0}

    def _hook(event, args, _fd=_fd, _root=_root, _events=_events, _pid=os.getpid):
        if event not in _events or not args:
            return
        path = args[0]
        if isinstance(path, bytes):
            path = os.fsdecode(path)
        if not isinstance(path, str):
            return
        path = os.path.abspath(path)
        if path == _root or path.startswith(_root + os.sep):
            mode = args[1] if event == "open" and len(args) > 1 and isinstance(args[1], str) else ""
            flags = args[2] if event == "open" and len(args) > 2 and isinstance(args[2], int) else 0
            os.write(_fd, (json.dumps({"pid": _pid(), "event": event, "path": path, "mode": mode,
                                       "flags": flags}) + "\\n").encode())

    sys.addaudithook(_hook)
"""


def _snapshot(root: Path) -> dict:
    out = {}
    for p in sorted([root, *root.rglob("*")]):
        st = p.lstat()
        out[str(p.relative_to(root))] = (st.st_mode, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    return out


def _run(tmp_path: Path, control: bool):
    shared, probe = tmp_path / "shared-tmp", tmp_path / "probe"
    shared.mkdir()
    os.chmod(shared, 0o1777)  # as /tmp
    probe.mkdir()
    (probe / "sitecustomize.py").write_text(PROBE)
    space = shared / "dask-scratch-space"  # made by someone else first, for everyone to write
    (space / "worker-planted" / "storage").mkdir(parents=True)
    (space / "worker-planted" / "storage" / "spilled").write_bytes(b"someone else's bytes")
    (space / "worker-planted.dirlock").write_bytes(b"")
    for d in (space, space / "worker-planted", space / "worker-planted" / "storage"):
        os.chmod(d, 0o777)
    before = _snapshot(space)
    log, out = tmp_path / "touched", tmp_path / "out"
    env = {k: v for k, v in os.environ.items()
           if k not in ("PHONG_APPROX_SCHEDULER", "PYTHONPATH", private.CONTROL_ENV, child_proc.CONTROL_ENV)}
    env.update(TMPDIR=str(shared), PA_SHARED_TMP=str(shared), PA_PROBE_LOG=str(log), PYTHONPATH=str(probe))
    if control:
        env[private.CONTROL_ENV] = "1"
    p = subprocess.run([str(EXE), "run", "--scenes", "spheres", "--methods", "exact", "--resolution", "32x24",
                        "--jobs", "1", "--quiet", "--out", str(out)], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    recs = json.loads((out / "results.json").read_text())["records"]
    assert recs and all(r["status"] == "ok" for r in recs)
    touched = [json.loads(ln) for ln in log.read_text().splitlines()]
    return shared, space, before, touched


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_a_run_uses_no_shared_scratch(tmp_path):
    shared, space, before, touched = _run(tmp_path, control=False)
    assert _snapshot(space) == before  # the planted folder kept, nothing made or changed in it
    assert sorted(os.listdir(shared)) == ["dask-scratch-space"]  # the run's own folder is gone
    own = re.compile(re.escape(str(shared)) + r"/pa-run-\d+n\d+-[^/]+")
    outside = [t for t in touched if t["path"] != str(shared) and not own.match(t["path"])]
    # but for the standard library's check that the folder is writable (tempfile.gettempdir: a new
    # file, O_EXCL under a random name, removed at once): nothing there can be someone else's
    probes = {t["path"] for t in outside if t["event"] == "open" and t["flags"] & os.O_CREAT and t["flags"] & os.O_EXCL
              and Path(t["path"]).parent == shared}
    outside = [t for t in outside if t["path"] not in probes]
    assert not outside, outside
    assert all(any(t["event"] == "os.remove" and t["path"] == p for t in touched) for p in probes), probes
    made = {t["path"] for t in touched if t["event"] == "tempfile.mkdtemp" and own.fullmatch(t["path"])}
    assert len(made) == 1, touched  # one private folder, made by mkdtemp (0700, an unpredictable name)
    mine = made.pop()
    # what would have gone to the shared folder went into it: Dask's workers' folders, its TLS key files
    assert any(t["event"] == "os.mkdir" and re.search(r"/dask-scratch-space/worker-[^/]+$", t["path"])
               and t["path"].startswith(mine + "/") for t in touched), touched
    assert any(t["path"].endswith("/dask.pem") and "w" in t["mode"] and t["path"].startswith(mine + "/")
               for t in touched), touched


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_control_without_a_private_folder_dask_uses_the_shared_scratch(tmp_path):
    shared, space, before, touched = _run(tmp_path, control=True)
    assert not (space / "worker-planted").exists()  # purged as a dead worker's folder
    assert _snapshot(space) != before
    assert any(t["event"] == "os.mkdir" and t["path"].startswith(f"{space}/worker-") for t in touched), touched
    assert any(t["path"].endswith("/dask.pem") and "w" in t["mode"]
               and re.fullmatch(re.escape(str(shared)) + r"/tmp[^/]+/dask\.pem", t["path"]) for t in touched), touched


# in the run's processes: SIGKILL the whole run (its process group) the moment Dask is about to
# remove the temporary folder where it wrote the TLS key (the key file is still there)
KILLER = """import os, signal, sys
if os.environ.get("PA_KILL_AT_PEM") == "1":
    def _kill(event, args):
        if event == "shutil.rmtree" and args and isinstance(args[0], str) and os.path.exists(
                os.path.join(args[0], "dask.pem")):
            os.killpg(os.getpgrp(), signal.SIGKILL)
    sys.addaudithook(_kill)
"""


def _tiny_run(tmp_path: Path, env: dict, out: str, **kw):
    return subprocess.Popen([str(EXE), "run", "--scenes", "spheres", "--methods", "exact", "--resolution", "32x24",
                             "--jobs", "1", "--quiet", "--no-report", "--out", str(tmp_path / out)], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_a_killed_runs_tls_key_is_swept_at_the_next_start(tmp_path):
    shared, probe = tmp_path / "shared-tmp", tmp_path / "probe"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    probe.mkdir()
    (probe / "sitecustomize.py").write_text(KILLER)
    env = {k: v for k, v in os.environ.items()
           if k not in ("PHONG_APPROX_SCHEDULER", "PYTHONPATH", private.CONTROL_ENV, child_proc.CONTROL_ENV)}
    env.update(TMPDIR=str(shared), PYTHONPATH=str(probe))
    p = _tiny_run(tmp_path, dict(env, PA_KILL_AT_PEM="1"), "killed", start_new_session=True)
    p.communicate(timeout=600)
    assert p.returncode == -9, p.returncode
    deadline = time.monotonic() + 30  # every process of the killed run is gone
    while subprocess.run(["pgrep", "-g", str(p.pid)], capture_output=True).returncode == 0:
        assert time.monotonic() < deadline
        time.sleep(0.2)
    left = sorted(shared.iterdir())
    assert len(left) == 1 and left[0].name.startswith(private.tagged(RUN_TMP_PREFIX, p.pid)), left
    keys = list(left[0].rglob("dask.pem"))
    assert keys and "PRIVATE KEY" in keys[0].read_text(), keys  # the run's TLS key, left behind
    live = shared / (private.tagged(RUN_TMP_PREFIX, os.getpid()) + "live")  # a running one's: kept
    live.mkdir(mode=0o700)
    # control: a run without its private folder (and so without the sweep) leaves the key there
    c = _tiny_run(tmp_path, dict(env, **{private.CONTROL_ENV: "1"}), "control")
    assert c.wait(timeout=600) == 0, c.stderr.read()[-3000:]
    assert keys[0].exists()
    r = _tiny_run(tmp_path, env, "next")
    assert r.wait(timeout=600) == 0, r.stderr.read()[-3000:]
    assert not left[0].exists() and live.is_dir()
    assert not [k for k in shared.rglob("dask.pem")]
