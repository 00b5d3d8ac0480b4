"""The run's bounds (stages.bounds) on a real Dask cluster: at most ``jobs`` processes of a kind hold
a slot at once, the memory budget admits what fits, a reservation over the budget is a message
naming --memory-budget; the control (no bounds) lets every task in at once. The option's parsing."""

from __future__ import annotations

import threading
import time

import pytest
from distributed import Client, LocalCluster
from phong_pipeline.cli import UsageError
from phong_pipeline.client import config
from phong_pipeline.stages import TaskFailed, bounds, worker_limits

TIERS = {"cluster"}  # the slot tests start a Dask cluster in this process (tests/tiers.py)

TASKS, THREADS, HOLD_S, WAIT_S = 6, 6, 0.3, 20
GB = 2**30
_inside = {"now": 0, "most": 0}
_count = threading.Lock()


def _hold(kind: str, nbytes: int, i: int, want: int, guess: bool = False) -> int:
    """A process's shape: wait for a slot outside the thread pool and hold it until ``want`` tasks
    are in (or ``WAIT_S`` passed), then ``HOLD_S`` more, in which a bound that let more in would show it."""
    from phong_pipeline.stages import leave_thread_pool

    leave_thread_pool()
    with bounds.slot(kind, nbytes, f"task {i}", guess=guess):
        with _count:
            _inside["now"] += 1
            _inside["most"] = max(_inside["most"], _inside["now"])
        end = time.monotonic() + WAIT_S
        while _inside["now"] < want and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(HOLD_S)
        with _count:
            _inside["now"] -= 1
    return i


@pytest.fixture(scope="module")
def client():
    # one in-process worker with more threads than tasks: the threads never bound them
    with LocalCluster(n_workers=1, threads_per_worker=THREADS, processes=False, dashboard_address=None) as cluster, \
            Client(cluster) as c:
        yield c


@pytest.fixture
def limits():
    """The test sets this process' bounds (``worker_limits.BOUNDS``); they are put back after."""
    saved = worker_limits.BOUNDS
    yield worker_limits
    worker_limits.BOUNDS = saved


def _most_at_once(client, kind, nbytes, want, n=TASKS, guess=False) -> int:
    """The most tasks in a slot at once, of ``n`` that each wait for ``want`` to be in."""
    _inside.update(now=0, most=0)
    futs = [client.submit(_hold, kind, nbytes, i, want, guess, pure=False) for i in range(n)]
    assert sorted(client.gather(futs)) == list(range(n))
    return _inside["most"]


@pytest.mark.parametrize("jobs", [1, 2])
def test_at_most_jobs_hold_a_slot_at_once(client, limits, jobs):
    limits.BOUNDS = {"run": f"test-count-{jobs}-{time.time()}", "jobs": jobs, "memory_budget": None}
    assert _most_at_once(client, "povray", 1 << 20, jobs) == jobs
    # the control: without bounds every task gets in (they all wait for each other)
    limits.BOUNDS = None
    assert _most_at_once(client, "povray", 1 << 20, TASKS) == TASKS


def test_the_kinds_have_slots_of_their_own(client, limits):
    """POV-Ray and Blender each have ``jobs`` slots: one of each runs beside the other at --jobs 1."""
    limits.BOUNDS = {"run": f"test-kinds-{time.time()}", "jobs": 1, "memory_budget": None}
    _inside.update(now=0, most=0)
    futs = [client.submit(_hold, kind, 1 << 20, i, 2, pure=False) for i, kind in enumerate(["povray", "bpy"] * 2)]
    client.gather(futs)
    assert _inside["most"] == 2


def test_the_memory_budget_admits_what_fits(client, limits):
    limits.BOUNDS = {"run": f"test-memory-{time.time()}", "jobs": TASKS, "memory_budget": GB}
    # the count allows all six: the memory allows floor(1 / 0.3) = 3 of 0.3 GB, and one of 0.6 GB
    assert _most_at_once(client, "povray", int(0.3 * GB), 3) == 3
    assert _most_at_once(client, "povray", int(0.6 * GB), 1) == 1
    assert _most_at_once(client, "povray", int(0.1 * GB), TASKS) == TASKS
    # a process alone over the budget: its message names the option; the others are untouched
    fut = client.submit(_hold, "povray", int(1.5 * GB), 9, 1, pure=False)
    with pytest.raises(TaskFailed, match=r"task 9: needs about 1\.50 GB .* over the memory budget of 1\.00 GB "
                                         r"\(--memory-budget"):
        fut.result()
    assert _most_at_once(client, "povray", int(0.6 * GB), 1, n=2) == 1  # the failed one held nothing


def test_a_guess_over_the_budget_waits_for_all_of_it(client, limits):
    """An estimate from a file's size alone (``guess``) is no failure: it takes the whole budget."""
    limits.BOUNDS = {"run": f"test-guess-{time.time()}", "jobs": TASKS, "memory_budget": GB}
    assert client.submit(_hold, "bpy", int(1.5 * GB), 7, 1, True, pure=False).result() == 7
    # while it holds the whole budget nothing else gets in: one at a time
    assert _most_at_once(client, "bpy", int(1.5 * GB), 1, n=3, guess=True) == 1
    # the control: the same figure, known, fails
    with pytest.raises(TaskFailed, match="over the memory budget"):
        client.submit(_hold, "bpy", int(1.5 * GB), 8, 1, pure=False).result()


def test_units_round_up_and_are_bounded():
    assert bounds.units(1, GB) == 1
    assert bounds.units(GB // 64, GB) == 1
    assert bounds.units(GB // 64 + 1, GB) == 2
    assert bounds.units(GB, GB) == 64
    assert bounds.units(int(0.3 * GB), GB) == 20


def test_outside_a_worker_nothing_waits(limits):
    limits.BOUNDS = {"run": "test-outside", "jobs": 1, "memory_budget": GB}
    with bounds.slot("povray", 1 << 20, "x"), bounds.slot("povray", 1 << 20, "y"):  # no second slot needed
        pass
    with pytest.raises(TaskFailed, match="--memory-budget"):  # the budget's check holds anywhere
        bounds.check(2 * GB, "z")


@pytest.mark.parametrize("text, want", [("12G", 12 * GB), ("800M", 800 << 20), ("1.5g", int(1.5 * GB)),
                                        ("512MB", 512 << 20), ("2GiB", 2 * GB), ("3", 3 * GB), (" 64m ", 64 << 20)])
def test_a_budget_is_a_size(text, want):
    assert config.parse_size(text, "--memory-budget") == want


@pytest.mark.parametrize("text", ["lots", "", "12X", "-1G", "1e3", "G", "10M"])
def test_a_bad_budget_names_the_option(text):
    class Args:
        memory_budget, no_bounds = text, False

    with pytest.raises(UsageError, match="--memory-budget"):
        config.parse_memory_budget(Args())


def test_the_default_budget_is_a_share_of_the_available_memory():
    class Args:
        memory_budget, no_bounds = None, False

    with open("/proc/meminfo") as f:
        avail = next(int(ln.split()[1]) * 1024 for ln in f if ln.startswith("MemAvailable:"))
    got = config.parse_memory_budget(Args())
    assert got == pytest.approx(0.75 * avail, rel=0.05)  # MemAvailable moves between the two reads
    Args.no_bounds = True
    assert config.parse_memory_budget(Args()) is None
    Args.memory_budget = "4G"
    with pytest.raises(UsageError, match="--memory-budget and --no-bounds"):
        config.parse_memory_budget(Args())


def test_a_process_trees_memory_counts_its_descendants():
    """A confined bpy host is bubblewrap over bubblewrap over Python: its memory is its tree's."""
    import os
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "import sys, time; x = bytearray(200 << 20); "
                              "x[::4096] = b'1' * len(x[::4096]); print(1, flush=True); time.sleep(60)"],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "1"  # its 200 MB are touched
        me = os.getpid()
        assert bounds.tree_rss(me) >= bounds.rss(me) + bounds.rss(child.pid) >= bounds.rss(me) + (150 << 20)
        assert bounds.rss(me) < bounds.tree_rss(me) - (150 << 20)  # the control: the process alone
    finally:
        child.kill()
        child.wait()
