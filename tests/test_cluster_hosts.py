"""A cluster across hosts: `dask scheduler` and `dask worker`s in network namespaces of their own, over TLS.

Three hosts on one LAN (tests/run/hosts.py), each with its own network namespace, address and files:
the scheduler, worker ``a`` and worker ``b``; a fourth, ``foreign``, holds a worker whose certificate
comes from another CA. The client (``phong-approx run --scheduler tls://…``) runs in the test's own
namespace, which reaches them only over the LAN. No shared file system: each host sees its own folder
as ``/tmp`` and none of the client's folders, so the .blend, the built scenes and the cached inputs
can only reach a worker over the network.

* the workers see neither the client's folders nor each other's (and the test process does: the control);
* the foreign worker is refused by the scheduler (its handshake fails; a worker of the right CA on the same
  kind of host joins: the control), and the run completes on the two others;
* worker ``a`` is SIGKILLed while it runs a task (the scheduler's transition log: the task was
  processing when it died, and was computed on ``b`` afterwards);
* the records equal a local run's (the embedded cluster), to Cycles' run-to-run noise.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from phong_pipeline.client.executor import CONTROL_SCATTER_ENV

from tests.pipeline import suite
from tests.run.cli import DASK_ARGS, EXE, REPO
from tests.run.cli import dask_run as run
from tests.run.hosts import Lan, issue, make_ca
from tests.run.records import differences, records

TIERS = {"cluster", "blender", "povray"}
DASK = REPO / ".venv" / "bin" / "dask"
PORT = 8786
WAIT_S = 240  # a loaded 2-core machine: every wait is for an event, bounded by this


def _tls(folder: Path, name: str) -> list:
    return ["--tls-ca-file", f"{folder}/ca.pem", "--tls-cert", f"{folder}/{name}.pem", "--tls-key", f"{folder}/{name}.key"]


def _wait(what: str, ok, timeout=WAIT_S, step=0.2):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = ok()
        if got:
            return got
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _set_status(status: str, dask_worker=None) -> None:
    """Pause a worker (it takes no new task; its memory monitor is told not to resume it) or let it run."""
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


def _read_marker() -> str:
    return Path("/tmp/host-name").read_text()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A user's .blend in the client's folder (which no host sees)."""
    client = tmp_path_factory.mktemp("client")
    blend = client / "user" / "tiny.blend"
    blend.parent.mkdir()
    suite.run_script(REPO / "tests" / "pipeline" / "make_tiny_blend.py", blend)
    return blend


@pytest.fixture(scope="module")
def args(tiny):
    return [*DASK_ARGS, "--blend", str(tiny)]


@pytest.fixture(scope="module")
def local(args, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "out"
    p = run([*args, "--out", str(out)])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def hosts(tiny, tmp_path_factory):
    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.fail("this test makes network and mount namespaces: it needs root and util-linux's unshare")
    tmp = tmp_path_factory.mktemp("hosts")
    client = tiny.parent.parent
    # every folder of the test run (the client's, the CA's, the other hosts'), wherever pytest keeps them
    with Lan(tmp, hide=(tmp_path_factory.getbasetemp(),)) as lan:
        sched, a, b, foreign = (lan.add_host(n) for n in ("sched", "a", "b", "foreign"))
        ca = make_ca(tmp / "pki", "ca")
        other = make_ca(tmp / "pki", "other-ca")  # a CA the scheduler does not know
        for name, h in lan.hosts.items():
            shutil.copy(ca["cert"], h["folder"] / "ca.pem")  # every host trusts our CA …
            (h["folder"] / "host-name").write_text(name)
            issue(other if name == "foreign" else ca, h["folder"], name, h["ip"])  # … the foreign one is of another
        issue(ca, client, "client")
        shutil.copy(ca["cert"], client / "ca.pem")
        address = f"tls://{sched['ip']}:{PORT}"
        lan.start("sched", [DASK, "scheduler", "--host", sched["ip"], "--port", PORT, "--no-dashboard",
                            "--protocol", "tls", *_tls("/tmp", "sched"), "--scheduler-file", "/tmp/scheduler.json"],
                  tmp / "sched.log")
        _wait("the scheduler", lambda: (sched["folder"] / "scheduler.json").is_file())
        procs = {}

        def start_worker(name):
            ip = lan.hosts[name]["ip"]
            procs[name] = lan.start(name, [DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--name", name,
                                           "--no-dashboard", "--host", ip, "--local-directory", "/tmp/scratch",
                                           *_tls("/tmp", name)], tmp / f"{name}-{len(lan.procs)}.log")

        for name in ("a", "b", "foreign"):
            start_worker(name)
        from distributed import Client
        from distributed.security import Security

        security = Security(tls_ca_file=str(client / "ca.pem"), tls_client_cert=str(client / "client.pem"),
                            tls_client_key=str(client / "client.key"), require_encryption=True)

        def connect():
            return Client(address, timeout="60s", set_as_default=False, security=security)

        import cloudpickle

        cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the hosts lack this module
        with connect() as c:
            c.wait_for_workers(2, timeout=WAIT_S)
            names = {w["name"]: addr for addr, w in c.scheduler_info(n_workers=-1)["workers"].items()}
        yield {"lan": lan, "start_worker": start_worker, "address": address, "names": names, "procs": procs, "client": client, "tmp": tmp,
               "connect": connect, "tls": _tls(client, "client")}


def test_hosts_share_no_files_and_talk_over_the_lan(hosts, tiny):
    lan, names = hosts["lan"], hosts["names"]
    assert set(names) == {"a", "b"}, names
    for n in ("a", "b"):  # each worker listens on its own host's address
        assert names[n].startswith(f"tls://{lan.hosts[n]['ip']}:"), names
    with hosts["connect"]() as c:
        seen = c.run(os.path.exists, str(tiny))
        own = c.run(_read_marker)
    assert os.path.exists(tiny)  # the control: the client has it
    assert seen == {names["a"]: False, names["b"]: False}, seen  # the workers do not
    assert own == {names["a"]: "a", names["b"]: "b"}, own  # each its own /tmp


def test_foreign_certificate_is_refused(hosts):
    log, ip = hosts["tmp"] / "sched.log", hosts["lan"].hosts["foreign"]["ip"]
    # the scheduler's own log: the foreign worker's handshake reached it and failed on its certificate
    # (that worker trusts our CA: only the scheduler's check of its certificate can stop it)
    refused = f"TLS handshake failed with remote 'tls://{ip}:"
    line = _wait("the scheduler's refusal", lambda: next((x for x in log.read_text().splitlines() if refused in x),
                                                          None), step=1)
    assert "certificate verify failed" in line, line
    assert hosts["procs"]["foreign"].poll() is None  # still trying: never let in
    with hosts["connect"]() as c:
        workers = {w["name"] for w in c.scheduler_info(n_workers=-1)["workers"].values()}
    assert workers == {"a", "b"}, workers  # a and b, of our CA, on the same kind of host: the control


def _run_killing_a(hosts, args, out, env=None) -> dict:
    """``phong-approx run`` on the hosts; ``b`` paused until ``a`` (which then gets the first tasks) is
    SIGKILLed inside one. The run's output, when ``a`` was killed, and the scheduler's log of what ``a`` held."""
    names, procs = hosts["names"], hosts["procs"]
    e = dict(os.environ, **(env or {}))
    e.pop("PHONG_APPROX_SCHEDULER", None)
    killed, held, stdout, stderr, proc = False, None, "", "", None
    try:
        with hosts["connect"]() as c:
            c.run(_set_status, "paused", workers=[names["b"]])  # the run's first tasks (and inputs) go to a
            proc = subprocess.Popen([str(EXE), "run", *args, "--out", str(out), "--scheduler", hosts["address"],
                                     *hosts["tls"]], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=e,
                                    cwd=REPO)
            deadline = time.monotonic() + WAIT_S
            while time.monotonic() < deadline and proc.poll() is None:
                # a stage's task (seconds long), not an input's (Executor._send: done at once)
                held = [k for k in c.processing(workers=[names["a"]]).get(names["a"], ())
                        if not str(k).startswith("input-")]
                if held:
                    time.sleep(0.3)  # well inside its task
                    os.kill(procs["a"].pid, signal.SIGKILL)
                    killed = time.time()
                    break
                time.sleep(0.05)
            c.run(_set_status, "running", workers=[names["b"]])  # b takes a's work over
        stdout, stderr = proc.communicate(timeout=900)
        with hosts["connect"]() as c:
            log = c.run_on_scheduler(_transitions, list(held)) if killed else []
            left = {w["name"] for w in c.scheduler_info(n_workers=-1)["workers"].values()}
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
    assert killed, f"worker a never got a task; {proc.returncode}: {stderr[-1500:]}"
    assert procs["a"].wait(timeout=60) == -signal.SIGKILL
    lost = [k for k, start, finish, when in log if start == "processing" and finish != "memory" and when >= killed - 1]
    assert lost, log
    assert any(k in lost and finish == "memory" and when > killed for k, _, finish, when in log), log
    assert left == {"b"}, left  # a is gone, the foreign worker never came
    return {"rc": proc.returncode, "stdout": stdout, "stderr": stderr}


def test_killed_worker_run_equals_local(hosts, local, args):
    names, out = hosts["names"], hosts["client"] / "out"
    p = _run_killing_a(hosts, args, out)
    assert p["rc"] == 0, p["stdout"][-3000:] + p["stderr"][-3000:]
    assert p["stderr"].splitlines()[0] == f"scheduler {hosts['address']}: 2 workers", p["stderr"][:500]
    res = json.loads((out / "results.json").read_text())
    assert set(res["provenance"]["cluster"]["abilities"]) == {names["a"], names["b"]}
    a, b = records(local), records(out)
    assert len(a) == 3 * 3 * 2 and all(r["status"] == "ok" for r in b.values()), b
    assert not differences(a, b)


def test_control_scattered_input_is_lost_with_its_worker(hosts, local, args):
    """The positive control of the inputs sent inside tasks: scattered as before, the user's .blend lives
    on the worker it was scattered to, and killing that worker fails the file for good."""
    hosts["start_worker"]("a")
    with hosts["connect"]() as c:
        c.wait_for_workers(2, timeout=WAIT_S)
        hosts["names"] = {w["name"]: addr for addr, w in c.scheduler_info(n_workers=-1)["workers"].items()}
    assert set(hosts["names"]) == {"a", "b"}, hosts["names"]
    out = hosts["client"] / "control"
    p = _run_killing_a(hosts, args, out, env={CONTROL_SCATTER_ENV: "1"})
    assert p["rc"] != 0, p["stderr"][-2000:]
    assert "lose scattered data, which can't be recovered" in (hosts["tmp"] / "sched.log").read_text()
    recs = records(out)
    failed = {k for k, r in recs.items() if r["status"] != "ok"}
    assert failed and {k[0] for k in failed} == {"tiny.blend"}, failed
    assert all("its input was lost with a worker" in recs[k]["message"] for k in failed), [recs[k] for k in failed]
    built = {k: r for k, r in recs.items() if k[0] != "tiny.blend"}  # the built-in scenes' tasks ran again
    assert not differences({k: v for k, v in records(local).items() if k[0] != "tiny.blend"}, built)
