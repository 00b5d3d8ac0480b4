"""`phong-approx bench --batch`: a batch of user files against the machine (a benchmark, not a test).

Runs ``phong-approx run --blend DIR/*.blend --methods exact`` as subprocesses, side by side in one
invocation, each on a fresh cache: with ``--no-bounds`` (the old scheduling: up to 12 POV-Ray
processes per worker started in waves, no memory budget) and as shipped (at most ``--jobs``
POV-Ray processes and Blender requests at once, within the memory budget), alternately
``--rounds`` times. While each runs, ``/proc`` is sampled every :data:`INTERVAL_S`: the run's own
process tree (the client, Dask's nannies and workers, their bpy hosts, bubblewrap and POV-Ray),
its summed resident memory (``VmRSS``), its POV-Ray processes and bpy hosts, and its threads that
are runnable (state R: the run's own share of the load average); beside them the machine's
1-minute load average, which counts whatever else runs on the machine too. It prints, per run: the
wall time, the peaks of each, and the files that passed (each run's figures also as a JSON line on
stderr as soon as it ends).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ..cli import UsageError

INTERVAL_S = 0.2
CORPUS = "/work/shared/corpus"
HOST_MARK = "phong_pipeline.stages.bpy_host"


def _read(path: str) -> str:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return ""


def processes() -> dict:
    """{pid: (ppid, comm, state)} of every process now."""
    out = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            stat = _read(f"/proc/{d}/stat")
            if stat:
                head, _, rest = stat.rpartition(")")
                fields = rest.split()
                out[int(d)] = (int(fields[1]), head.partition("(")[2], fields[0])
    return out


def tree(root: int, procs: dict) -> list[int]:
    """``root`` and every process below it."""
    kids: dict = {}
    for pid, (ppid, _c, _s) in procs.items():
        kids.setdefault(ppid, []).append(pid)
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        if p in procs:
            out.append(p)
            todo.extend(kids.get(p, ()))
    return out


def rss(pid: int) -> int:
    for line in _read(f"/proc/{pid}/status").splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    return 0


def runnable_threads(pid: int) -> int:
    n = 0
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return 0
    for t in tids:
        stat = _read(f"/proc/{pid}/task/{t}/stat")
        if stat and stat.rpartition(")")[2].split()[:1] == ["R"]:
            n += 1
    return n


def sample(root: int) -> dict:
    """One look at ``root``'s tree: summed RSS, POV-Ray processes, bpy hosts, runnable threads, load."""
    procs = processes()
    pids = tree(root, procs)
    sizes = {p: rss(p) for p in pids}
    # a confined host is bubblewrap over bubblewrap over Python, all three with the host's command line
    hosts = [p for p in pids if HOST_MARK in _read(f"/proc/{p}/cmdline").replace("\0", " ") and procs[p][1] != "bwrap"]
    povs = [p for p in pids if procs[p][1] == "povray"]
    return {"rss": sum(sizes.values()), "povray": len(povs), "bpy_hosts": len(hosts),
            "povray_rss": max((sizes[p] for p in povs), default=0), "host_rss": max((sizes[p] for p in hosts), default=0),
            "runnable": sum(runnable_threads(p) for p in pids), "load": float(_read("/proc/loadavg").split()[0] or 0.0)}


def measured_run(cmd: list, env=None) -> dict:
    """Run ``cmd``, sampling its tree until it ends: wall time, exit status and each figure's peak
    (and the runnable threads' mean)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    samples: list = []
    done = threading.Event()

    def watch():
        while not done.is_set():
            samples.append(sample(p.pid))
            done.wait(INTERVAL_S)

    w = threading.Thread(target=watch, daemon=True)
    w.start()
    out, err = p.communicate()
    wall = time.perf_counter() - t0
    done.set()
    w.join()
    peak = {k: max((s[k] for s in samples), default=0)
            for k in ("rss", "povray", "bpy_hosts", "runnable", "load", "povray_rss", "host_rss")}
    mean_runnable = sum(s["runnable"] for s in samples) / len(samples) if samples else 0.0
    return {"wall_s": wall, "exit": p.returncode, "samples": len(samples), "peak_rss_bytes": peak["rss"],
            "peak_povray": peak["povray"], "peak_bpy_hosts": peak["bpy_hosts"],
            "peak_runnable": peak["runnable"], "peak_one_povray_rss_bytes": peak["povray_rss"],
            "peak_one_host_rss_bytes": peak["host_rss"], "mean_runnable": mean_runnable, "peak_load": peak["load"],
            "stderr_tail": err[-1500:], "stdout_tail": out[-500:]}


def main(args, base: list) -> int:
    corpus = Path(getattr(args, "corpus", None) or CORPUS)
    files = sorted(corpus.glob("*.blend"))
    if not files:
        raise UsageError(f"--corpus {str(corpus)!r} holds no .blend files")
    rounds = int(getattr(args, "rounds", 1) or 1)
    if rounds < 1:
        raise UsageError(f"--rounds must be ≥ 1, got {rounds}")
    keep = args.out is not None
    root = Path(args.out) if keep else Path(tempfile.mkdtemp(prefix="phong-bench-batch-"))
    runs = []
    try:
        for r in range(rounds):
            for label, extra in (("before (--no-bounds)", ["--no-bounds"]), ("after (bounded)", [])):
                out = root / f"{'before' if extra else 'after'}-{r}"
                cmd = [*base, "run", "--blend", *map(str, files), "--methods", "exact", "--no-report", "--quiet",
                       "--out", str(out), *extra]
                if args.jobs:
                    cmd += ["--jobs", str(args.jobs)]
                if args.resolution:
                    cmd += ["--resolution", args.resolution]
                m = measured_run(cmd)
                m.update(label=label, round=r, files=len(files))
                res = out / "results.json"
                if res.is_file():
                    summary = json.loads(res.read_text()).get("summary") or {}
                    m["summary"] = {k: summary.get(k) for k in ("pass", "fail", "error", "skipped")}
                runs.append(m)
                print(json.dumps({k: v for k, v in m.items() if not k.endswith("_tail")}), file=sys.stderr, flush=True)
    finally:
        if not keep:
            shutil.rmtree(root, ignore_errors=True)
    if args.json:
        print(json.dumps({"corpus": str(corpus), "files": len(files), "runs": runs}, indent=1))
        return 0
    print(f"batch: {len(files)} files of {corpus}, --methods exact, --jobs {args.jobs or os.cpu_count()}, "
          f"{rounds} round(s); /proc sampled every {INTERVAL_S:g} s")
    print(f"{'run':<22} {'wall':>8} {'peak RSS (ours)':>16} {'POV-Rays':>9} {'bpy hosts':>10} "
          f"{'runnable (ours) peak/mean':>26} {'load avg peak':>14}  files; largest POV-Ray, bpy host")
    for m in runs:
        s = m.get("summary") or {}
        print(f"{m['label']:<22} {m['wall_s']:7.1f}s {m['peak_rss_bytes'] / 2**30:14.2f} GB {m['peak_povray']:>9} "
              f"{m['peak_bpy_hosts']:>10} {m['peak_runnable']:>17} / {m['mean_runnable']:5.1f} {m['peak_load']:>14.2f}"
              f"  {s.get('pass')} pass, {s.get('fail')} fail, {s.get('error')} error, {s.get('skipped')} skipped"
              f" (exit {m['exit']}); {m['peak_one_povray_rss_bytes'] / 2**20:.0f} MB, "
              f"{m['peak_one_host_rss_bytes'] / 2**20:.0f} MB")
    return 0

