"""Folders and files only this user can have written, and the sweep of our dead processes' scratch. No bpy.

Shared places (``/dev/shm``, ``/tmp``, a venv another user can write) let another local user
pre-create a name we would use, or plant a file we would load (a .blend that every render appends,
a shared library that runs its constructors when loaded). So:

* :func:`make_dir` ``(prefix, root)``: a new folder by ``mkdtemp`` (mode 0700, an unpredictable name);
* :func:`why_untrusted` ``(path)``: None if ``path`` is ours alone — no symlink, owned by this user,
  writable by no one else (group and other write bits clear; for a folder of our own making,
  :data:`PRIVATE` also none of group/other's read and search bits) — else the reason;
* :func:`sweep` ``(root, prefixes)``: remove ``<prefix><pid>-…`` entries of processes that are gone,
  only ours (owner checked, symlinks never followed), and named semaphores ``sem.mp-*`` of ours
  that no process maps any more (left by killed Dask workers).
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile

PRIVATE = 0o077  # a private folder's group/other bits: all clear (mkdtemp makes 0700)
NOT_SHARED = 0o022  # a trusted file's or folder's group/other write bits: clear


def _uid() -> int:
    return os.geteuid() if hasattr(os, "geteuid") else 0


def make_dir(prefix: str, root: str | None = None) -> str:
    """A new private folder (0700) under ``root`` named ``<prefix><pid>-<random>``."""
    return tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=root)


def why_untrusted(path, private: bool = False) -> str | None:
    """Why ``path`` may hold another user's bytes (module doc), or None when it is ours alone."""
    try:
        st = os.lstat(path)
    except OSError as e:
        return f"{path}: {e.strerror or e}"
    if stat.S_ISLNK(st.st_mode):
        return f"{path} is a symbolic link"
    if st.st_uid != _uid():
        return f"{path} belongs to user {st.st_uid}, not to this user ({_uid()})"
    bits = PRIVATE if private else NOT_SHARED
    if st.st_mode & bits:
        return f"{path} has mode {stat.S_IMODE(st.st_mode):o}: others may write{'/read' if private else ''} it"
    return None


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive, and not ours to judge
        return True
    return True


def _pid_of(name: str, prefix: str) -> int | None:
    rest = name[len(prefix):]
    pid = rest.split("-", 1)[0]
    return int(pid) if name.startswith(prefix) and pid.isdigit() else None


def _mapped_shm() -> set[str]:
    """Files under /dev/shm that a process we can see maps (a live semaphore is mapped by its users)."""
    out: set[str] = set()
    for d in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/maps") as f:
                out.update(ln.split(None, 5)[5].strip() for ln in f if "/dev/shm/" in ln and len(ln.split(None, 5)) == 6)
        except OSError:
            continue
    return out


def sweep(root: str, prefixes) -> list[str]:
    """Remove our dead processes' scratch under ``root`` (module doc); returns what was removed."""
    removed = []
    try:
        names = os.listdir(root)
    except OSError:
        return removed
    mapped = None
    for name in names:
        path = os.path.join(root, name)
        try:
            st = os.lstat(path)
        except OSError:
            continue
        if st.st_uid != _uid() or stat.S_ISLNK(st.st_mode):
            continue
        if name.startswith("sem.mp-") and stat.S_ISREG(st.st_mode):
            mapped = _mapped_shm() if mapped is None else mapped
            if path not in mapped:
                try:
                    os.unlink(path)
                    removed.append(path)
                except OSError:
                    pass
            continue
        pids = [p for p in (_pid_of(name, pre) for pre in prefixes) if p is not None]
        if pids and stat.S_ISDIR(st.st_mode) and not alive(pids[0]):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed
