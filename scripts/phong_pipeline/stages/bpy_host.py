"""bpy in a child process of the worker: crash isolation without paying Blender's start-up per task.

:func:`call` ``(op, args, what)`` sends one request to this process' *host*, a long-lived child
``python -m phong_pipeline.stages.bpy_host`` that imported bpy once and serves requests one at a
time. If Blender crashes (a SIGSEGV inside a user's file), the child dies, the request raises
:class:`~phong_pipeline.stages.TaskFailed` "Blender crashed (signal 11) while <what>" with Blender's
last messages, and the next request starts a new child. The worker itself never imports bpy, so
it stays up and Dask never retries the task on another worker (which would crash it too).

Protocol: one JSON line per request on the child's stdin, one JSON line per answer on the file
descriptor that was the child's stdout; the child moves its fd 1 onto stderr first, so Blender's
own chatter (which C code writes to fd 1) lands in the log, not in the answers. Requests name
files in the calling task's temporary folder (worker and child share its disk).

Confinement: the host runs in bubblewrap (:mod:`.bpy_sandbox`), which shows it our code, the
system and this worker's job folder for the host (:func:`workdir`, ``pa-bpy-<pid>n<ns>-<random>``,
0700, in the scratch root), the only place it can write; so a request's files must lie in that
folder (:func:`scratch` makes a task's folder there). Where bubblewrap cannot confine it, the host
is refused (:class:`~phong_pipeline.stages.TaskFailed` naming ``--allow-unconfined``) unless the
run allows it unconfined. Its memory limit is set by ``prlimit`` before bubblewrap starts.

Ops (run in the child): ``build`` (a built-in scene → .blend), ``extract`` (a .blend → scene.json +
arrays.npz) and ``render`` (render_blender jobs in this bpy). A host keeps the compare groups it
builds in a private folder of its own (``pa-groups-<pid>-<random>``, 0700, in its job folder) and
appends them into later files (``phong_approx.blender.comparison.use_group_library``), so a
file's render does not build the method groups anew.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import json
import os
import re
import select
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from phong_approx.core import child_proc

from . import (
    TaskFailed,
    TaskSkipped,
    bounds,
    bpy_sandbox,
    leave_thread_pool,
    registry,
    worker_limits,
    worker_name,
)

# the stage each request serves: its priority orders the requests waiting for the host
OP_STAGE = {"build": "scene", "extract": "extract", "render": "blender"}


class Turns:
    """One request at a time, the waiting ones in priority order (higher first; first come first
    within one). A task waits for the host outside its worker's thread pool
    (:func:`..stages.leave_thread_pool`), where Dask's priorities no longer order it: this keeps
    the registry's order (builds, extractions, renders) among the requests of one worker."""

    def __init__(self):
        self._cv = threading.Condition()
        self._busy = False
        self._waiting: list = []  # heap of (-priority, arrival)
        self._arrival = itertools.count()

    def waiting(self) -> int:
        """How many requests wait for their turn."""
        with self._cv:
            return len(self._waiting)

    @contextlib.contextmanager
    def turn(self, priority: int):
        me = (-priority, next(self._arrival))
        with self._cv:
            heapq.heappush(self._waiting, me)
            while self._busy or self._waiting[0] != me:
                self._cv.wait()
            heapq.heappop(self._waiting)
            self._busy = True
        try:
            yield
        finally:
            with self._cv:
                self._busy = False
                self._cv.notify_all()


_TURNS = Turns()
_HOST: dict = {}


def host_process():
    """This worker's bpy host (a ``subprocess.Popen``: bubblewrap where confined), or None before it starts."""
    return (_HOST.get("host") or {}).get("proc")
_CHILD: dict = {}  # the child's own state (its compare-group folder)


def _tail(f, n=12) -> str:
    try:
        f.flush()
        f.seek(0)
        lines = f.read().decode(errors="replace").splitlines()
    except (OSError, ValueError):
        return ""
    keep = [ln for ln in lines if ln.strip()][-n:]
    return "\n".join(keep)


def command() -> list[str]:
    """The host's command line: ``-P``, so the worker's working folder (wherever the user ran
    ``phong-approx run``) is not on its ``sys.path`` and a ``json.py`` there is never imported."""
    return [sys.executable, child_proc.SAFE_PATH_FLAG, "-m", "phong_pipeline.stages.bpy_host"]


WORKDIR_PREFIX = "pa-bpy-"
WORKDIR_ENV = "PHONG_APPROX_BPY_WORKDIR"  # the job folder, as the child is told it
_WORKDIR_LOCK = threading.Lock()


def workdir() -> str:
    """This worker's job folder for its bpy host (module doc): made once per process, kept across
    host restarts, removed by :func:`shutdown` or when the worker ends (a killed worker's by
    ``stages.sweep_scratch``)."""
    from phong_approx.core import private

    from . import scratch_root

    with _WORKDIR_LOCK:  # a worker's task threads start at once: one folder, the one its host sees
        d = _HOST.get("workdir")
        if d is None or not os.path.isdir(d):
            import atexit
            import shutil

            d = _HOST["workdir"] = private.make_dir(WORKDIR_PREFIX, scratch_root() or tempfile.gettempdir())
            atexit.register(shutil.rmtree, d, True)  # a worker that ends normally leaves nothing in /dev/shm
        return d


def scratch(prefix: str) -> tempfile.TemporaryDirectory:
    """A task's private folder inside the host's job folder (:func:`workdir`): files a request names."""
    from phong_approx.core import private

    return tempfile.TemporaryDirectory(prefix=private.tagged(prefix), dir=workdir())


def confinement(allow_unconfined: bool) -> bool:
    """True: the host runs in bubblewrap; False: unconfined, where the run allows it (or the tests'
    control asks for it); else :class:`TaskFailed` naming the option."""
    if bpy_sandbox.control_unconfined():
        return False
    if bpy_sandbox.available():
        return True
    if allow_unconfined:
        return False
    raise TaskFailed(f"worker {worker_name()} cannot confine the bpy host ({bpy_sandbox.UNCONFINED_WARNING}; "
                     f"install bubblewrap, or pass {worker_limits.RAISE_WITH['sandbox']} to run it unconfined)")


def host_command(env: dict, memory_bytes: int | None, allow_external: bool, confined: bool,
                 argv: list[str] | None = None) -> list[str]:
    """The host's whole command line (``argv``, default :func:`command`): confined, ``prlimit`` with
    its memory limit (inherited by bubblewrap and Blender), then the sandbox, whose environment is
    ``env``'s Python switches and ours (:func:`.bpy_sandbox.environment`); unconfined, ``argv`` alone."""
    from phong_approx.core import external, povray_run

    argv = command() if argv is None else argv
    if not confined:
        return argv
    inside = bpy_sandbox.environment(env[WORKDIR_ENV], {k: env[k] for k in (
        "PYTHONSAFEPATH", "PYTHONUNBUFFERED", external.ALLOW_ENV, WORKDIR_ENV) if k in env})
    return [*povray_run.limits_prefix(memory_bytes), *bpy_sandbox.prefix(env[WORKDIR_ENV], allow_external, env=inside),
            *argv]


def blender_wrap(blender: str, timeout_s: float | None, confined: bool):
    """``wrap(argv)`` for a ``--blender`` binary's batch (``workers.blender.render_batch``): the
    run's memory limit and a CPU-time limit (the time limit × the cores), set by ``prlimit``, and,
    when ``confined``, the host's sandbox with the binary's installation folder read-only."""
    from phong_approx.core import external, povray_run

    memory = worker_limits.LIMITS["memory_bytes"]
    allow_external = worker_limits.LIMITS["allow_external_paths"]
    cpu = float(timeout_s) * (os.cpu_count() or 1) if timeout_s else None
    limits = povray_run.run_limits(memory, cpu)
    if not confined:
        return lambda argv: [*limits, *argv]
    env = host_env(allow_external)
    inside = bpy_sandbox.environment(env[WORKDIR_ENV], {k: env[k] for k in ("PYTHONSAFEPATH", external.ALLOW_ENV)})
    sandbox = bpy_sandbox.prefix(env[WORKDIR_ENV], allow_external, env=inside,
                                 read_only=[str(Path(blender).resolve().parent)])
    return lambda argv: [*limits, *sandbox, *argv]


def host_env(allow_external: bool) -> dict:
    """The host's environment as the worker starts it (inside the sandbox, :func:`host_command` keeps part)."""
    from phong_approx.core import external

    env = child_proc.python_env()  # PYTHONSAFEPATH=1: the same for whatever Python it starts
    env.setdefault("PYTHONUNBUFFERED", "1")
    env[external.ALLOW_ENV] = "1" if allow_external else "0"  # --allow-external-paths
    env[WORKDIR_ENV] = workdir()
    return env


def _start(memory_bytes: int | None, allow_external: bool = False, confined: bool = True) -> dict:
    from . import sweep_scratch

    sweep_scratch()  # killed workers' job folders (and other scratch), before this host adds its own
    log = tempfile.TemporaryFile()
    env = host_env(allow_external)
    cmd = host_command(env, memory_bytes, allow_external, confined)
    # its own session: a kill reaches bubblewrap's inner processes too (povray_run.kill_group)
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, env=env,
                            text=True, bufsize=1, start_new_session=True)
    if not confined:
        # its address space: the run's --memory-limit, so one file cannot take the machine's memory (set
        # from outside, at once: a preexec_fn is unsafe in a worker's threaded process)
        child_proc.set_limits(proc.pid, memory_bytes)
    return {"proc": proc, "log": log, "memory_bytes": memory_bytes, "allow_external": allow_external,
            "confined": confined}


def _memory_hint(memory_bytes: int | None, text: str) -> str:
    """Where Blender ran out of its memory limit: the limit and the option that raises it."""
    if memory_bytes and re.search(r"MemoryError|out of memory|bad_alloc|cannot allocate|Calloc returns null|"
                                  r"Malloc returns null|failed to map segment", text, re.I):
        return (f" (Blender's memory limit is {memory_bytes / 2**30:g} GB of address space: "
                f"{worker_limits.RAISE_WITH['memory']} raises it)")
    return ""


def _read_line(host: dict, deadline: float | None) -> str | None:
    """The child's next answer line ("" at its end, None when ``deadline`` passes first). Read from
    the file descriptor with a buffer of our own: a buffered reader could hold the answer already
    while ``select`` waits for more."""
    import time

    fd = host["proc"].stdout.fileno()
    buf = host.setdefault("buf", b"")
    while b"\n" not in buf:
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        if left is not None and not select.select([fd], [], [], left)[0]:
            return None
        chunk = os.read(fd, 1 << 16)
        if not chunk:
            host["buf"] = b""
            return buf.decode(errors="replace")
        buf += chunk
    line, host["buf"] = buf.split(b"\n", 1)
    return line.decode(errors="replace") + "\n"


def _kill(p: subprocess.Popen) -> None:
    """Kill the host and its session (bubblewrap's processes, Blender) and reap it."""
    from phong_approx.core import povray_run

    if p.poll() is None:
        povray_run.kill_group(p)
    else:  # the host is gone: whatever it left in its session goes too
        try:
            os.killpg(p.pid, 9)
        except (ProcessLookupError, PermissionError):
            pass


def _stop(host: dict) -> None:
    p = host.get("proc")
    if p is not None and p.poll() is None:
        try:  # a clean end first: the child removes its compare-group folder
            p.stdin.close()
            p.wait(timeout=2)
        except (OSError, subprocess.TimeoutExpired):
            pass
    if p is not None:
        _kill(p)
    host.get("log") and host["log"].close()


class HostTimeout(TaskFailed):
    """The host gave no answer within the call's time limit: it was stopped (the next call starts a new one)."""


def call(op: str, args: dict, what: str, timeout: float | None = None, on_progress=None,
         nbytes: int | None = None) -> dict:
    """Run ``op`` in the host (started on first use, restarted after a crash); see the module doc.

    ``timeout`` (seconds): a request that gets no answer by then kills the host (a file that makes
    Blender hang costs that request only) and raises :class:`HostTimeout`. ``on_progress(msg)``
    gets the progress lines the request sends before its answer (``{"done", "what"}``). The request
    holds one of the run's Blender slots and ``nbytes`` (default :func:`.bounds.request_bytes`) of its memory
    budget while the host works (:func:`.bounds.slot`); a host that keeps more than its share of the
    budget resident afterwards is stopped (the next request starts a new one)."""
    import time

    guess = nbytes is None  # reckoned from the file's size alone: it waits for room, it never fails
    need = bounds.request_bytes(op, args) if guess else int(nbytes)
    if not guess:
        bounds.check(need, f"Blender {what}")
    # the host works, this task waits: the worker's thread is free for a comparison meanwhile
    leave_thread_pool()
    priority = registry.get(OP_STAGE[op]).priority if op in OP_STAGE else 0
    with _TURNS.turn(priority), bounds.slot("bpy", need, f"Blender {what}", guess=guess):  # one request at a time
        deadline = None if timeout is None else time.monotonic() + timeout
        host = _HOST.get("host")
        memory, ext = worker_limits.LIMITS["memory_bytes"], worker_limits.LIMITS["allow_external_paths"]
        confined = confinement(worker_limits.LIMITS["allow_unconfined"])
        if host is None or host["proc"].poll() is not None or (
                host["memory_bytes"], host["allow_external"], host["confined"]) != (memory, ext, confined):
            if host is not None:
                _stop(host)
            host = _HOST["host"] = _start(memory, ext, confined)
        proc = host["proc"]
        host["log"].seek(0)
        host["log"].truncate()
        try:
            proc.stdin.write(json.dumps({"op": op, "args": args}) + "\n")
            proc.stdin.flush()
            while True:
                line = _read_line(host, deadline)
                if line is None:
                    _kill(proc)  # hung (or just too slow): this request's time is up
                    _stop(host)
                    _HOST.pop("host", None)
                    raise HostTimeout(f"Blender gave no answer within {timeout:g} s while {what}; stopped")
                if not line.startswith('{"progress"'):
                    break
                if on_progress is not None:
                    on_progress(json.loads(line)["progress"])
        except (BrokenPipeError, OSError):
            line = ""
        if not line:  # the child died: Blender crashed (or was killed) during this request
            rc = proc.wait()
            tail = _tail(host["log"])
            _stop(host)
            _HOST.pop("host", None)
            if host["confined"] and rc > 128:  # bubblewrap exits 128 + the signal that ended the host
                rc = 128 - rc
            how = f"crashed (signal {-rc})" if rc < 0 else f"exited with status {rc}"
            raise TaskFailed(f"Blender {how} while {what}{_memory_hint(host['memory_bytes'], tail)}" +
                             (f"; its last messages:\n{tail}" if tail else ""))
        keep = bounds.share()
        if keep is not None and bounds.tree_rss(proc.pid) > keep:  # what it holds idle is the budget's too
            _stop(host)
            _HOST.pop("host", None)
    answer = json.loads(line)
    if answer.get("skipped"):  # nothing to render: not Blender's failure
        raise TaskSkipped(answer.get("message") or f"nothing to render while {what}")
    if not answer.get("ok"):
        msg = answer.get("message") or f"Blender failed while {what}"
        raise TaskFailed(msg + _memory_hint(host["memory_bytes"], msg))
    return answer["result"]


def shutdown() -> None:
    with _TURNS.turn(max(st.priority for st in registry.STAGES.values()) + 1):
        host = _HOST.pop("host", None)
        if host is not None:
            _stop(host)
        d = _HOST.pop("workdir", None)
        if d:
            import shutil

            shutil.rmtree(d, ignore_errors=True)


# --- the child ---------------------------------------------------------------------------------

def _op_build(name: str, blend: str) -> dict:
    import bpy
    from phong_approx.blender import scene_data

    from ..workers import scenes

    with scene_data.blender_quiet():
        scenes.build_scene(name)
        bpy.ops.wm.save_as_mainfile(filepath=blend, check_existing=False, compress=False, copy=True)
    return {}


def _op_extract(blend: str, out_dir: str, source: str, auto_camera: bool, aspect: float | None,
                scene_name: str | None = None, area_grid: int = 2) -> dict:
    from phong_approx.blender import instances, scene_data

    instances.PROGRESS["report"] = _CHILD.get("progress")

    data = scene_data.extract(blend, auto_camera=auto_camera, aspect=aspect, source=source, scene=scene_name,
                              area_grid=area_grid)
    scene_data.save(data, out_dir)
    return {"warnings": list(data.get("warnings", []))}


def _op_render(jobs: list) -> dict:
    from phong_approx.blender import comparison

    from ..workers import blender as render_blender

    if "groups" not in _CHILD:  # this host's compare groups, built once and appended in later files
        _CHILD["groups"] = group_library(os.environ.get(WORKDIR_ENV))
        comparison.use_group_library(_CHILD["groups"])
    return {"results": render_blender.render_batch(jobs)}


GROUPS_PREFIX = "pa-groups-"


def group_library(root: str | None = None) -> str:
    """A new private folder (``mkdtemp``: 0700, ``pa-groups-<pid>-<random>``) for the compare groups
    this host builds (``comparison.use_group_library``, which checks it again before each load), in
    ``root`` (the host's job folder; the worker swept the scratch root before starting it), else in
    the scratch root, whose scratch of processes that died without removing theirs is swept first."""
    from phong_approx.core import private

    from . import scratch_root, sweep_scratch

    if root:
        return private.make_dir(GROUPS_PREFIX, root)
    sweep_scratch()
    return private.make_dir(GROUPS_PREFIX, scratch_root() or tempfile.gettempdir())


OPS = {"build": _op_build, "extract": _op_extract, "render": _op_render}


def _watch_parent(ppid: int) -> None:
    """End this child when the worker that started it is gone (killed workers leave no orphans): its
    parent changes, or, inside the sandbox (whose PID namespace hides the worker; the parent is
    bubblewrap's), the worker's end of the request pipe hangs up. The worker writes a request only
    after the last answer, so a readable stdin while a request runs can only be that hang-up."""
    poll = select.poll()
    poll.register(sys.stdin.fileno(), select.POLLHUP | select.POLLERR)
    while os.getppid() == ppid and not poll.poll(500):
        pass
    _remove_groups()
    os._exit(3)


def _remove_groups() -> None:
    import shutil

    if "groups" in _CHILD:
        shutil.rmtree(_CHILD["groups"], ignore_errors=True)


def child_main() -> int:
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # Blender's console output to the log, never into the answers

    def progress(done: int, what: str) -> None:  # a line before the answer (call() relays it)
        answers.write(json.dumps({"progress": {"done": int(done), "what": str(what)}}) + "\n")
        answers.flush()

    _CHILD["progress"] = progress
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    for line in sys.stdin:
        req = json.loads(line)
        try:
            res = {"ok": True, "result": OPS[req["op"]](**req["args"])}
        except Exception as e:  # an expected failure: a message, and the child serves the next request
            from phong_approx.core.scene_desc import NothingToRender, SceneDataError

            msg = str(e) if isinstance(e, SceneDataError) else f"{type(e).__name__}: {e}"
            res = {"ok": False, "message": msg, "skipped": isinstance(e, NothingToRender)}
        answers.write(json.dumps(res, default=str) + "\n")
        answers.flush()
    _remove_groups()  # the worker closed our stdin: a clean end
    return 0


if __name__ == "__main__":
    code = child_main()
    sys.stdout.flush()
    os._exit(code)  # bpy's atexit handlers are slow and can crash at exit
