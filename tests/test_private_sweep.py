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
