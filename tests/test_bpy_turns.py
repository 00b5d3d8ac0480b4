"""A bpy task waits for its worker's bpy host outside the worker's thread pool (issue 23), so a
comparison does not wait behind a render; the ``bpy_host`` resource keeps one bpy task per host;
the host's requests go in stage priority order; one comparison computes at a time per worker,
the next waiting outside the pool; a wave of POV-Ray tasks starts together. On a real Dask
scheduler and worker."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from distributed import Client, LocalCluster
from phong_pipeline.client.executor import HOST_RESOURCE
from phong_pipeline.stages.bpy_host import Turns

TIERS = {"cluster"}  # every test here starts a Dask cluster in this process (tests/tiers.py)

HOLD_S = 30


def _hold(started: str, release: str, leave: bool) -> bool:
    """A bpy task's shape: it leaves the thread pool (or not: the control), then waits on another
    process; here, for the file ``release``."""
    from phong_pipeline.stages import leave_thread_pool

    if leave:
        assert leave_thread_pool() and leave_thread_pool()  # a second call is a no-op that says so
    Path(started).touch()
    deadline = time.monotonic() + HOLD_S
    while not Path(release).exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    return Path(release).exists()


def _quick() -> str:
    return "done"


def _wait_for(path: Path, s: float = HOLD_S) -> bool:
    deadline = time.monotonic() + s
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    return path.exists()


@pytest.fixture(scope="module")
def client():
    # one worker, one thread, the embedded cluster's resource: any task that runs while another
    # holds the thread is one that left the pool
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                      resources=dict(HOST_RESOURCE)) as cluster, Client(cluster) as c:
        yield c


@pytest.mark.parametrize("leave", [True, False], ids=["left-the-pool", "control-kept-the-thread"])
def test_a_pure_task_runs_while_a_bpy_task_waits(client, tmp_path, leave):
    started, release = tmp_path / "started", tmp_path / "release"
    held = client.submit(_hold, str(started), str(release), leave, resources=HOST_RESOURCE, pure=False)
    assert _wait_for(started)
    quick = client.submit(_quick, pure=False)
    try:
        if leave:
            assert quick.result(timeout=HOLD_S) == "done"
            assert not held.done()  # it ran while the bpy task still waited
        else:  # the control: the only thread is taken, the comparison waits behind the render
            time.sleep(1.5)
            assert not quick.done()
    finally:
        release.touch()
    assert held.result(timeout=HOLD_S) is True
    assert quick.result(timeout=HOLD_S) == "done"


@pytest.mark.parametrize("counted", [True, False], ids=["by-resource", "control-uncounted"])
def test_one_bpy_task_per_host(client, tmp_path, counted):
    """Having left the pool, a bpy task no longer holds the worker's thread: the resource is what
    keeps a second one (which would wait for the same host) off that worker while the first runs."""
    res = HOST_RESOURCE if counted else None
    first = client.submit(_hold, str(tmp_path / "s1"), str(tmp_path / "r1"), True, resources=res, pure=False)
    assert _wait_for(tmp_path / "s1")
    second = client.submit(_hold, str(tmp_path / "s2"), str(tmp_path / "r2"), True, resources=res, pure=False)
    try:
        if counted:
            assert client.submit(_quick, pure=False).result(timeout=HOLD_S) == "done"
            assert not (tmp_path / "s2").exists()
        else:  # the control: the second starts at once, beside the first
            assert _wait_for(tmp_path / "s2", 10)
    finally:
        (tmp_path / "r1").touch()
        assert first.result(timeout=HOLD_S) is True
        assert _wait_for(tmp_path / "s2")  # and once the first is done, it runs
        (tmp_path / "r2").touch()
        assert second.result(timeout=HOLD_S) is True


def test_the_hosts_requests_go_by_priority_then_arrival():
    turns, order, threads = Turns(), [], []
    with turns.turn(0):  # the host is busy while the others arrive
        for i, prio in enumerate([0, 2, 1, 2, 0]):
            def ask(i=i, prio=prio):
                with turns.turn(prio):
                    order.append(i)
            threads.append(threading.Thread(target=ask))
            threads[-1].start()
            deadline = time.monotonic() + 10
            while turns.waiting() < i + 1 and time.monotonic() < deadline:  # arrived in this order
                time.sleep(0.005)
            assert turns.waiting() == i + 1
        assert order == []  # nobody while the host is taken
    for t in threads:
        t.join(10)
    # priority first (2, 2, 1, 0, 0), first come first within one
    assert order == [1, 3, 2, 0, 4]


def _compute(started: str, release: str, slot: bool) -> bool:
    """A comparison's shape: CPU work in the compute slot (or not: the control)."""
    import contextlib

    from phong_pipeline.stages import compute_slot

    with compute_slot() if slot else contextlib.nullcontext():
        Path(started).touch()
        return _wait_for(Path(release))


@pytest.fixture(scope="module")
def two_threads():
    # the embedded cluster's shape: two threads per worker (executor.THREADS)
    from phong_pipeline.client.executor import THREADS

    assert THREADS == 2
    with LocalCluster(n_workers=1, threads_per_worker=THREADS, processes=False, dashboard_address=None,
                      resources=dict(HOST_RESOURCE)) as cluster, Client(cluster) as c:
        yield c


@pytest.mark.parametrize("slot", [True, False], ids=["compute-slot", "control-no-slot"])
def test_one_comparison_at_a_time_and_the_other_thread_stays_free(two_threads, tmp_path, slot):
    c = two_threads
    a = c.submit(_compute, str(tmp_path / "a"), str(tmp_path / "ra"), slot, pure=False)
    assert _wait_for(tmp_path / "a")
    b = c.submit(_compute, str(tmp_path / "b"), str(tmp_path / "rb"), slot, pure=False)
    try:
        if slot:  # b waits for the slot outside the pool: the second thread runs anything else
            assert c.submit(_quick, pure=False).result(timeout=HOLD_S) == "done"
            assert not (tmp_path / "b").exists()
        else:  # the control: both compute at once, and nothing else finds a thread
            assert _wait_for(tmp_path / "b", 10)
            quick = c.submit(_quick, pure=False)
            time.sleep(1.5)
            assert not quick.done()
    finally:
        (tmp_path / "ra").touch()
        assert a.result(timeout=HOLD_S) is True
        assert _wait_for(tmp_path / "b")  # the slot free, b goes on
        (tmp_path / "rb").touch()
        assert b.result(timeout=HOLD_S) is True


def _wave_member(place: dict, delay: float, waves: bool) -> float:
    """A POV-Ray task's shape: its export takes ``delay`` s, then (with ``waves``) it waits for its
    wave; returns when it would start POV-Ray."""
    from phong_pipeline.stages import leave_thread_pool
    from phong_pipeline.stages.povray import wait_for_wave

    time.sleep(delay)
    if waves:
        leave_thread_pool()
        wait_for_wave(place, HOLD_S)
    return time.time()


@pytest.mark.parametrize("waves", [True, False], ids=["wave", "control-no-wave"])
def test_a_wave_starts_when_its_last_job_is_exported_or_has_failed(two_threads, waves):
    from distributed import Event
    from phong_pipeline.stages.povray import wave_event

    c = two_threads
    name = f"test-wave-{waves}-{time.time()}"
    places = [{"wave": name, "index": i, "size": 4} for i in range(4)]
    t0 = time.time()
    futs = [c.submit(_wave_member, places[i], d, waves, pure=False) for i, d in enumerate([0.0, 0.3, 1.2])]
    # the fourth never runs (its task failed): the client says so for it (client.executor)
    time.sleep(0.1)
    Event(wave_event(places[3]), client=c).set()
    starts = [f.result(timeout=HOLD_S) - t0 for f in futs]
    if waves:
        assert min(starts) >= 1.2 and max(starts) - min(starts) < 0.5 * 1.2, starts
    else:  # the control: each starts once its own export is done
        assert starts[0] < 0.6 <= starts[2], starts


def test_embedded_workers_keep_freed_memory_and_have_two_threads():
    """The embedded cluster's workers (and what they start) run with MALLOC_ENV, not Dask's own
    trim threshold, which is the control: the one the workers had before (64 kB)."""
    import os

    import dask
    from phong_pipeline.client import executor

    assert dask.config.get("distributed.nanny.pre-spawn-environ")["MALLOC_TRIM_THRESHOLD_"] == 65536
    cluster, security = executor.embedded_cluster(1)
    try:
        with Client(cluster, security=security) as c:
            got = c.run(lambda: {k: os.environ.get(k) for k in executor.MALLOC_ENV})
            (env,) = got.values()
            assert env == {k: str(v) for k, v in executor.MALLOC_ENV.items()}
            assert list(c.nthreads().values()) == [executor.THREADS]
    finally:
        cluster.close()
