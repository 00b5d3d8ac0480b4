"""`phong-approx run --scheduler`: a real `dask scheduler` and plain `dask worker` processes on 127.0.0.1.

* a --scheduler run gives the same records, metric for metric, as the embedded cluster;
* a worker SIGKILLed while it runs a task: Dask reschedules, the run completes, records equal;
* a worker without POV-Ray on its PATH gets no POV-Ray task (and one forced onto it fails with a
  message naming the worker and what it lacks: the guard's positive control);
* an unreachable scheduler: exit 2 within 30 s, a message naming the address, no traceback.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.run.cli import DASK_ARGS as ARGS
from tests.run.cli import EXE, REPO
from tests.run.cli import dask_run as run
from tests.run.cluster import Cluster
from tests.run.records import differences, records


def workers_of(cache: Path, kind: str) -> set:
    return {json.loads(m.read_text()).get("worker") for m in (cache / kind).rglob("manifest.json")}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dask")
    c = Cluster(tmp)
    try:
        c.start_scheduler()
        c.start_worker("w1")
        c.start_worker("w2")
        c.names = c.wait_workers(2)
        yield c
    finally:
        c.stop()


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    out = tmp_path_factory.mktemp("embedded") / "out"
    p = run([*ARGS, "--out", str(out)])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out


def test_scheduler_run_equals_embedded(cluster, embedded, tmp_path):
    out = tmp_path / "out"
    p = run([*ARGS, "--out", str(out), "--scheduler", cluster.address])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert f"scheduler {cluster.address}: 2 workers" in p.stderr.splitlines()[0]
    a, b = records(embedded), records(out)
    assert a.keys() == b.keys() and len(a) == 2 * 3 * 2
    assert not differences(a, b)
    assert all(r["status"] == "ok" for r in b.values())
    # the work really ran on the cluster's workers (which of the two takes what is Dask's choice:
    # with one POV-Ray run per scene, one worker may take every render), and the run knew both
    used = workers_of(out / "cache", "blender") | workers_of(out / "cache", "compare") | workers_of(out / "cache", "povray")
    assert used and used <= set(cluster.names.values()), used
    prov = json.loads((out / "results.json").read_text())["provenance"]
    assert prov["cluster"]["scheduler"] == cluster.address and prov["cluster"]["workers"] == 2
    assert set(prov["cluster"]["abilities"]) == set(cluster.names.values())
    # the environment variable does the same as the option
    out2 = tmp_path / "env"
    p = subprocess.run([str(EXE), "run", *ARGS, "--out", str(out2), "--cache", str(out / "cache")],
                       capture_output=True, text=True, cwd=REPO,
                       env=dict(os.environ, PHONG_APPROX_SCHEDULER=cluster.address), timeout=300)
    assert p.returncode == 0 and not differences(records(out2), b)


def test_worker_without_povray_gets_no_povray_task(cluster, embedded, tmp_path):
    env = dict(os.environ, PATH=str(REPO / ".venv" / "bin"))  # no /usr/bin: no povray
    cluster.start_worker("nopov", env=env)
    names = cluster.wait_workers(3)
    nopov = names["nopov"]
    try:
        out = tmp_path / "out"
        p = run([*ARGS, "--out", str(out), "--scheduler", cluster.address])
        assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
        assert not differences(records(out), records(embedded))
        pov_workers = workers_of(out / "cache", "povray")
        assert pov_workers and nopov not in pov_workers
        # …while the run knew it (it was asked what it can run, and it has no POV-Ray): which other
        # work it gets is Dask's choice (with one POV-Ray run per scene, the others may take it all)
        abilities = json.loads((out / "results.json").read_text())["provenance"]["cluster"]["abilities"]
        assert nopov in abilities and not abilities[nopov].get("povray") and abilities[nopov].get("bpy")
        # positive control: a POV-Ray task forced onto it fails, naming the worker and what it lacks
        from phong_pipeline.stages import TaskFailed, povray

        with cluster.client() as c:
            f = c.submit(povray.povray_task, {"files": {}}, "spheres", "beauty", 8, 8, False, 10.0,
                         workers=[nopov], allow_other_workers=False, pure=False)
            with pytest.raises(TaskFailed) as e:
                f.result(timeout=60)
        assert nopov in str(e.value) and "povray is not on its PATH" in str(e.value)
    finally:
        cluster.kill("nopov")


def _set_status(status: str, dask_worker=None) -> None:
    """Pause a worker (it takes no new task; its memory monitor, which would resume it at once,
    is told not to) or let it run again."""
    from distributed.core import Status

    mm = dask_worker.memory_manager
    if status == "paused":
        mm.saved_pause_fraction, mm.memory_pause_fraction = mm.memory_pause_fraction, False
    else:
        mm.memory_pause_fraction = getattr(mm, "saved_pause_fraction", mm.memory_pause_fraction)
    dask_worker.status = Status[status]


def _transitions(keys, dask_scheduler=None):
    """(key, from, to, time) of the scheduler's transition log for ``keys``."""
    keys = set(keys)
    return [(str(t[0]), t[1], t[2], t[-1]) for t in dask_scheduler.transition_log if t[0] in keys]


def test_killed_worker_loses_nothing(cluster, embedded, tmp_path):
    victim = cluster.start_worker("victim")
    names = cluster.wait_workers(3)
    out = tmp_path / "out"
    e = dict(os.environ)
    e.pop("PHONG_APPROX_SCHEDULER", None)
    proc = subprocess.Popen([str(EXE), "run", *ARGS, "--out", str(out), "--scheduler", cluster.address],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=e, cwd=REPO)
    killed = False
    others = [a for n, a in names.items() if n != "victim"]
    try:
        with cluster.client() as c:
            # the others paused: the run's first tasks go to the victim, whatever Dask would choose
            import cloudpickle

            cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers lack this module
            c.run(_set_status, "paused", workers=others)
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline and proc.poll() is None:
                held = c.processing(workers=[names["victim"]]).get(names["victim"])
                if held:
                    time.sleep(0.3)  # well inside its task
                    cluster.kill("victim")
                    killed = time.time()
                    break
                time.sleep(0.05)
            c.run(_set_status, "running", workers=others)  # they take the victim's work over
        stdout, stderr = proc.communicate(timeout=600)
        # the scheduler's own log: a task the victim held was still processing when it died, and was
        # then computed elsewhere (it had not finished before the kill)
        with cluster.client() as c:
            log = c.run_on_scheduler(_transitions, list(held)) if killed else []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert killed, f"the victim worker never got a task; {proc.returncode}: {stderr[-1500:]}"
    lost = [k for k, start, finish, when in log if start == "processing" and finish != "memory" and when >= killed - 1]
    assert lost, log
    assert any(k in lost and finish == "memory" and when > killed for k, _, finish, when in log), log
    assert victim.returncode == -9
    assert proc.returncode == 0, stdout[-3000:] + stderr[-3000:]
    assert not differences(records(out), records(embedded))


def test_embedded_cluster_is_silent_unless_verbose(tmp_path):
    args = ["--scenes", "spheres", "--methods", "exact", "--resolution", "24x16", "--quiet"]
    quiet = run([*args, "--out", str(tmp_path / "q")])
    loud = run([*args, "--out", str(tmp_path / "v"), "--verbose"])
    assert quiet.returncode == 0 and loud.returncode == 0, quiet.stderr[-2000:] + loud.stderr[-2000:]
    assert "distributed." not in quiet.stderr and quiet.stderr.strip() == ""
    assert "distributed." in loud.stderr  # the positive control: Dask's own log lines, asked for


def test_unreachable_scheduler_exits_2(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    addr = f"tcp://127.0.0.1:{port}"
    p = run([*ARGS, "--out", str(tmp_path / "out"), "--scheduler", addr], timeout=120)  # ends by itself
    assert p.returncode == 2, p.stdout[-2000:] + p.stderr[-2000:]
    assert addr in p.stderr and "--scheduler" in p.stderr
    assert "cannot reach the Dask scheduler" in p.stderr and ("timed out" in p.stderr.lower() or "OSError" in p.stderr)
    assert "Traceback" not in p.stderr + p.stdout
