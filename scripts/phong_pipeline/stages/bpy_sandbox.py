"""The bpy host's bubblewrap sandbox: Blender reads a user's file seeing only our code and its job folder.

Blender's C code parses untrusted .blend bytes, and a file's settings make it read and write files
(import nodes, caches, bakes) when it is opened and evaluated. So the bpy host
(:mod:`.bpy_host`) runs inside bubblewrap, as POV-Ray does (``phong_approx.core.povray_run``):
:func:`prefix` ``(workdir, allow_external)`` is the ``bwrap`` command in front of the host's. Inside:

* read-only: the system (``/usr``, ``/etc`` and the merged-/usr links), the Python the worker runs
  (its venv and base installation: ``sys.prefix``, ``sys.base_prefix``) and the project's own
  packages (wherever they are installed: an editable checkout too), ``/sys/devices/system/cpu``
  (Cycles' and Python's core counts);
* writable: the host's job folder (``workdir``, :func:`.bpy_host.workdir`), which holds every
  request's files (the working copy of the user's file and its side files, the outputs) and the
  host's temporary files (``TMPDIR``); a fresh ``/tmp`` and ``/dev/shm``, capped in size
  (:data:`TMP_BYTES`, bubblewrap 0.8 on);
* nothing else: not ``$HOME``, not the folder ``phong-approx run`` was started in, not the user's
  other folders, not the rest of the scratch root; no network (``--unshare-all``: its own network,
  PID, IPC and UTS namespaces), no capabilities (``--cap-drop ALL``), its own environment
  (``--clearenv``, then :func:`environment`);
* ``allow_external`` (``--allow-external-paths``): the whole file system read-only instead (``/tmp``
  too), so that the outside files the user allowed can be read; writes stay in the job folder and
  the network off.

The host talks to its worker over its stdin and stdout pipes only, which pass through bubblewrap;
its memory limit is set by ``prlimit`` before bubblewrap starts (:func:`.bpy_host.launch`), so the
sandbox and Blender inherit it. Where bubblewrap is missing or may not create namespaces
(:func:`available`: ``povray_run.sandbox_available``, the same check), the host is refused unless
the run allows it unconfined (``--allow-unconfined``, a warning). :data:`CONTROL_ENV` set to ``1``
runs the host unconfined even where bubblewrap works (the tests' positive control only).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

from phong_approx.core import povray_run

CONTROL_ENV = "PHONG_APPROX_CONTROL_UNCONFINED_BPY"
TMP_BYTES = 256 << 20  # /tmp and /dev/shm inside, in memory: the host's temporary files go to TMPDIR
# the worker's variables the host still gets: Python's start-up guard and buffering, glibc's malloc
# tuning (the workers' MALLOC_TRIM_THRESHOLD_), the locale, and the project's own switches
KEEP_ENV = ("PYTHONSAFEPATH", "PYTHONUNBUFFERED", "PYTHONHASHSEED", "LANG", "LC_ALL", "LC_CTYPE",
            "OMP_NUM_THREADS")
KEEP_PREFIXES = ("MALLOC_", "PHONG_APPROX_")
UNCONFINED_WARNING = ("the bpy host runs unconfined: bubblewrap is missing or may not create namespaces "
                      "here, so a .blend could make Blender read and write any file this user can")


def available() -> bool:
    """True if bubblewrap can confine the host here (the check POV-Ray's sandbox uses)."""
    return povray_run.sandbox_available()


def control_unconfined() -> bool:
    """True when :data:`CONTROL_ENV` asks for the old, unconfined host (tests only)."""
    return os.environ.get(CONTROL_ENV) == "1"


def code_paths() -> list[str]:
    """The folders the host's Python needs, read-only: the interpreter's installation and venv, and
    the project's packages (an editable install keeps them in the checkout)."""
    paths = {sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
             str(Path(sys.executable).resolve().parent)}
    for name in ("phong_approx", "phong_pipeline"):
        spec = importlib.util.find_spec(name)
        for loc in (spec.submodule_search_locations or []) if spec else []:
            paths.add(str(Path(loc).resolve()))
    out: list[str] = []
    for p in sorted(paths):  # a folder inside another bound one is bound already
        if os.path.isdir(p) and not p.startswith("/usr/") and not any(p.startswith(q + "/") for q in out):
            out.append(p)
    return out


def environment(workdir: str, extra: dict | None = None) -> dict:
    """The host's whole environment inside the sandbox: :data:`KEEP_ENV` and :data:`KEEP_PREFIXES`
    from the worker's, then ``PATH``, ``HOME`` and ``TMPDIR`` (the job folder), then ``extra``."""
    env = {k: v for k, v in os.environ.items() if k in KEEP_ENV or k.startswith(KEEP_PREFIXES)}
    env.update(PATH="/usr/bin:/bin", HOME=workdir, TMPDIR=str(Path(workdir) / "tmp"))
    env.update(extra or {})
    return env


def prefix(workdir, allow_external: bool = False, env: dict | None = None, read_only=()) -> list[str]:
    """The ``bwrap`` command that confines the host to ``workdir`` (module doc); ``env``: the
    variables it gets (:func:`environment`, whose ``TMPDIR`` is made here); ``read_only``: more
    folders it sees read-only (a ``--blender`` binary's installation).

    No ``--die-with-parent``: its parent-death signal (``prctl(2)``) follows the *thread* that started
    bubblewrap, and the task thread that starts a host ends with its task
    (``stages.leave_thread_pool``), so a host could be killed under a later request. The host ends instead when its stdin hangs up (:func:`.bpy_host._watch_parent`), as a
    killed worker's does."""
    workdir = str(Path(workdir).resolve())
    env = environment(workdir) if env is None else env
    if env.get("TMPDIR", "").startswith(workdir + "/"):
        os.makedirs(env["TMPDIR"], mode=0o700, exist_ok=True)
    args = [shutil.which("bwrap") or "bwrap"]
    if allow_external:  # the user allowed outside files: readable (the system and our code with them), never writable
        args += ["--ro-bind", "/", "/"]
    else:
        args += ["--ro-bind", "/usr", "/usr", "--ro-bind", "/etc", "/etc"]
        for d in ("/bin", "/lib", "/lib64", "/sbin"):  # symlinks into /usr on merged-/usr systems
            args += ["--ro-bind-try", d, d]
    size = ["--size", str(TMP_BYTES)] if povray_run.bwrap_has_size() else []
    args += ["--dev", "/dev", "--proc", "/proc", "--ro-bind-try", "/sys/devices/system/cpu", "/sys/devices/system/cpu",
             *([] if allow_external else [*size, "--tmpfs", "/tmp"]), *size, "--tmpfs", "/dev/shm",
             "--bind", workdir, workdir]
    for p in ([] if allow_external else [*code_paths(), *read_only]):  # after /tmp's tmpfs, which would hide them
        args += ["--ro-bind", p, p]
    args += ["--chdir", workdir, "--clearenv"]
    for k, v in env.items():
        args += ["--setenv", k, v]
    return args + ["--unshare-all", "--cap-drop", "ALL"]
