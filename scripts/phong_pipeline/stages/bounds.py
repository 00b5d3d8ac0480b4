"""The machine's bounds on a run: how many POV-Ray processes and Blender requests work at once, and their memory.

A batch of many files would otherwise start whatever is ready: every POV-Ray process a worker may
run (12 each, for the small jobs whose runs mostly wait) and every bpy host's request, whatever
their size. :func:`slot` bounds them instead, on the whole cluster:

* **the count**: at most ``--jobs`` processes of a kind work at once, POV-Ray runs (``"povray"``)
  and Blender requests (``"bpy"``: a bpy host's build, extraction or render, or a ``--blender``
  binary's), each kind a Dask ``Semaphore`` named for the run;
* **the memory**: each reserves its estimated peak (:func:`povray_bytes`, :func:`bpy_bytes`) from the
  run's memory budget (``--memory-budget``), and waits until the reservations of the others leave
  room. The budget is a Dask ``Semaphore`` of :data:`UNITS` leases (a lease is ``budget / UNITS``
  bytes); a process takes its leases under a Dask ``Lock``, so that two never each hold part of
  what they need and wait for the rest. A process whose estimate alone is over the budget is its
  scene's failure, naming the option (:func:`over_budget`); the rest of the batch goes on.

Dask's leases expire when the worker holding them dies (``distributed.scheduler.locks.lease-timeout``),
so a killed worker's slots come back. Outside a Dask worker (a task called directly), or when the
run has no bounds (``--no-bounds``: :data:`worker_limits.BOUNDS` is None), nothing waits.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading

from . import TaskFailed, worker_limits

UNITS = 64  # leases of the memory budget: a lease is budget / UNITS bytes
OPTION = "--memory-budget"

# the estimates: what a process holds at its peak, from the scene's size (conservative round figures,
# checked against the peak resident sizes of the built-in scenes and the shared corpus: docs/benchmarks)
POVRAY_BASE = 48 << 20  # a POV-Ray 3.7 process with a small scene
POVRAY_PER_TRIANGLE = 200  # a mesh2 with normals, parsed and bounded
POVRAY_PER_PIXEL = 48  # its frame buffers, the image written
BPY_BASE = 640 << 20  # a bpy host with bpy imported and a small file open
BPY_PER_TRIANGLE = 400  # Blender's mesh, its evaluated copy and Cycles' BVH
BPY_PER_PIXEL = 256  # the render's passes and AOVs, float32
BPY_PER_FILE_BYTE = 32  # an extraction, before the triangles are known: the .blend's size decompressed, evaluated


def povray_bytes(triangles: int, pixels: int, frames: int = 1) -> int:
    """A POV-Ray run's estimated peak: ``triangles`` after instancing, ``frames`` of ``pixels``."""
    return int(POVRAY_BASE + POVRAY_PER_TRIANGLE * max(0, triangles) + POVRAY_PER_PIXEL * max(0, pixels) * max(1, frames))


def bpy_bytes(triangles: int = 0, pixels: int = 0, file_bytes: int = 0) -> int:
    """A Blender request's estimated peak: a render of ``triangles`` at ``pixels``, or an extraction of a
    .blend of ``file_bytes``."""
    return int(BPY_BASE + BPY_PER_TRIANGLE * max(0, triangles) + BPY_PER_PIXEL * max(0, pixels)
               + BPY_PER_FILE_BYTE * max(0, file_bytes))


def settings() -> dict | None:
    """The run's bounds in this worker (``{"run", "jobs", "memory_budget"}``), or None: no bounds."""
    return worker_limits.BOUNDS


def _gib(n: float) -> str:
    return f"{n / 2**30:.2f} GB" if n >= 2**28 else f"{n / 2**20:.0f} MB"


def over_budget(what: str, nbytes: int, budget: int) -> str:
    """The message of a process whose estimate alone is over the run's memory budget."""
    return (f"{what}: needs about {_gib(nbytes)} of memory (estimated from the scene's size), over the memory "
            f"budget of {_gib(budget)} ({OPTION}; raise it to render this scene)")


def share(b: dict | None = None) -> int | None:
    """What one worker's idle bpy host may keep resident: the budget over ``--jobs`` (None: no budget)."""
    b = settings() if b is None else b
    if not b or not b.get("memory_budget"):
        return None
    return int(b["memory_budget"]) // max(1, int(b["jobs"]))


def _in_worker() -> bool:
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return False
    return True


_SEMAPHORES: dict = {}
_LOCK = threading.Lock()


def _semaphore(name: str, leases: int):
    """This process' ``Semaphore`` of that name (one instance per name: it refreshes its leases)."""
    from distributed import Semaphore

    with _LOCK:
        if name not in _SEMAPHORES:
            _SEMAPHORES[name] = Semaphore(max_leases=int(leases), name=name)
        return _SEMAPHORES[name]


def units(nbytes: int, budget: int) -> int:
    """The leases of the memory budget a reservation of ``nbytes`` takes (at least one, at most all)."""
    return min(UNITS, max(1, math.ceil(nbytes * UNITS / budget)))


def check(nbytes: int, what: str) -> None:
    """Fail (:class:`TaskFailed`, :func:`over_budget`) a process whose estimate alone is over the run's
    memory budget, before any of its work; nothing without a budget."""
    b = settings()
    if b and b.get("memory_budget") and nbytes > b["memory_budget"]:
        raise TaskFailed(over_budget(what, nbytes, int(b["memory_budget"])))


@contextlib.contextmanager
def slot(kind: str, nbytes: int, what: str, guess: bool = False):
    """Hold one of the run's ``kind`` slots and ``nbytes`` of its memory budget while the block runs
    (module doc); raise :class:`TaskFailed` (naming ``what`` and ``--memory-budget``) when ``nbytes``
    alone is over the budget. A ``guess`` (an estimate from a file's size alone, before its triangles
    are known) is never a failure: at most the whole budget, it waits until it runs alone. The count
    is taken first: a process holding memory never waits."""
    b = settings()
    if guess and b and b.get("memory_budget"):
        nbytes = min(int(nbytes), int(b["memory_budget"]))
    check(nbytes, what)
    if not b or not _in_worker():
        yield
        return
    budget = b.get("memory_budget")
    count = _semaphore(f"{b['run']}-{kind}", b["jobs"])
    count.register()
    count.acquire()
    memory, held = None, 0
    try:
        if budget:
            from distributed import Lock

            memory = _semaphore(f"{b['run']}-memory", UNITS)
            memory.register()
            with Lock(f"{b['run']}-memory-lock"):
                for _ in range(units(nbytes, int(budget))):
                    memory.acquire()
                    held += 1
        yield
    finally:
        for _ in range(held):
            memory.release()
        count.release()


def request_bytes(op: str, args: dict) -> int:
    """A request's estimated peak memory (:func:`bpy_bytes`) where its caller gives none: an
    extraction from its .blend's size (a compressed one's times :data:`COMPRESSED`), anything else a
    small file's."""
    size = 0
    if op == "extract":
        try:
            size = os.path.getsize(args["blend"])
            with open(args["blend"], "rb") as f:
                if not f.read(7).startswith(b"BLENDER"):  # zstd or gzip
                    size *= COMPRESSED
        except (OSError, KeyError, TypeError):
            pass
    return bpy_bytes(file_bytes=size)


COMPRESSED = 4  # a compressed .blend's size to its data's, roughly (meshes compress 3-5×)


def tree_rss(pid: int) -> int:
    """The resident memory of process ``pid`` and every descendant, bytes (a confined host is bubblewrap
    over bubblewrap over Python: the outer process alone holds next to nothing)."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(d))
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        total += rss(p) or 0
        todo += children.get(p, [])
    return total


def rss(pid: int) -> int | None:
    """A process' resident memory (``VmRSS``), bytes; None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None
