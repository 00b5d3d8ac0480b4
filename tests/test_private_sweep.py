"""The scratch sweep keeps the live named semaphores of other processes (addon/core/private.py).

glibc's ``sem_open`` maps a temporary file and then links it to ``sem.mp-…``, so the process that
made a semaphore maps it under the temporary path "(deleted)": a sweep that judged by path removed
live semaphores (Dask's nannies then failed to start). The sweep judges by inode; the control
shows the semaphore is one the path rule would have removed.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest
from phong_approx.core import private

SHM = "/dev/shm"

# a child holding a live semaphore of a spawned-context SemLock (its name stays on /dev/shm
# while the lock lives) until its stdin closes
HOLDER = """
import multiprocessing, sys
lock = multiprocessing.get_context("spawn").Lock()
print("ready", flush=True)
sys.stdin.read()
"""


def _maps(pid: int) -> list[list[str]]:
    with open(f"/proc/{pid}/maps") as f:
        return [ln.split(None, 5) for ln in f.read().splitlines()]


def _paths_mapped_anywhere() -> set[str]:
    """The old rule: the paths under /dev/shm that /proc/*/maps names."""
    out = set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                out.update(p[5].strip() for p in _maps(int(d)) if len(p) == 6 and "/dev/shm/" in p[5])
            except OSError:
                continue
    return out


@pytest.fixture
def holder():
    p = subprocess.Popen([sys.executable, "-P", "-c", HOLDER], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        yield p
    finally:
        p.stdin.close()
        p.wait(timeout=30)


def _its_semaphore(pid: int) -> str:
    """The ``sem.mp-*`` file of /dev/shm whose inode the process ``pid`` maps."""
    inodes = {int(p[4]) for p in _maps(pid) if len(p) >= 5 and p[4].isdigit() and p[4] != "0"}
    mine = [os.path.join(SHM, n) for n in os.listdir(SHM)
            if n.startswith("sem.mp-") and os.lstat(os.path.join(SHM, n)).st_ino in inodes]
    assert len(mine) == 1, mine
    return mine[0]


def test_a_live_semaphore_survives_the_sweep(holder):
    sem = _its_semaphore(holder.pid)
    st = os.lstat(sem)
    assert stat.S_ISREG(st.st_mode) and st.st_uid == os.geteuid()  # one the sweep considers
    # control: its creator maps it only under glibc's temporary name, so by path it is mapped by no
    # one and the old rule removed it
    assert sem not in _paths_mapped_anywhere()
    assert any(len(p) == 6 and p[4] == str(st.st_ino) and p[5].endswith("(deleted)") for p in _maps(holder.pid))
    removed = private.sweep(SHM, ())
    assert sem not in removed and os.path.exists(sem)
    assert os.lstat(sem).st_ino == st.st_ino


@pytest.fixture
def shm_dir():
    import shutil
    import tempfile
    from pathlib import Path

    d = tempfile.mkdtemp(prefix="pa-test-sweep-", dir=SHM)
    yield Path(d)
    shutil.rmtree(d, ignore_errors=True)


def test_an_unmapped_semaphore_is_removed(shm_dir):
    """The other side: a semaphore file that no process maps (a killed worker's) goes."""
    tmp_path = shm_dir
    stale = tmp_path / "sem.mp-stale"
    stale.write_bytes(b"\0" * 32)
    kept = tmp_path / "sem.mp-kept"
    kept.write_bytes(b"\0" * 32)
    import mmap

    with open(kept, "r+b") as f, mmap.mmap(f.fileno(), 32):  # mapped (by path) by this process
        removed = private.sweep(str(tmp_path), ())
    assert removed == [str(stale)] and not stale.exists() and kept.exists()


# a process of ours in this PID namespace: maps the semaphore-like file argv[1] until its stdin closes
MAPPER = """
import mmap, sys
f = open(sys.argv[1], "r+b")
m = mmap.mmap(f.fileno(), 32)
print("ready", flush=True)
sys.stdin.read()
"""
# the sweep as a process in a new PID namespace runs it (a container sharing /dev/shm): a dead
# process' folder of its own namespace beside the others
SWEEPER = """
import json, os, sys
from phong_approx.core import private
mine = os.path.join(sys.argv[1], private.tagged("pa-extract-", 999999) + "x")
os.mkdir(mine)
removed = private.sweep(sys.argv[1], ("pa-extract-",), any_namespace=sys.argv[2] == "1")
print(json.dumps({"ns": private.pid_namespace(), "pid": os.getpid(), "mine": mine, "removed": removed}))
"""


@pytest.fixture
def other_namespace_state(shm_dir):
    """A live process of this namespace with a scratch folder and a mapped semaphore in ``shm_dir``."""
    sem = shm_dir / "sem.mp-live"
    sem.write_bytes(b"\0" * 32)
    p = subprocess.Popen([sys.executable, "-P", "-c", MAPPER, str(sem)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        folder = shm_dir / (private.tagged("pa-extract-", p.pid) + "work")
        folder.mkdir()
        yield shm_dir, sem, folder
    finally:
        p.stdin.close()
        p.wait(timeout=30)


def _sweep_in_a_new_pid_namespace(root, any_namespace: bool) -> dict:
    import json
    import shutil

    unshare = shutil.which("unshare")
    assert unshare, "unshare (util-linux) is needed to make a PID namespace"
    p = subprocess.run([unshare, "--pid", "--fork", "--mount-proc", sys.executable, "-P", "-c", SWEEPER, str(root),
                        "1" if any_namespace else "0"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout)
    assert out["ns"] != private.pid_namespace() and out["pid"] == 1, out  # it is in another namespace
    return out


def test_a_sweep_in_another_pid_namespace_keeps_this_ones_state(other_namespace_state):
    root, sem, folder = other_namespace_state
    assert private.pid_namespace() == private.INITIAL_PID_NS  # this test runs in the initial namespace
    out = _sweep_in_a_new_pid_namespace(root, any_namespace=False)
    assert out["removed"] == [out["mine"]]  # its own namespace's dead process: swept
    assert folder.is_dir() and sem.exists()  # this namespace's live process' folder and semaphore: kept


def test_control_the_old_rule_removes_a_live_process_state_from_another_namespace(other_namespace_state):
    root, sem, folder = other_namespace_state
    out = _sweep_in_a_new_pid_namespace(root, any_namespace=True)
    assert sorted(out["removed"]) == sorted([out["mine"], str(folder), str(sem)])
    assert not folder.exists() and not sem.exists()
