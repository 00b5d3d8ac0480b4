"""The pipeline's stages as pure tasks: plain data and bytes in, plain data and bytes out.

One module per stage: :mod:`.scenes` (build a built-in scene's .blend), :mod:`.extract` (a .blend's
scene data), :mod:`.povray` (export and render the exact reference), :mod:`.blender` (Cycles with
the node groups) and :mod:`.compare` (metrics, heatmaps, predicted error). A task gets no path on the
client's disk and touches no shared state: it runs in a temporary folder of whatever worker it
lands on and returns its files as bytes (``{"files": {name: bytes}, ...}``). The client alone
writes the cache and the output folder.

A task that cannot produce its result raises :class:`TaskFailed` with a message a user can act on
(it names the scene, the pass or method, and the renderer's own words); Dask then fails the tasks
that depend on it with the same error, without running them. bpy never runs in a worker's own
process: :mod:`.bpy_host` keeps it in a child, so a file that crashes Blender costs one task.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import os
import shutil
import sys
import tempfile
import threading

_POOL = threading.local()  # whether this thread left its worker's pool (it then ends with its task)


def leave_thread_pool() -> bool:
    """Leave the Dask worker's thread pool for the rest of this task (``distributed.secede``), so
    that the worker starts its next task while this one waits on another process (POV-Ray, the
    bpy host); True once left (again: a thread leaves once), False outside a worker's task.

    Without this a comparison, pure CPU, waited behind every Blender render of its worker, whose
    thread only waited on the bpy host."""
    if getattr(_POOL, "left", False):
        return True
    try:
        from distributed import get_worker, secede

        get_worker()
        secede()
    except (ImportError, ValueError):
        return False
    _POOL.left = True
    return True


_COMPUTE = threading.Semaphore(1)


@contextlib.contextmanager
def compute_slot():
    """One CPU-bound task (a comparison) at a time in this worker process: a task that finds the
    slot taken waits for it outside the thread pool (:func:`leave_thread_pool`), so the worker's
    other thread stays free to start renders, whose waits on the bpy host or POV-Ray cost no CPU
    (``executor.THREADS``). Outside a worker, or with one thread, it never waits."""
    if not _COMPUTE.acquire(blocking=False):
        leave_thread_pool()
        _COMPUTE.acquire()
    try:
        yield
    finally:
        _COMPUTE.release()


SHM = "/dev/shm"
SHM_MIN_FREE = 2 << 30  # a container's small /dev/shm would fill up: the disk then


@functools.lru_cache(maxsize=1)
def scratch_root() -> str | None:
    try:
        st = os.statvfs(SHM)
        if os.access(SHM, os.W_OK) and st.f_bavail * st.f_frsize >= SHM_MIN_FREE:
            return SHM
    except OSError:
        pass
    return None


SCRATCH_PREFIXES = ("pa-extract-", "pa-data-", "pa-povray-", "pa-compare-", "pa-blender-", "pa-scene-",
                    "pa-groups-", "pa-bpy-")


def scratch(prefix: str) -> tempfile.TemporaryDirectory:
    """A task's private temporary folder (0700, ``<prefix><pid>n<pid namespace>-…``: ``private.tagged``),
    in memory (/dev/shm) where there is room: a task writes its input bytes there for the libraries that
    read files, and on a disk that I/O is a large part of a comparison's CPU time. The pid and its
    namespace in the name let :func:`sweep_scratch` remove a killed run's, and only ours."""
    from phong_approx.core import private

    return tempfile.TemporaryDirectory(prefix=private.tagged(prefix), dir=scratch_root())


def sweep_scratch() -> list[str]:
    """Remove the scratch folders of our processes that are gone (a killed run or worker) from the
    scratch root, and their named semaphores (``private.sweep``: owner and pid checked)."""
    from phong_approx.core import private

    root = scratch_root() or tempfile.gettempdir()
    return private.sweep(root, SCRATCH_PREFIXES)


class TaskFailed(Exception):
    """A task's expected failure (bad input, a renderer's error, a crash): the message says why."""


class TaskSkipped(TaskFailed):
    """A file with nothing to compare (``scene_desc.NothingToRender``): its tasks end as a failure
    would, but the client records the file as skipped (its message says so: ``scene_desc.is_skipped``),
    not as an error of the run."""


def worker_name() -> str:
    """The Dask worker this runs on (its address), or ``this process`` outside a worker."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "this process"


PROGRESS_TOPIC = "phong-approx-progress"


def publish_progress(label: str, note: str) -> None:
    """Tell the client how far a long task is (``label``: the task's, ``note``: e.g. "45,000 instances
    read"); nothing outside a Dask worker. The client shows it beside the stage's bar."""
    try:
        from distributed import get_worker

        get_worker().log_event(PROGRESS_TOPIC, {"label": str(label), "note": str(note)})
    except (ImportError, ValueError):
        pass


def abilities() -> dict:
    """What this machine can run, without importing bpy: bpy's version, POV-Ray's path and version."""
    from importlib import metadata

    from phong_approx.core import povray_run

    # whether POV-Ray and the bpy host can be confined HERE: recorded from each worker, never assumed by the client
    out = {"bpy": None, "povray": None, "povray_version": None, "pid": os.getpid(),
           "confined": povray_run.sandbox_available(),
           # whether this worker's Python keeps the folder it was started in off sys.path
           "safe_path": bool(sys.flags.safe_path)}
    if importlib.util.find_spec("bpy") is not None:
        try:
            out["bpy"] = metadata.version("bpy")
        except metadata.PackageNotFoundError:
            out["bpy"] = "unknown"
    exe = os.environ.get("PHONG_APPROX_POVRAY") or "povray"
    out["povray"] = shutil.which(exe)
    if out["povray"]:
        from ..workers import povray

        try:
            out["povray_version"] = povray.povray_version()
        except (OSError, povray.PovrayMissing) as e:
            out["povray"], out["povray_error"] = None, str(e)
    return out


def lacks(needs: str) -> str | None:
    """What this worker lacks to run a task that needs ``needs`` ("bpy" or "povray"), or None."""
    a = abilities()
    if needs == "bpy" and not a["bpy"]:
        return "the bpy module (Blender as a Python module) is not installed in its Python"
    if needs == "povray" and not a["povray"]:
        return a.get("povray_error") or "povray is not on its PATH"
    return None


def require(needs: str, what: str) -> None:
    """Fail a task that landed on a worker unable to run it, naming the worker and what it lacks."""
    why = lacks(needs)
    if why:
        raise TaskFailed(f"worker {worker_name()} cannot run {what}: {why}")
