"""`phong-approx bench`: the pipeline's speed on the default suite (a benchmark, not a test).

Runs `phong-approx run` as subprocesses, side by side in one invocation, each on a fresh cache:
every built-in scene × every method, then the same again (the unchanged re-run), then ``exact``
alone, then a small suite at ``--hires-resolution`` (default 1280 px). It prints: the total wall
time of the first run; the pure render time of each renderer (the sum of its tasks' own times:
one POV-Ray process per scene and pass, one Cycles render per scene for all its methods with the
split of its EXR into per-method files); the
pipeline's overhead, i.e. wall time not spent rendering, as a ratio to the pure render time; the
unchanged re-run as a ratio to the first; all methods against exact alone, end to end (wall time)
and for the Blender stage (CPU time, Cycles' threads included, and wall time); the comparisons' CPU
time against the render tasks' wall time at the high resolution (and against the renders' CPU
time: Cycles' own, POV-Ray's as its log counts it); the Dask
scheduler's own cost per task (no-op tasks through an embedded cluster like run's); and the bytes
each kind of task sends back to the client. Tasks run ``--jobs`` at a time, so the renderers'
summed time can exceed the wall time they take: the overhead figure includes that gain. The
POV-Ray stage's busy time (during which at least one POV-Ray ran: its jobs overlap) is weighed
against its CPU time. ``--peer``: right after the first run, the naive peer of :mod:`.peer`
on the same scenes, methods and size, ``--jobs`` at a time, and its time as a ratio to the first
run's.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..cli import CommaList, UsageError


def add_arguments(p):
    p.add_argument("--scenes", action=CommaList, default=["all"], metavar="NAME",
                   help="scenes, spaces or commas (default: all)")
    p.add_argument("--methods", action=CommaList, default=["all"], metavar="ID",
                   help="methods, spaces or commas (default: all)")
    p.add_argument("--resolution", default=None, metavar="WxH", help="render size (default: run's default)")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="passed to run (default: run's default)")
    p.add_argument("--out", metavar="DIR", help="keep the runs' output here (default: a temporary folder)")
    p.add_argument("--hires-resolution", default="1280", metavar="WxH",
                   help="size of the run that weighs comparisons against renders (default 1280)")
    p.add_argument("--hires-scenes", action=CommaList, default=["spheres", "torus"], metavar="NAME",
                   help="its scenes (default: spheres torus)")
    p.add_argument("--hires-methods", action=CommaList, default=["exact", "schlick"], metavar="ID",
                   help="its methods (default: exact schlick)")
    p.add_argument("--peer", action="store_true",
                   help="also time the naive peer (a fresh bpy process per scene and method, idiff) beside the first run")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--timeline", action="store_true",
                   help="the first run's timeline (run --timeline): each stage's tasks, first start, last stop, "
                        "busy and compute seconds; with --out, the whole task stream in OUT/all/timeline.json")
    p.add_argument("--batch", action="store_true",
                   help="only a batch of user files against the machine: --corpus's files run with --no-bounds and "
                        "as shipped, their wall time, peak load, peak memory and POV-Ray processes (bench/batch.py)")
    p.add_argument("--corpus", metavar="DIR", help="with --batch: the folder of .blend files (default: the shared corpus)")
    p.add_argument("--rounds", type=int, default=1, metavar="N",
                   help="with --batch: run the pair N times, alternately (default 1)")
    p.add_argument("--scene-data", action="store_true",
                   help="only the scene data's growth: write, load and export at 1k, 10k and 100k instances, "
                        "the growth factors and each size's peak memory (quick; see bench/scene_data.py)")


def _run(cmd) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    return time.perf_counter() - t0, p


def _noop(i):
    return i


def dask_overhead(jobs: int, n: int = 400) -> dict:
    """The scheduler's own cost per task: ``n`` trivial tasks through an embedded cluster like run's."""
    from distributed import Client

    from ..client.executor import embedded_cluster

    cluster, security = embedded_cluster(jobs)  # TLS on 127.0.0.1, as run's
    with cluster, Client(cluster, set_as_default=False, security=security) as client:
        client.submit(_noop, -1, pure=False).result()  # workers up and warm
        t0 = time.perf_counter()
        client.gather([client.submit(_noop, i, pure=False) for i in range(n)])
        batch = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        for i in range(n // 4):
            client.submit(_noop, i, pure=False).result()
        serial = (time.perf_counter() - t0) / (n // 4)
    return {"per_task_s": batch, "round_trip_s": serial, "tasks": n}


def _total(results: dict, field: str) -> float:
    return float(sum(r.get(field) or 0.0 for r in results["records"]))


def _fresh_run(base: list, root: Path, name: str, scenes, methods, resolution, jobs,
               extra=()) -> tuple[float, dict, int]:
    """One `phong-approx run` with the cache under ``root/name`` (fresh the first time): (wall s, results, exit)."""
    out = root / name
    cmd = [*base, "run", "--scenes", *scenes, "--methods", *methods, "--out", str(out), "--quiet", *extra]
    if resolution:
        cmd += ["--resolution", resolution]
    if jobs is not None:
        cmd += ["--jobs", str(jobs)]
    t, p = _run(cmd)
    if p.returncode == 2 or not (out / "results.json").is_file():
        sys.stderr.write(p.stdout[-4000:] + p.stderr[-8000:])
        raise UsageError(f"the {name} run exited {p.returncode} without {out / 'results.json'}")
    return t, json.loads((out / "results.json").read_text()), p.returncode


def _peer(root: Path, r1: dict) -> dict:
    """The naive peer (:mod:`.peer`) on the first run's scenes and methods, its size and --jobs."""
    from . import peer as bench_peer

    sizes = {s["name"]: s["size"] for s in r1["scenes"]}
    jobs = r1["settings"]["jobs"]
    t0 = time.perf_counter()
    done = {"renders": 0, "idiffs": 0}
    # one size per call: the scenes' frames differ in height (their aspect)
    for size in sorted({tuple(v) for v in sizes.values()}):
        names = [n for n in sizes if tuple(sizes[n]) == size]
        try:
            got = bench_peer.run_peer(root / "all", names, [m["id"] for m in r1["methods"]], size[0], size[1], jobs,
                                      root / "peer")
        except bench_peer.PeerError as e:
            raise UsageError(f"the peer: {e}") from None
        done["renders"] += got["renders"]
        done["idiffs"] += got["idiffs"]
    return {"wall_s": time.perf_counter() - t0, "jobs": jobs, **done}


def _ratio(a, b):
    return a / b if a is not None and b else None


def main(args) -> int:
    if getattr(args, "scene_data", False):
        from . import scene_data as bench_scene_data

        fig = bench_scene_data.run()
        print(json.dumps(fig, indent=1)) if args.json else bench_scene_data.report(fig)
        return 0
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be ≥ 1, got {args.jobs}")
    exe = Path(sys.executable).with_name("phong-approx")
    base = [str(exe)] if exe.exists() else [sys.executable, "-P", "-m", "phong_pipeline.cli"]  # -P: no cwd on sys.path
    if getattr(args, "batch", False):
        from . import batch as bench_batch

        return bench_batch.main(args, base)
    keep = args.out is not None
    root = Path(args.out) if keep else Path(tempfile.mkdtemp(prefix="phong-bench-"))
    if keep and root.exists() and any(root.iterdir()):
        raise UsageError(f"--out {root} is not empty: the benchmark needs a fresh cache")
    try:
        # side by side, each on a fresh cache: every method, the same again (unchanged re-run), exact
        # alone, and the hi-res pair that weighs the comparisons against the renders
        t1, r1, e1 = _fresh_run(base, root, "all", args.scenes, args.methods, args.resolution, args.jobs,
                                ["--timeline"] if args.timeline else [])
        line = json.loads((root / "all" / "timeline.json").read_text()) if args.timeline else None
        peer = _peer(root, r1) if args.peer else None
        t2, r2, e2 = _fresh_run(base, root, "all", args.scenes, args.methods, args.resolution, args.jobs)
        te, re_, _ = _fresh_run(base, root, "exact", args.scenes, ["exact"], args.resolution, args.jobs)
        th, rh, _ = _fresh_run(base, root, "hires", args.hires_scenes, args.hires_methods, args.hires_resolution,
                               args.jobs)
    finally:
        if not keep:
            shutil.rmtree(root, ignore_errors=True)
    over = dask_overhead(args.jobs or os.cpu_count() or 1)
    prov = r1["provenance"]
    pov, bl = prov["render_s"]["povray"], prov["render_s"]["blender"]
    pure = pov + bl
    counts = prov["counts"]
    hp = rh["provenance"]["render_s"]
    cpu, ecpu, hcpu = (r["provenance"].get("render_cpu_s") or {} for r in (r1, re_, rh))
    fig = {
        "scenes": len(r1["scenes"]), "methods": len(r1["methods"]),
        "resolution": f"{r1['settings']['width']}x{r1['settings']['height'] or 'auto'}",
        "jobs": r1["settings"]["jobs"],
        "povray_jobs": counts.get("povray", {}).get("rendered", 0),
        "blender_jobs": counts.get("blender", {}).get("rendered", 0),
        "total_wall_s": t1,
        "pure_render_povray_s": pov, "pure_render_blender_s": bl, "pure_render_s": pure,
        "overhead_s": t1 - pure, "overhead_ratio": (t1 - pure) / pure if pure > 0 else None,
        "stage_s": prov["stage_s"],
        # CPU time of the comparisons themselves (worker processes), and FLIP's part of it
        "compare_cpu_s": _total(r1, "compare_s"), "flip_cpu_s": _total(r1, "flip_s"),
        "rerun_wall_s": t2, "rerun_ratio": t2 / t1 if t1 > 0 else None,
        "rerun_rendered": sum(c.get("rendered", 0) for c in r2["provenance"]["counts"].values()),
        "exact_wall_s": te, "all_vs_exact_wall": _ratio(t1, te),
        "exact_blender_s": re_["provenance"]["render_s"]["blender"],
        # the Blender stage's CPU time (Cycles' threads included): unlike wall time, it does not
        # depend on what else the two runs' workers were doing at the same moment
        "blender_cpu_s": cpu.get("blender"), "exact_blender_cpu_s": ecpu.get("blender"),
        "all_vs_exact_blender": _ratio(cpu.get("blender"), ecpu.get("blender")),
        "all_vs_exact_blender_wall": _ratio(bl, re_["provenance"]["render_s"]["blender"]),
        "hires": {"resolution": args.hires_resolution, "scenes": len(rh["scenes"]), "methods": len(rh["methods"]),
                  "compare_cpu_s": _total(rh, "compare_s"), "flip_cpu_s": _total(rh, "flip_s"),
                  "render_s": hp["povray"] + hp["blender"],
                  "render_cpu_s": (hcpu.get("povray") or 0.0) + (hcpu.get("blender") or 0.0),
                  "compare_warmup_s": rh["provenance"].get("compare_warmup_s")},
        "dask_per_task_s": over["per_task_s"], "dask_round_trip_s": over["round_trip_s"],
        "transfer_bytes": prov.get("transfer_bytes"), "hires_transfer_bytes": rh["provenance"].get("transfer_bytes"),
        "first_exit": e1, "rerun_exit": e2, "baseline_ok": r1["baseline_ok"],
        # the POV-Ray stage against its CPU time: the time its tasks held workers' threads (the
        # stage's cost to the run), and the time during which at least one POV-Ray ran
        "povray_thread_s": (prov.get("povray_stage") or {}).get("thread_s"),
        "povray_busy_s": (prov.get("povray_stage") or {}).get("busy_s"), "povray_cpu_s": cpu.get("povray"),
        "povray_runs": (prov.get("transfer_bytes", {}).get("povray") or {}).get("tasks"),  # a run per task
    }
    fig["povray_thread_vs_cpu"] = _ratio(fig["povray_thread_s"], fig["povray_cpu_s"])
    fig["povray_busy_vs_cpu"] = _ratio(fig["povray_busy_s"], fig["povray_cpu_s"])
    if peer is not None:
        fig["peer"] = {**peer, "vs_pipeline": _ratio(peer["wall_s"], t1)}
    # the measure: a comparison's time (one thread: its CPU time is its time) against the
    # renders' (their tasks' wall time, as a user waits for them); and CPU against CPU beside it
    fig["hires"]["compare_vs_render"] = _ratio(fig["hires"]["compare_cpu_s"], fig["hires"]["render_s"])
    fig["hires"]["compare_vs_render_cpu"] = _ratio(fig["hires"]["compare_cpu_s"], fig["hires"]["render_cpu_s"])
    if line is not None:
        fig["timeline"] = {"seconds": line["seconds"], "stages": line["stages"]}
    if args.json:
        print(json.dumps(fig, indent=1))
        return 0
    print(f"suite: {fig['scenes']} scenes × {fig['methods']} methods at {fig['resolution']}, --jobs {fig['jobs']}"
          f" ({fig['povray_jobs']} POV-Ray passes + {fig['blender_jobs']} Blender method renders)")
    print(f"total wall time, first run     {t1:8.2f} s   (exit {e1}, baseline "
          f"{'ok' if fig['baseline_ok'] else 'FAILED'})")
    print(f"pure render time, POV-Ray      {pov:8.2f} s   (sum of job times)")
    if fig["povray_busy_s"] is not None:
        print(f"  POV-Ray stage, wall time     {fig['povray_busy_s']:8.2f} s = {fig['povray_busy_vs_cpu'] or 0:.2f} × "
              f"its CPU time ({fig['povray_cpu_s'] or 0:.2f} s, as its logs count it; target ≤ 1.5 ×): the time "
              f"during which some POV-Ray ran, {fig['povray_runs']} runs; its tasks held worker threads "
              f"{fig['povray_thread_s'] or 0:.2f} s = {fig['povray_thread_vs_cpu'] or 0:.2f} × (export, images)")
    print(f"pure render time, Blender      {bl:8.2f} s   (sum of task times: one render per scene for all methods, and its EXR split)")
    if peer is not None:
        print(f"naive peer                     {peer['wall_s']:8.2f} s = {fig['peer']['vs_pipeline'] or 0:.2f} × the first "
              f"run (target ≥ 3 ×): {peer['renders']} fresh bpy renders, {peer['jobs']} at a time, "
              f"{peer['idiffs']} idiffs")
    if fig["overhead_ratio"] is not None:
        print(f"pipeline overhead              {t1 - pure:8.2f} s = {100 * fig['overhead_ratio']:.1f} % of pure "
              f"render time (target ≤ 15 %)")
    print(f"  comparisons' own work        {fig['compare_cpu_s']:8.2f} s CPU (worker processes), of which FLIP "
          f"{fig['flip_cpu_s']:.2f} s")
    print(f"unchanged re-run               {t2:8.2f} s = {100 * fig['rerun_ratio']:.1f} % of the first run "
          f"(target ≤ 5 %), {fig['rerun_rendered']} renders")
    print(f"--methods all vs exact alone   {fig['all_vs_exact_wall']:8.2f} × end to end ({t1:.2f} s vs {te:.2f} s; "
          "target ≤ 1.6 ×)")
    print(f"  Blender stage, all vs one    {fig['all_vs_exact_blender'] or 0:8.2f} × CPU ({fig['blender_cpu_s'] or 0:.2f} s "
          f"vs {fig['exact_blender_cpu_s'] or 0:.2f} s; target ≤ 2 ×); wall {fig['all_vs_exact_blender_wall'] or 0:.2f} × "
          f"({bl:.2f} s vs {fig['exact_blender_s']:.2f} s)")
    h = fig["hires"]
    print(f"compare vs renders at {h['resolution']:<8} {h['compare_vs_render'] or 0:8.2f} × ({h['compare_cpu_s']:.2f} s "
          f"CPU vs {h['render_s']:.2f} s of render tasks, {h['scenes']} scenes × {h['methods']} methods; target ≤ "
          f"0.5 ×); against the renders' CPU time {h['compare_vs_render_cpu'] or 0:.2f} × ({h['render_cpu_s']:.2f} s); "
          f"not counted: the comparison workers' one-off start, {h['compare_warmup_s'] or 0:.2f} s CPU")
    print(f"Dask scheduler overhead         {1e3 * over['per_task_s']:7.2f} ms per task in a batch, "
          f"{1e3 * over['round_trip_s']:.2f} ms for one task's round trip ({over['tasks']} no-op tasks)")
    for label, tb in ((fig["resolution"], fig["transfer_bytes"]), (h["resolution"], fig["hires_transfer_bytes"])):
        for stage, t in (tb or {}).items():
            if t.get("tasks"):
                print(f"  bytes back per {stage:<8} task at {label:<9} {t['result_bytes'] / t['tasks'] / 1e3:10.1f} kB "
                      f"({t['tasks']} tasks)")
    st = fig["stage_s"]
    print("stages (first run): " + ", ".join(f"{k} {v:.2f} s" for k, v in st.items()))
    if line is not None:
        print(f"timeline of the first run's tasks ({line['seconds']:.2f} s from the first submit to the last result):")
        print(f"  {'stage':<10} {'tasks':>5} {'first start':>11} {'last stop':>10} {'busy s':>8} {'compute s':>9}")
        for name, s in sorted(line["stages"].items(), key=lambda kv: kv[1]["first_start"]):
            print(f"  {name:<10} {s['tasks']:>5} {s['first_start']:>11.2f} {s['last_stop']:>10.2f} "
                  f"{s['busy_s']:>8.2f} {s['compute_s']:>9.2f}")
    return 0
