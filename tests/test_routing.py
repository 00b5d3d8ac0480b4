"""Dask routing (client.executor.Executor.route) by what each worker reported, and a scheduler
without workers: exit 2 naming it (a real `dask scheduler`)."""

from __future__ import annotations

from types import SimpleNamespace

from phong_pipeline.client import executor
from phong_pipeline.client.progress import Progress

from tests.run.cli import DASK_ARGS as ARGS
from tests.run.cli import dask_run as run
from tests.run.cluster import Cluster

WORKERS = {
    "tcp://a:1": {"bpy": "5.0.1", "povray": "/usr/bin/povray", "povray_version": "3.7.0.10", "confined": True},
    "tcp://b:1": {"bpy": "4.2.23", "povray": None, "povray_version": None, "confined": True},
    "tcp://c:1": {"bpy": None, "povray": "/usr/bin/povray", "povray_version": "3.7.0.8", "confined": True},
    "tcp://d:1": {"bpy": "5.0.1", "povray": "/usr/bin/povray", "povray_version": "3.7.0.10", "confined": False},
}


def ex(allow_unconfined=False):
    cfg = SimpleNamespace(allow_unconfined=allow_unconfined)
    e = executor.Executor(cfg, {"bpy": "5.0.1", "povray": "3.7.0.10"}, Progress(quiet=True))
    e.info = WORKERS  # what each worker's abilities() answered
    return e


def test_bpy_tasks_go_to_workers_with_the_runs_bpy_version():
    ok, why = ex().route("bpy")
    assert ok == ["tcp://a:1"]
    assert "worker tcp://b:1 has bpy 4.2.23, the run needs 5.0.1" in why and "worker tcp://c:1 has no bpy" in why
    # d has the run's bpy but no sandbox: it opens no user's file unless the run allows it unconfined
    assert "worker tcp://d:1 cannot confine the bpy host" in why and "--allow-unconfined" in why
    assert ex(allow_unconfined=True).route("bpy")[0] == ["tcp://a:1", "tcp://d:1"]


def test_povray_tasks_go_to_confined_workers_with_the_runs_version():
    ok, why = ex().route("povray")
    assert ok == ["tcp://a:1"]
    assert "tcp://b:1 has no POV-Ray" in why and "tcp://c:1 has POV-Ray 3.7.0.8, the run needs 3.7.0.10" in why
    assert "tcp://d:1 cannot confine POV-Ray" in why and "--allow-unconfined" in why
    assert ex(allow_unconfined=True).route("povray")[0] == ["tcp://a:1", "tcp://d:1"]
    assert ex().route(None) == (None, "")  # comparisons go anywhere


def test_scheduler_without_workers_exits_2(tmp_path):
    c = Cluster(tmp_path)
    try:
        c.start_scheduler()
        p = run([*ARGS, "--out", str(tmp_path / "out"), "--scheduler", c.address], timeout=300)
        assert p.returncode == 2, p.stdout[-2000:] + p.stderr[-2000:]
        assert f"the Dask scheduler at {c.address!r} has no workers" in p.stderr and "dask worker" in p.stderr
        assert "Traceback" not in p.stderr
    finally:
        c.stop()
