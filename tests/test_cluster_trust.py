"""Who may use the pipeline's Dask clusters (docs/security.md).

* the embedded cluster listens on 127.0.0.1 over TLS with credentials made for the run: a plain
  client from another process, a client speaking plain TCP to its port and a TLS client with other
  credentials are all refused, and its HTTP server (no --dashboard) serves nothing; the positive
  control is a plain ``LocalCluster`` as the pipeline made it before, which runs the other process'
  function and gives its workers' addresses away on ``/info/main/workers.html``, on every interface;
* ``--scheduler tls://…`` with ``--tls-ca-file/--tls-cert/--tls-key`` runs on a real TLS `dask
  scheduler` and its workers; a ``tcp://`` address that is not loopback is refused (exit 2, before
  any connection) unless ``--insecure-transport``, which makes it a warning on the first line.
"""

from __future__ import annotations

import json
import operator
import subprocess
import sys
import time
import urllib.error
import urllib.request
from types import SimpleNamespace

import pytest
from phong_pipeline.client import executor
from phong_pipeline.client.progress import Progress

from tests.run.cli import DASK_ARGS as ARGS
from tests.run.cli import dask_run as run
from tests.run.cluster import Cluster, tls_files

ATTACK = """
import sys
from distributed import Client
from distributed.security import Security
addr, how = sys.argv[1], sys.argv[2]
sec = Security.temporary() if how == "other-cert" else None
with Client(addr, timeout="10s", security=sec) as c:
    print("RAN", c.submit(sum, [20, 22]).result())
"""


def attack(address: str, how: str = "plain") -> subprocess.CompletedProcess:
    """Another local process tries to run a function on the scheduler at ``address``."""
    return subprocess.run([sys.executable, "-c", ATTACK, address, how], capture_output=True, text=True, timeout=120)


def http_get(host: str, port: int, path: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(f"http://{host}:{port}{path}", timeout=10) as r:
            return r.status, r.read().decode(errors="replace")
    except urllib.error.HTTPError as e:
        return e.code, ""


def http_sockets(server) -> list[tuple]:
    return [s.getsockname()[:2] for s in server._sockets.values()]


@pytest.mark.cluster
def test_embedded_cluster_refuses_other_processes():
    cfg = SimpleNamespace(jobs=1, scheduler=None, verbose=False, dashboard=False, memory_bytes=1 << 33,
                          allow_unconfined=False, allow_external_paths=False)
    with executor.Executor(cfg, {}, Progress(quiet=True)) as ex:
        addr = ex.cluster.scheduler_address
        assert addr.startswith("tls://127.0.0.1:"), addr
        for how, target in (("plain", addr), ("plain", addr.replace("tls://", "tcp://")), ("other-cert", addr)):
            p = attack(target, how)
            assert p.returncode != 0 and "RAN" not in p.stdout, (how, target, p.stdout, p.stderr[-2000:])
        assert ex.client.submit(operator.add, 20, 22).result() == 42  # the run's own client works
        http = http_sockets(ex.cluster.scheduler.http_server)
        assert http and all(h == "127.0.0.1" for h, _ in http), http
        assert "dashboard" not in ex.describe() and ex.cluster.scheduler.services.keys() <= {"dashboard"}
        for path in ("/json/identity.json", "/info/main/workers.html", "/status"):
            assert http_get(*http[0], path)[0] == 404, path
        # the workers (and whatever Python they start) put no working folder on sys.path
        assert set(ex.client.run(lambda: sys.flags.safe_path).values()) == {True}
        workers_http = ex.client.run(lambda dask_worker: http_sockets(dask_worker.http_server))
        assert all(h == "127.0.0.1" for socks in workers_http.values() for h, _ in socks), workers_http


@pytest.mark.cluster
def test_control_a_plain_local_cluster_runs_anyones_code():
    from distributed import LocalCluster

    # the embedded cluster as it was made before (executor.py's arguments of that version)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        p = attack(cluster.scheduler_address)
        assert p.returncode == 0 and "RAN 42" in p.stdout, p.stderr[-2000:]
        (host, port), *_ = http_sockets(cluster.scheduler.http_server)
        assert host in ("0.0.0.0", "::")  # every interface
        status, body = http_get("127.0.0.1", port, "/info/main/workers.html")
        worker, *_ = cluster.scheduler.workers
        assert status == 200 and worker in body  # the cluster's addresses, to anyone who asks


@pytest.mark.cluster
def test_dashboard_only_on_request_and_on_loopback():
    cfg = SimpleNamespace(jobs=1, scheduler=None, verbose=False, dashboard=True, memory_bytes=1 << 33,
                          allow_unconfined=False, allow_external_paths=False)
    with executor.Executor(cfg, {}, Progress(quiet=True)) as ex:
        http = http_sockets(ex.cluster.scheduler.http_server)
        assert all(h == "127.0.0.1" for h, _ in http), http
        status, body = http_get(*http[0], "/json/identity.json")
        assert status == 200 and json.loads(body)["address"] == ex.cluster.scheduler_address


@pytest.mark.parametrize("address, warned", [
    ("tcp://10.1.2.3:8786", True), ("192.168.0.7:8786", True), ("tcp://127.0.0.1:8786", False),
    ("tcp://localhost:8786", False), ("tcp://[::1]:8786", False), ("tls://10.1.2.3:8786", False)])
def test_plain_tcp_warning(address, warned):
    w = executor.plain_tcp_warning(address)
    assert (w is not None) == warned, (address, w)
    if warned:
        assert executor.UNENCRYPTED in w and address in w


def test_scheduler_over_tls(tmp_path):
    files = tls_files(tmp_path)
    c = Cluster(tmp_path, tls=files)
    try:
        c.start_scheduler()
        assert c.address.startswith("tls://"), c.address
        c.start_worker("w1")
        c.wait_workers(1)
        tls = ["--tls-ca-file", str(files["ca"]), "--tls-cert", str(files["cert"]), "--tls-key", str(files["key"])]
        out = tmp_path / "out"
        p = run([*ARGS, "--scenes", "spheres", "--methods", "exact", "--out", str(out), "--scheduler", c.address,
                 *tls])
        assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
        assert p.stderr.splitlines()[0] == f"scheduler {c.address}: 1 worker"
        recs = json.loads((out / "results.json").read_text())["records"]
        assert recs and all(r["status"] == "ok" for r in recs)
        # positive control: without the credentials the same scheduler refuses the run (exit 2)
        p = run([*ARGS, "--scenes", "spheres", "--methods", "exact", "--out", str(tmp_path / "out2"),
                 "--scheduler", c.address], timeout=120)
        assert p.returncode == 2 and "--scheduler" in p.stderr, p.stderr[-2000:]
        assert attack(c.address).returncode != 0
    finally:
        c.stop()


def test_tls_options_need_a_tls_scheduler(tmp_path):
    ca = tmp_path / "ca.pem"
    ca.write_text("x")
    p = run([*ARGS, "--out", str(tmp_path / "o"), "--tls-ca-file", str(ca)], timeout=120)
    assert p.returncode == 2 and "--tls-ca-file" in p.stderr and "tls://" in p.stderr, p.stderr
    p = run([*ARGS, "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1", "--tls-ca-file", str(ca)],
            timeout=120)
    assert p.returncode == 2 and "tls://" in p.stderr, p.stderr


def test_plain_tcp_off_this_machine_is_refused_unless_insecure_transport(tmp_path):
    addr = "tcp://192.0.2.1:8786"  # TEST-NET-1: routable nowhere, so a connection would time out
    t0 = time.monotonic()
    p = run([*ARGS, "--out", str(tmp_path / "out"), "--scheduler", addr], timeout=120)
    assert p.returncode == 2, p.stderr[-2000:]
    assert time.monotonic() - t0 < executor.CONNECT_TIMEOUT_S  # refused before any connection is tried
    err = p.stderr.strip()
    assert err.startswith("phong-approx run: error: --scheduler tcp://192.0.2.1:8786: plain TCP"), err
    assert "--insecure-transport" in err and "tls://" in err and "cannot reach" not in err, err
    for loopback in ("tcp://127.0.0.1:1", "tcp://localhost:1"):  # this machine: not refused (nothing listens)
        p = run([*ARGS, "--out", str(tmp_path / "lo"), "--scheduler", loopback], timeout=120)
        assert p.returncode == 2 and "cannot reach the Dask scheduler" in p.stderr, p.stderr[-2000:]
    # control: with --insecure-transport the run goes on to connect, the warning on its first line
    p = run([*ARGS, "--out", str(tmp_path / "out"), "--scheduler", addr, "--insecure-transport"], timeout=120)
    assert p.returncode == 2, p.stderr[-2000:]
    assert p.stderr.splitlines()[0] == f"warning: --scheduler {addr}: {executor.UNENCRYPTED}", p.stderr
    assert "cannot reach the Dask scheduler" in p.stderr, p.stderr
