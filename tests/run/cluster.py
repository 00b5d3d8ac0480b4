"""A real Dask cluster for the tests: `dask scheduler` and `dask worker` processes on 127.0.0.1.

Every process is started here and ended by its PID (:meth:`Cluster.stop`), whatever the test did.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TIERS = {"cluster"}
DASK = REPO / ".venv" / "bin" / "dask"


def tls_files(folder: Path) -> dict:
    """A CA-signed key and certificate for a TLS cluster, as files (Dask's own ``Security.temporary``)."""
    from distributed.security import Security

    sec = Security.temporary()
    out = {}
    for name, text in (("ca", sec.tls_ca_file), ("cert", sec.tls_scheduler_cert), ("key", sec.tls_scheduler_key)):
        out[name] = Path(folder) / f"{name}.pem"
        out[name].write_text(text)
        out[name].chmod(0o600)
    return out


class Cluster:
    def __init__(self, tmp: Path, tls: dict | None = None):
        self.tmp = Path(tmp)
        self.procs: dict = {}  # name -> Popen
        self.address = None
        self.tls = tls  # tls_files(): the scheduler and workers speak TLS only

    def _tls_args(self) -> list:
        if not self.tls:
            return []
        return ["--tls-ca-file", str(self.tls["ca"]), "--tls-cert", str(self.tls["cert"]),
                "--tls-key", str(self.tls["key"])]

    def start_scheduler(self, timeout=60) -> str:
        sf = self.tmp / "scheduler.json"
        log = open(self.tmp / "scheduler.log", "w")
        self.procs["scheduler"] = subprocess.Popen(
            [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(sf), *(["--protocol", "tls", *self._tls_args()] if self.tls else [])],
            stdout=log, stderr=subprocess.STDOUT, cwd=self.tmp)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if sf.is_file():
                try:
                    self.address = json.loads(sf.read_text())["address"]
                    return self.address
                except (ValueError, KeyError):
                    pass
            assert self.procs["scheduler"].poll() is None, (self.tmp / "scheduler.log").read_text()
            time.sleep(0.1)
        raise AssertionError("the scheduler did not start")

    def start_worker(self, name: str, env: dict | None = None) -> subprocess.Popen:
        """A plain worker: `dask worker ADDRESS --nthreads 1` (no nanny, so its PID is the worker)."""
        log = open(self.tmp / f"{name}.log", "w")
        p = subprocess.Popen([str(DASK), "worker", self.address, "--nthreads", "1", "--no-nanny", "--name", name,
                              "--no-dashboard", "--local-directory", str(self.tmp / name), *self._tls_args()],
                             stdout=log, stderr=subprocess.STDOUT, env=env or dict(os.environ), cwd=self.tmp)
        self.procs[name] = p
        return p

    def client(self):
        from distributed import Client

        security = None
        if self.tls:
            from distributed.security import Security

            security = Security(tls_ca_file=str(self.tls["ca"]), tls_client_cert=str(self.tls["cert"]),
                                tls_client_key=str(self.tls["key"]), require_encryption=True)
        return Client(self.address, timeout="20s", set_as_default=False, security=security)

    def wait_workers(self, n: int, timeout=90) -> dict:
        """{name: address} once ``n`` workers are connected."""
        with self.client() as c:
            c.wait_for_workers(n, timeout=timeout)
            return {w["name"]: a for a, w in c.scheduler_info(n_workers=-1)["workers"].items()}

    def log(self, name: str) -> str:
        p = self.tmp / f"{name}.log"
        return p.read_text() if p.is_file() else ""

    def kill(self, name: str):
        p = self.procs[name]
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=30)

    def stop(self):
        for name in [n for n in self.procs if n != "scheduler"] + ["scheduler"]:
            p = self.procs.get(name)
            if p is None or p.poll() is not None:
                continue
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.kill(p.pid, signal.SIGKILL)
                p.wait()
