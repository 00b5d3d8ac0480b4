"""Folders and files only this user can have written, and the sweep of our dead processes' scratch. No bpy.

Shared places (``/dev/shm``, ``/tmp``, a venv another user can write) let another local user
pre-create a name we would use, or plant a file we would load (a .blend that every render appends,
a shared library that runs its constructors when loaded). So:

* :func:`make_dir` ``(prefix, root)``: a new folder by ``mkdtemp`` (mode 0700, an unpredictable name);
* :func:`why_untrusted` ``(path)``: None if ``path`` is ours alone — no symlink, owned by this user,
  writable by no one else (group and other write bits clear; for a folder of our own making,
  :data:`PRIVATE` also none of group/other's read and search bits) — else the reason;
* :func:`own_tempdir` ``(prefix)``: for a ``with`` block, a new private folder as this process' and
  its children's temporary directory (``TMPDIR``, ``tempfile.tempdir``), removed at the end; the
  folders of this prefix that our dead processes left are removed first. Libraries' scratch (Dask's
  ``dask-scratch-space`` and TLS key files, multiprocessing's, Blender's) then lands in it, never in
  a shared place another user prepared. :data:`CONTROL_ENV` set to ``1`` leaves the temporary
  directory as it is (the old behaviour, for the tests' positive control only);
* :func:`sweep` ``(root, prefixes)``: remove ``<prefix><pid>n<ns>-…`` entries of processes that are
  gone, only ours (owner checked, symlinks never followed), and named semaphores ``sem.mp-*`` of ours
  whose inode no process maps any more (left by killed Dask workers). Only within our PID
  namespace: a pid means a process only in the namespace it was taken in, and a shared ``/dev/shm``
  may hold the scratch of processes in other namespaces (containers), which ``kill(pid, 0)`` and
  ``/proc`` here do not see. So a name carries its maker's PID namespace (``<ns>``, the inode of
  ``/proc/self/ns/pid``) and is judged only by a process of the same namespace (a name without
  one is kept); semaphores carry nothing, and are judged only from the initial PID namespace,
  whose ``/proc`` shows every process on the machine.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile

POSIX = os.name == "posix"  # user ids
PRIVATE = 0o077  # a private folder's group/other bits: all clear (mkdtemp makes 0700)
NOT_SHARED = 0o022  # a trusted file's or folder's group/other write bits: clear
CONTROL_ENV = "PHONG_APPROX_CONTROL_SHARED_TMP"


def _uid() -> int:
    if POSIX:
        return os.geteuid()
    return 0  # no user ids (Windows): every file counts as ours


# the initial PID namespace's inode (the kernel's PROC_PID_INIT_INO): its /proc sees every process
INITIAL_PID_NS = 0xEFFFFFFC


def pid_namespace() -> int:
    """The inode of this process' PID namespace; 0 where there is none to read (not Linux)."""
    try:
        return os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        return 0


def _sees_every_process() -> bool:
    """True in the initial PID namespace with its own /proc: no process here is out of sight."""
    try:
        return pid_namespace() == INITIAL_PID_NS and os.readlink("/proc/self") == str(os.getpid())
    except OSError:
        return False


def tagged(prefix: str, pid: int | None = None) -> str:
    """``<prefix><pid>n<ns>-``: the start of a scratch name that :func:`sweep` can judge (module doc)."""
    return f"{prefix}{os.getpid() if pid is None else pid}n{pid_namespace()}-"


def make_dir(prefix: str, root: str | None = None) -> str:
    """A new private folder (0700) under ``root`` named ``<prefix><pid>n<ns>-<random>`` (:func:`tagged`)."""
    return tempfile.mkdtemp(prefix=tagged(prefix), dir=root)


def shared_tmp_control() -> bool:
    """True when :data:`CONTROL_ENV` asks for the old, shared temporary directory (tests only)."""
    return os.environ.get(CONTROL_ENV) == "1"


@contextlib.contextmanager
def own_tempdir(prefix: str):
    """Yield a new private folder that is the temporary directory of this process and of every child
    started meanwhile (module doc); removed, and the old temporary directory back, at the end."""
    if shared_tmp_control():
        yield tempfile.gettempdir()
        return
    root = tempfile.gettempdir()
    sweep(root, (prefix,))
    d = make_dir(prefix, root)
    old_env, old_dir = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"], tempfile.tempdir = d, d
    try:
        yield d
    finally:
        tempfile.tempdir = old_dir
        if old_env is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = old_env
        shutil.rmtree(d, ignore_errors=True)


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


def _pid_of(name: str, prefix: str, any_namespace: bool = False) -> int | None:
    """The pid in ``name`` (:func:`tagged`) if it was taken in our PID namespace, else None."""
    if not name.startswith(prefix):
        return None
    pid, n, ns = name[len(prefix):].split("-", 1)[0].partition("n")
    if not pid.isdigit():
        return None
    if any_namespace:
        return int(pid)
    return int(pid) if n and ns.isdigit() and int(ns) == pid_namespace() else None


def _mapped_inodes(dev: int) -> set[int]:
    """The inodes of the files on device ``dev`` (or under /dev/shm) that a process we can see maps.

    By inode, not path: glibc's ``sem_open`` creates a temporary file, maps it, then links it to
    the semaphore's name, so its creator's maps show the temporary path "(deleted)", never
    ``sem.mp-…`` — a rule by path removed live semaphores of other processes (Dask's nannies
    then failed to start)."""
    out: set[int] = set()
    for d in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/maps") as f:
                lines = f.read().splitlines()
        except OSError:
            continue
        for ln in lines:
            parts = ln.split(None, 5)  # address perms offset dev inode [path]
            if len(parts) < 5 or not parts[4].isdigit() or parts[4] == "0":
                continue
            try:
                major, minor = (int(x, 16) for x in parts[3].split(":"))
            except ValueError:
                continue
            # an inode of another device only keeps a file: the safe side of a mismatch
            if os.makedev(major, minor) == dev or (len(parts) == 6 and parts[5].startswith("/dev/shm/")):
                out.add(int(parts[4]))
    return out


def sweep(root: str, prefixes, any_namespace: bool = False) -> list[str]:
    """Remove our dead processes' scratch under ``root`` (module doc); returns what was removed.
    ``any_namespace``: judge every pid and semaphore as if ours (the old rule, for the tests' control)."""
    removed = []
    judge_semaphores = any_namespace or _sees_every_process()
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
            if not judge_semaphores:
                continue
            mapped = _mapped_inodes(st.st_dev) if mapped is None else mapped
            if st.st_ino not in mapped:
                try:
                    os.unlink(path)
                    removed.append(path)
                except OSError:
                    pass
            continue
        pids = [p for p in (_pid_of(name, pre, any_namespace) for pre in prefixes) if p is not None]
        if pids and stat.S_ISDIR(st.st_mode) and not alive(pids[0]):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed
