"""A batch bounded by the machine: at most --jobs POV-Ray processes (and bpy hosts) at once, a large
file's export holds back no other file's POV-Ray run, a too-small --memory-budget is that file's
message and the rest is kept. Real runs (bpy, POV-Ray in bubblewrap, the embedded Dask cluster) over
three built-in scenes and a large synthetic file (tests/pipeline/make_big_blend.py); the control is
the same batch with --no-bounds, the old waves.

The processes are observed two ways: each POV-Ray run's own start and end (the worker's clock around
the process, in its cache entry), and /proc sampled from here while the run goes (every POV-Ray
process and bpy host below the run's process)."""

from __future__ import annotations

import json
import os
import subprocess
import threading
from pathlib import Path

import pytest
from phong_pipeline.stages import bounds

from tests.pipeline import suite
from tests.run.cli import EXE, REPO, results, run, run_env
from tests.tiers import PIPELINE, needs

JOBS = 2
SMALL = ["spheres", "torus", "two-lights"]
BIG = "big.blend"
BIG_TRIANGLES = 448 * 224 * 2  # make_big_blend.py's torus
ARGS = ["--methods", "exact", "--resolution", "64x36", "--jobs", str(JOBS), "--quiet", "--no-report"]


def _children(procs: dict, root: int) -> list[int]:
    kids: dict = {}
    for pid, ppid in procs.items():
        kids.setdefault(ppid, []).append(pid)
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(kids.get(p, ()))
    return out


def _look(root: int) -> dict:
    """How many POV-Ray processes and bpy hosts run below ``root`` now."""
    procs, comm = {}, {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        head, _, rest = stat.rpartition(")")
        procs[int(d)], comm[int(d)] = int(rest.split()[1]), head.partition("(")[2]
    povray = hosts = 0
    for p in _children(procs, root):
        try:
            cmd = Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        povray += comm.get(p) == "povray"
        # a confined host is bubblewrap over bubblewrap over Python, each with the host's command line
        hosts += b"phong_pipeline.stages.bpy_host" in cmd and comm.get(p) != "bwrap"
    return {"povray": povray, "hosts": hosts}


@needs(*PIPELINE)
def _sampled_run(args, env) -> tuple[subprocess.CompletedProcess, dict]:
    """``phong-approx run ARGS`` with /proc sampled below it: (the process, the most of each seen at once)."""
    p = subprocess.Popen([str(EXE), "run", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=env, cwd=REPO)
    most = {"povray": 0, "hosts": 0, "samples": 0}
    done = threading.Event()

    def watch():
        while not done.is_set():
            now = _look(p.pid)
            most.update({k: max(most[k], v) for k, v in now.items()}, samples=most["samples"] + 1)
            done.wait(0.05)

    w = threading.Thread(target=watch, daemon=True)
    w.start()
    out, err = p.communicate(timeout=900)
    done.set()
    w.join()
    return subprocess.CompletedProcess(p.args, p.returncode, out, err), most


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    suite.run_script(REPO / "tests" / "pipeline" / "make_big_blend.py", d / BIG)
    suite.run_script(REPO / "tests" / "pipeline" / "make_tiny_blend.py", d / "tiny.blend")
    return d


def _entries(cache: Path) -> list[dict]:
    return [json.loads(m.read_text()) for m in sorted((cache / "povray").glob("*/*/manifest.json"))]


def _spans(entries) -> list:
    """Every POV-Ray process of the run, ``(start, end)``: each scene's run and its further exposures."""
    return sorted({tuple(sp) for e in entries for sp in (e["span"], e.get("exposure_span")) if sp})


def _most_at_once(spans) -> int:
    events = sorted([(a, 1) for a, _ in spans] + [(b, -1) for _, b in spans], key=lambda e: (e[0], e[1]))
    most = now = 0
    for _, step in events:
        now += step
        most = max(most, now)
    return most


@pytest.fixture(scope="module")
def pair(tmp_path_factory, inputs):
    """The batch bounded (as shipped) and, the control, with --no-bounds."""
    out = {}
    for name, extra in (("bounded", []), ("control", ["--no-bounds"])):
        tmp = tmp_path_factory.mktemp(name)
        p, seen = _sampled_run(["--blend", str(inputs / BIG), "--scenes", *SMALL, *ARGS, "--out", str(tmp / "out"),
                                "--cache", str(tmp / "cache"), *extra], run_env(tmp))
        assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
        out[name] = {"seen": seen, "entries": _entries(tmp / "cache"), "results": results(tmp / "out")}
    return out


def test_at_most_jobs_povray_processes_and_bpy_hosts_at_once(pair):
    b, c = pair["bounded"], pair["control"]
    assert b["results"]["settings"]["bounds"] is True and c["results"]["settings"]["bounds"] is False
    for r in (b, c):
        assert len({e["scene"] for e in r["entries"]}) == len(SMALL) + 1
        assert r["seen"]["samples"] > 20 and r["seen"]["povray"] >= 1 and r["seen"]["hosts"] >= 1  # the sampler sees them
    assert _most_at_once(_spans(b["entries"])) <= JOBS
    assert b["seen"]["povray"] <= JOBS and b["seen"]["hosts"] <= JOBS
    # the control: the old wave starts every file's POV-Ray at once, more than --jobs
    assert _most_at_once(_spans(c["entries"])) > JOBS
    assert c["seen"]["hosts"] <= JOBS  # one bpy host per worker, either way


def test_a_large_files_export_holds_back_no_other_run(pair):
    """Order of events: when the big file's job was exported against when the others' POV-Rays started."""
    def order(r):
        by = {e["scene"]: e for e in r["entries"]}
        return by[BIG]["exported"], [by[s]["span"][0] for s in SMALL]

    exported, starts = order(pair["bounded"])
    assert min(starts) < exported  # a small file's POV-Ray ran while the big one was still being read or exported
    exported, starts = order(pair["control"])
    assert min(starts) >= exported  # the control: the wave waited for the big file's export


def test_a_too_small_memory_budget_is_that_files_message(tmp_path, inputs):
    big, tiny = inputs / BIG, inputs / "tiny.blend"
    # between what the tiny file's Blender requests and the big file's render are reckoned to need (its
    # extraction, a guess from the file's size, waits for room and never fails: the next test)
    small_need = max(bounds.request_bytes("extract", {"blend": str(tiny)}), bounds.bpy_bytes(2000, 64 * 36))
    big_need = bounds.bpy_bytes(BIG_TRIANGLES, 64 * 36)
    assert small_need < big_need
    budget = (small_need + big_need) // 2
    p = run(["--blend", str(tiny), str(big), *ARGS, "--memory-budget", f"{budget >> 20}M", "--out", str(tmp_path / "out"),
             "--cache", str(tmp_path / "cache")], env=run_env(tmp_path))
    assert p.returncode == 1, p.stdout[-2000:] + p.stderr[-2000:]
    r = results(tmp_path / "out")
    assert r["summary"]["files"] == {"tiny.blend": "ok", BIG: "error"}
    # its Blender render is what does not fit (its extraction waited for room): each of its records says so
    errs = [x["message"] for x in r["records"] if x["scene"] == BIG]
    assert len(errs) == 2 and all(x["status"] == "error" for x in r["records"] if x["scene"] == BIG)
    for err in errs:
        assert BIG in err and "--memory-budget" in err and "over the memory budget" in err, err
    assert r["settings"]["memory_budget_gb"] == pytest.approx((budget >> 20) / 1024)
    # the tiny file's results are all there
    assert [x["scene"] for x in r["baseline"]["rows"] if x.get("ok")] == ["tiny.blend"] * 2


def test_a_bad_memory_budget_is_a_usage_error(tmp_path):
    p = run(["--scenes", "spheres", *ARGS, "--memory-budget", "lots", "--out", str(tmp_path / "out")],
            env=run_env(tmp_path))
    assert p.returncode == 2
    assert "--memory-budget" in p.stderr and "'lots'" in p.stderr, p.stderr
    assert not (tmp_path / "out" / "results.json").exists()
