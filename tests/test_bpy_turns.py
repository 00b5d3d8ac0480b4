"""A bpy task waits for its worker's bpy host outside the worker's thread pool (issue 23), so a
comparison does not wait behind a render; the ``bpy_host`` resource keeps one bpy task per host;
the host's requests go in stage priority order. On a real Dask scheduler and worker."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from distributed import Client, LocalCluster
from phong_pipeline.client.executor import HOST_RESOURCE
from phong_pipeline.stages.bpy_host import Turns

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
