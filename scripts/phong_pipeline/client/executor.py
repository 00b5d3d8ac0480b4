"""Runs a plan's tasks on Dask distributed: an embedded cluster by default, any cluster by address.

* Embedded: a ``LocalCluster`` of ``--jobs`` worker processes with two threads each (bpy runs in
  each worker's child process, its bpy host; one thread for a comparison, one free to start the
  next render: :data:`THREADS`), and no Dask log lines
  unless ``--verbose``. Whoever can reach a Dask scheduler can run code on its workers, so this one
  listens on 127.0.0.1 only, over TLS with a key and certificate made for the run
  (``Security.temporary()``: a client without them is refused), and has no dashboard unless
  ``--dashboard`` (then on 127.0.0.1 too). Its workers' scratch (``local_directory``) is a private
  folder made for it (``pa-dask-<pid>n<ns>-…``, inside the run's own temporary folder, ``run``), never
  a ``dask-scratch-space`` someone else may have made.
* ``--scheduler ADDRESS``: plain ``dask worker ADDRESS --nthreads 1`` processes started from the
  project's venv. Nothing is preloaded and no shared filesystem is assumed: tasks get their inputs
  as bytes (cached inputs are scattered from the client) and return bytes. A ``tls://`` address
  uses Dask's own TLS settings (its config file, or ``--tls-ca-file/--tls-cert/--tls-key``); a
  ``tcp://`` address that is not loopback is refused unless ``--insecure-transport``, and then a
  warning on the first line (:mod:`.transport`).

Workers differ: each is asked once what it can run (:func:`phong_pipeline.stages.abilities`), and a
task that needs bpy or POV-Ray is restricted to the workers that have it *in the version the cache
keys were made with*. Tasks that no worker can run fail at once with a message naming the workers
and what each lacks. A killed worker's tasks are rescheduled by Dask on the others; a task that
fails (a renderer's error, a Blender crash in the bpy host) is one failed result, the rest go on.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
import time
import uuid
import warnings

from distributed.diagnostics.plugin import WorkerPlugin
from phong_approx.core import child_proc, povray_run, private

from .. import limits
from ..cli import UsageError
from ..stages import povray as povray_stage
from ..stages.registry import get as stage
from .plan import Ref, TaskSpec, load_input, task_function
from .transport import (  # noqa: F401 (UNENCRYPTED: this module's too)
    UNENCRYPTED,
    plain_tcp_warning,
    scheme_and_host,
)

CONNECT_TIMEOUT_S = 15
# the embedded cluster's workers each have one bpy host; a bpy task holds it from start to end,
# also once it has left its worker's thread pool (stages.leave_thread_pool), so the scheduler
# gives a worker one bpy task at a time and the next to whichever host is free
HOST_RESOURCE = {"bpy_host": 1}
# ... and two threads, of which the comparisons (CPU-bound, seconds each) take one at most
# (stages.compute_slot): a render or POV-Ray task always finds the other free to start on, so a
# worker's bpy host never waits idle behind a comparison holding the thread. Not a Dask resource: a resource-bound task the worker cannot start
# yet holds back every resource-bound task below it (the bpy tasks would hold back comparisons)
THREADS = 2
# glibc: arrays below 64 MB from the heap, and up to 256 MB of freed heap kept (embedded_cluster)
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": 64 << 20, "MALLOC_TRIM_THRESHOLD_": 256 << 20}
SCRATCH_PREFIX = "pa-dask-"  # the embedded cluster's local_directory: private.make_dir
CONTROL_SCATTER_ENV = "PHONG_APPROX_CONTROL_SCATTER"  # = 1: inputs scattered on --scheduler too (as before)


def client_security(cfg):
    """Dask ``Security`` for ``--scheduler``: the ``--tls-*`` files if given, else Dask's config
    (``distributed.comm.tls.*``), which is also what a ``Security()`` without arguments reads."""
    from distributed.security import Security

    files = {k: v for k, v in (("tls_ca_file", cfg.tls_ca_file), ("tls_client_cert", cfg.tls_cert),
                               ("tls_client_key", cfg.tls_key)) if v}
    if files:
        return Security(require_encryption=True, **files)
    return Security()


def _quiet_dask(verbose: bool):
    level = logging.INFO if verbose else logging.CRITICAL
    for name in ("distributed", "dask", "tornado", "bokeh"):
        logging.getLogger(name).setLevel(level)
    if not verbose:  # e.g. "Port 8787 is already in use" when another cluster runs on the machine
        warnings.filterwarnings("ignore", module=r"distributed(\.|$)")


def embedded_cluster(jobs: int, verbose: bool = False, dashboard: bool = False, local_directory: str | None = None):
    """(``LocalCluster``, ``Security``): the embedded cluster as ``run`` makes it (module doc):
    ``jobs`` one-thread worker processes on 127.0.0.1, TLS with credentials made now, no dashboard
    and no HTTP route unless ``dashboard``; the workers' and nannies' scratch in ``local_directory``
    (a private folder: Dask's default, ``$TMPDIR/dask-scratch-space``, is whoever made it first's,
    and Dask purges and reuses what it finds there). A client must be given the ``Security``."""
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    # PYTHONSAFEPATH must be in the environment the worker processes start with; the env= below
    # is applied only once they run (child_proc.guard_imports)
    child_proc.guard_imports()
    security = Security.temporary()  # a key and certificate of this run's, in memory only
    # Dask always starts an HTTP server beside the scheduler and each worker; without
    # --dashboard it serves no route (its /info and /json/identity.json name the scheduler)
    routes = {} if dashboard else {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
    # the workers' (and their bpy hosts', POV-Rays') glibc keeps freed memory for the next image:
    # Dask's own MALLOC_TRIM_THRESHOLD_ of 64 kB gives it back at once, and every array is then
    # faulted in anew (most of the comparisons' kernel time; docs/benchmarks)
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **MALLOC_ENV}
    with dask.config.set({**routes, "distributed.nanny.pre-spawn-environ": environ}):  # handed to the workers
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=THREADS, processes=True, host="127.0.0.1",
                               security=security, protocol="tls://", dashboard_address="127.0.0.1:0",
                               scheduler_kwargs={"dashboard": dashboard},
                               # one bpy host per worker: its tasks wait for it outside the thread
                               # pool, so the scheduler counts them by this resource (HOST_RESOURCE)
                               resources=dict(HOST_RESOURCE), local_directory=local_directory,
                               silence_logs=logging.INFO if verbose else logging.CRITICAL)
    return cluster, security


class Limits(WorkerPlugin):
    """Sets the run's worker-scope limits (:mod:`phong_pipeline.limits`; in a worker
    :data:`phong_pipeline.stages.worker_limits.LIMITS`) in every worker, present and future, and the
    batch's ``bounds`` (stages.bounds)."""

    name = "phong-approx-limits"

    def __init__(self, **values):
        self.values = dict(values)

    def setup(self, worker=None):
        from ..stages import worker_limits

        values = dict(self.values)
        worker_limits.BOUNDS = values.pop("bounds", None)
        worker_limits.LIMITS.update(values)


class Executor:
    """``with Executor(cfg, versions, progress) as ex: ex.run(plan, on_done)``."""

    def __init__(self, cfg, versions: dict, progress):
        self.cfg, self.versions, self.progress = cfg, versions, progress
        self.client = self.cluster = None
        self.scratch: str | None = None  # the embedded cluster's private scratch folder
        self.info: dict = {}
        self.token = uuid.uuid4().hex[:8]
        self.timeline: dict | None = None  # the run's tasks as Dask ran them (cfg.timeline): :func:`timeline`

    # --- the cluster ---------------------------------------------------------------------------

    def __enter__(self):
        import dask
        from distributed import Client

        _quiet_dask(self.cfg.verbose)
        # a long Cycles render keeps a worker's thread busy: not a reason for Dask to complain
        dask.config.set({"distributed.admin.tick.limit": "1h"})
        t0 = time.perf_counter()
        if self.cfg.scheduler:
            addr = self.cfg.scheduler
            warning = plain_tcp_warning(addr)
            if warning:
                self.progress.log(warning)
            try:
                self.client = Client(addr, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False,
                                     security=client_security(self.cfg))
            except (OSError, TimeoutError, ValueError, TypeError) as e:
                hint = ("; a tls:// scheduler needs TLS credentials: --tls-ca-file, --tls-cert and --tls-key, "
                        "or Dask's config (distributed.comm.tls)" if scheme_and_host(addr)[0] == "tls" else "")
                raise UsageError(f"cannot reach the Dask scheduler at {addr!r} (--scheduler): "
                                 f"{type(e).__name__}: {e}{hint}") from None
        else:
            # every task straight to a worker, which runs its ready tasks by priority (the stages' ``priority``):
            # with Dask's default queuing, the scene builds (tasks without inputs) waited at the
            # scheduler behind whole comparisons already on the workers, and the last scene's
            # chain became the run's tail
            dask.config.set({"distributed.scheduler.worker-saturation": "inf"})

            if not private.shared_tmp_control():
                self.scratch = private.make_dir(SCRATCH_PREFIX, tempfile.gettempdir())
            self.cluster, security = embedded_cluster(self.cfg.jobs, self.cfg.verbose, self.cfg.dashboard,
                                                      self.scratch)
            self.client = Client(self.cluster, set_as_default=False, security=security)
            if self.cfg.dashboard:
                self.progress.log(f"dashboard: {self.cluster.dashboard_link}")
        workers = self.client.scheduler_info()["workers"]
        if not workers:
            self.__exit__(None, None, None)
            raise UsageError(f"the Dask scheduler at {self.cfg.scheduler!r} has no workers: start some with "
                             f"`.venv/bin/dask worker {self.cfg.scheduler} --nthreads 1`")
        from ..stages import abilities, bpy_sandbox

        self.client.register_plugin(Limits(**{lim.key: getattr(self.cfg, lim.key)
                                              for lim in limits.of_scope(limits.WORKER)},
                                           bounds=self.bounds(len(workers))))
        self.info = self.client.run(abilities)
        for what, warning in (("povray", povray_run.UNCONFINED_WARNING), ("bpy", bpy_sandbox.UNCONFINED_WARNING)):
            unconfined = sorted(a for a, i in self.info.items() if i.get(what) and not i.get("confined"))
            if unconfined and self.cfg.allow_unconfined:
                self.progress.log(f"warning: --allow-unconfined: {warning} (worker"
                                  f"{'s' if len(unconfined) > 1 else ''} {', '.join(unconfined)})")
        self.start_s = time.perf_counter() - t0
        if self.cfg.scheduler:
            self.progress.log(f"scheduler {self.cfg.scheduler}: {len(self.info)} worker"
                              f"{'s' if len(self.info) != 1 else ''}")
        return self

    def __exit__(self, *exc):
        try:
            if self.client is not None:
                self.client.close(timeout=10)
        except Exception:  # a cluster going away while we close is not a run's error
            pass
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=20)
            except Exception:
                pass
        self.client = self.cluster = None
        if self.scratch:
            shutil.rmtree(self.scratch, ignore_errors=True)
            self.scratch = None
        return False

    def bounds(self, workers: int | None = None) -> dict | None:
        """The batch's bounds (stages.bounds) as the workers get them, or None with ``--no-bounds``:
        ``--jobs`` processes of each kind at once (on a ``--scheduler`` cluster, as many as it has
        ``workers``: --jobs is this machine's), within the memory budget, under names of this run."""
        if not getattr(self.cfg, "bounds", True):
            return None
        jobs = max(1, int(workers or 0)) if self.cfg.scheduler else int(self.cfg.jobs)
        return {"run": f"phong-approx-{self.token}", "jobs": jobs, "memory_budget": getattr(self.cfg, "memory_budget", None)}

    def describe(self) -> dict:
        return {"scheduler": self.cfg.scheduler or "embedded LocalCluster", "workers": len(self.info),
                "start_s": round(self.start_s, 3),
                "abilities": {a: {k: v for k, v in i.items() if k != "pid"} for a, i in self.info.items()}}

    def route(self, needs: str | None) -> tuple[list | None, str]:
        """(workers able to run a task that ``needs`` this, why the others cannot); None = any."""
        if needs is None:
            return None, ""
        want = {"bpy": ("bpy", self.versions.get("bpy"), "bpy"),
                "povray": ("povray_version", self.versions.get("povray"), "POV-Ray")}[needs]
        ok, why = [], []
        for addr, i in sorted(self.info.items()):
            have = i.get(want[0])
            if have and not i.get("confined") and not self.cfg.allow_unconfined:  # POV-Ray's or the bpy host's
                why.append(f"worker {addr} cannot confine {want[2] if needs == 'povray' else 'the bpy host'} "
                           "(bubblewrap is missing there or may not create namespaces; --allow-unconfined runs it "
                           "anyway)")
            elif have and have == want[1]:
                ok.append(addr)
            elif have:
                why.append(f"worker {addr} has {want[2]} {have}, the run needs {want[1]}")
            else:
                why.append(f"worker {addr} has no {want[2]}" + (f" ({i['povray_error']})" if i.get("povray_error")
                                                                 else ""))
        return ok, "; ".join(why)

    # --- running the plan ----------------------------------------------------------------------

    def run(self, plan, on_done) -> None:
        """Submit every task of ``plan``; ``on_done(spec, result, error_message)`` as each completes.
        With ``cfg.timeline``, Dask's task stream of the run is kept in :attr:`timeline`."""
        if not getattr(self.cfg, "timeline", False):
            return self._run(plan, on_done)
        from distributed import get_task_stream

        t0 = time.time()
        with get_task_stream(client=self.client) as ts:
            self._run(plan, on_done)
        self.timeline = timeline(ts.data, t0, time.time())

    def _run(self, plan, on_done) -> None:
        from distributed import as_completed

        running: dict = {}  # node key -> future of the task producing it
        derived: dict = {}
        scattered: dict = {}
        futs: dict = {}
        unrun: dict = {}  # node key -> why its task was never submitted (no worker could run it)

        def resolve(a):
            if isinstance(a, dict):  # Dask finds futures inside lists and dicts of a task's arguments
                return {k: resolve(v) for k, v in a.items()}
            if isinstance(a, list | tuple):
                return type(a)(resolve(v) for v in a)
            if not isinstance(a, Ref):
                return a
            if a.key in running:
                if a.via is None:
                    return running[a.key]
                if (a.key, a.via) not in derived:
                    derived[(a.key, a.via)] = self.client.submit(task_function(a.via), running[a.key],
                                                                 key=f"{a.via}-{a.key[:16]}-{self.token}")
                return derived[(a.key, a.via)]
            if a.key in unrun:
                raise _NotRun(unrun[a.key])
            if a not in scattered:
                scattered[a] = self._send(load_input(plan, a))
            return scattered[a]

        for spec in plan.tasks:
            self.progress.stage(stage(spec.stage).label, sum(1 for t in plan.tasks if t.stage == spec.stage))
        self._follow_progress()
        # POV-Ray tasks in waves (povray_waves): each names its wave's Events, set by the tasks
        # once exported; one a task cannot set (it failed, or was never sent) is set here instead
        gate = {}  # id(POV-Ray task) -> its place in its wave
        # bounded (the default), at most --jobs POV-Rays run at once: a task takes the next free
        # slot once exported, and no export waits for another's (a big file's held back the rest)
        waves = [] if getattr(self.cfg, "bounds", True) else povray_waves(plan.tasks, wave_size(self.info))
        for i, wave in enumerate(waves):
            gate.update({id(t): {"wave": f"phong-approx-{self.token}-povray-{i}", "index": j, "size": len(wave)}
                         for j, t in enumerate(wave)})

        def exported(spec) -> None:
            from distributed import Event

            if id(spec) in gate:
                Event(povray_stage.wave_event(gate[id(spec)]), client=self.client).set()

        for spec in plan.tasks:
            workers, why = self.route(spec.needs)
            try:
                if workers is not None and not workers:
                    raise _NotRun(f"no worker can run {spec.stage} tasks: {why}")
                kwargs = {k: resolve(a) for k, a in spec.kwargs.items()}
            except _NotRun as e:  # it, and every task that needs its result, fail with that message
                unrun.update(dict.fromkeys(spec.nodes, str(e)))
                exported(spec)
                on_done(spec, None, str(e))
                self.progress.advance(stage(spec.stage).label, note=spec.label)
                continue
            fut = self.client.submit(task_function(spec.fn), **kwargs, key=f"{spec.stage}-{spec.nodes[0][:16]}-"
                                     f"{self.token}", workers=workers, allow_other_workers=False, pure=False,
                                     priority=stage(spec.stage).priority,
                                     resources=HOST_RESOURCE if spec.needs == "bpy" and not self.cfg.scheduler else None,
                                     **({"start_after": gate[id(spec)]} if id(spec) in gate else {}))
            for k in spec.nodes:
                running[k] = fut
            futs[fut] = spec
        for fut in as_completed(list(futs), loop=self.client.loop):
            spec = futs.pop(fut)
            if fut.status == "finished":
                on_done(spec, fut.result(), None)
            else:
                exported(spec)  # its wave does not wait for it
                on_done(spec, None, _message(spec, fut))
            self.progress.advance(stage(spec.stage).label, note=spec.label)
        scattered.clear()


    def _send(self, value):
        """A future of ``value``, an input read on the client (a user's file, a cached result).

        On a cluster of your own (``--scheduler``) a worker is a machine that may go away mid-run, and
        data scattered to it goes with it for good (Dask: "lost scattered data, which can't be
        recovered"): every task needing it would fail. So the value travels inside a task of its own
        (:func:`given`), whose specification the scheduler keeps: a worker lost, the task runs again on
        another. The embedded cluster's workers share this process' machine; there the value is
        scattered (the scheduler, in this process, does not hold a copy of every input for the run).
        :data:`CONTROL_SCATTER_ENV` = 1 scatters on any cluster (the positive control: as before)."""
        if self.cfg.scheduler and os.environ.get(CONTROL_SCATTER_ENV) != "1":
            return self.client.submit(given, value, pure=False, key=f"input-{uuid.uuid4().hex[:12]}-{self.token}",
                                      priority=100)
        return self.client.scatter([value], hash=False)[0]

    def _follow_progress(self) -> None:
        """Show the long tasks' own progress (stages.publish_progress) beside their stage's bar."""
        from ..stages import PROGRESS_TOPIC

        def show(event):
            msg = event[1] if isinstance(event, tuple | list) and len(event) == 2 else {}
            if isinstance(msg, dict) and msg.get("note"):
                self.progress.note(str(msg["note"]))

        self.client.subscribe_topic(PROGRESS_TOPIC, show)


def wave_size(info: dict) -> int:
    """POV-Ray tasks per wave (:func:`povray_waves`): as many as the workers that can run them run at
    once (stages.povray.in_flight each)."""
    return povray_stage.in_flight() * max(1, sum(1 for i in info.values() if i.get("povray")))


def povray_waves(tasks, size: int) -> list:
    """The POV-Ray tasks in waves of ``size``, in plan order. A task exports its scene at once, then
    waits for the rest of its wave to have exported too (``stages.povray.povray_task``'s
    ``start_after``): a POV-Ray run is ~85 % waiting on its own message polling, so started
    together their waits overlap, and the stage takes about the time of one run rather than the
    spread of the extractions and exports. Nothing else waits: the bpy hosts do every extraction before the renders, which the
    comparisons need as well."""
    pov = [t for t in tasks if t.stage == "povray"]
    size = max(1, int(size))
    return [pov[i:i + size] for i in range(0, len(pov), size)]


def given(value):
    """The task that hands a worker an input read on the client (:meth:`Executor._send`)."""
    return value


class _NotRun(Exception):
    """A task that cannot be submitted: no worker can run it, or an input's task was not submitted."""


def _message(spec: TaskSpec, fut) -> str:
    from ..stages import TaskFailed

    try:
        e = fut.exception()
    except Exception as x:  # cancelled: the cluster went away
        return f"{spec.stage} task {spec.label} was not run: {type(x).__name__}: {x}"
    if isinstance(e, TaskFailed):
        return str(e)
    if e is None:  # no error of its own: an input was lost (a worker holding scattered data died)
        return f"{spec.stage} task {spec.label} was not run: its input was lost with a worker ({fut.status})"

    name = type(e).__name__
    if name == "KilledWorker":
        return f"{spec.stage} task {spec.label}: the workers running it died ({e})"
    return f"{spec.stage} task {spec.label} failed: {name}: {e}"


def timeline(stream: list, t0: float, t1: float) -> dict:
    """Dask's task stream (``get_task_stream``) as the run's timeline: each task's stage (its key's
    prefix), worker and compute span in seconds from the run's start, the run's length, and each
    stage's busy time (the union of its spans) and summed compute."""
    tasks = []
    for t in stream:
        for ss in t.get("startstops") or ():
            if ss.get("action") == "compute":
                key = str(t.get("key"))
                tasks.append({"key": key, "stage": key.split("-", 1)[0], "worker": str(t.get("worker")),
                              "start": ss["start"] - t0, "stop": ss["stop"] - t0})
    tasks.sort(key=lambda x: x["start"])
    stages: dict = {}
    for x in tasks:
        stages.setdefault(x["stage"], []).append((x["start"], x["stop"]))
    return {"seconds": t1 - t0, "tasks": tasks,
            "stages": {st: {"tasks": len(sp), "compute_s": sum(b - a for a, b in sp), "busy_s": _union(sp),
                            "first_start": min(a for a, _ in sp), "last_stop": max(b for _, b in sp)}
                       for st, sp in stages.items()}}


def _union(spans) -> float:
    """The length of the union of ``(start, stop)`` spans."""
    total, end = 0.0, None
    for a, b in sorted(spans):
        if end is None or a > end:
            total, end = total + (b - a), b
        elif b > end:
            total, end = total + (b - end), b
    return total
