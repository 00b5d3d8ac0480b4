"""`phong-approx run`: scenes → scene data → POV-Ray SDL → both renderers → comparison → results + report.

Stages (each result content-hashed in the cache, see cache.py):

1. scenes   the built-in suite (built with bpy, cached as .blend) and the user's ``--blend`` files;
2. extract  the scene data (evaluated meshes, camera, lights, materials) from each .blend;
3. export   one POV-Ray 3.7 .pov/.ini per scene and pass (beauty, specular);
4. povray   the exact reference, in parallel up to ``--jobs``; each scene and pass once;
5. blender  every (scene, method) in ONE Blender process (render_blender.render_batch);
6. compare  OpenImageIO compare, p99, fail_fraction, FLIP, heatmaps, the models' predicted error
            (from the x AOV, eq. (2)), in parallel up to ``--jobs``.

The baseline, the pipeline's self-check: Blender `exact` against POV-Ray on every scene, mean
absolute difference ≤ 1e-4 and fail_fraction ≤ 0.002 on both passes. Exit status 0 all good,
1 a threshold exceeded, the baseline failed or a job failed, 2 a usage or input error.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import re
import shlex
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import cache, metrics
from .cli import UsageError

PASSES = ("beauty", "specular")
BASELINE_MEAN_ABS = 1e-4
BASELINE_FAIL_FRACTION = 0.002
DEFAULT_RESOLUTION = "320"
DEFAULT_TIMEOUT = 600.0
BLEND_MAGIC = (b"BLENDER", b"\x28\xb5\x2f\xfd", b"\x1f\x8b")  # plain, zstd, gzip (.blend compression)

RECORD_FIELDS = (
    "scene", "method", "pass", "status", "mean_abs", "rmse", "max_abs", "p99_abs", "psnr", "fail_fraction",
    "flip_mean", "flip_median", "flip_ldr_mean", "flip_ldr_median",
    "predicted_mean_abs", "predicted_max_abs", "blender_vs_exact_mean_abs", "predicted_basis",
    "max_x", "max_y", "n_fail", "n_warn", "blender_s", "povray_s", "compare_s", "flip_s", "cached", "message",
)


def add_arguments(p):
    p.add_argument("--scenes", nargs="+", metavar="NAME",
                   help="built-in scenes by name, or 'all' (default: all, or none when --blend is given)")
    p.add_argument("--methods", nargs="+", metavar="ID", default=["all"],
                   help="method ids, or 'all' (default); 'exact' is always included for the baseline")
    p.add_argument("--blend", nargs="+", metavar="FILE", default=[], action="extend",
                   help="your own .blend files, rendered like the built-in scenes")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out)")
    p.add_argument("--resolution", default=DEFAULT_RESOLUTION, metavar="WxH",
                   help=f"render size WxH, or W alone to keep each scene's frame shape (default {DEFAULT_RESOLUTION})")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="parallel POV-Ray jobs and comparisons (default: number of cores)")
    p.add_argument("--fail-mean", type=float, metavar="X", help="exit 1 if any method's mean abs error > X")
    p.add_argument("--fail-max", type=float, metavar="Y", help="exit 1 if any method's max abs error > Y")
    p.add_argument("--fail-flip", type=float, metavar="Z", help="exit 1 if any method's mean FLIP (beauty) > Z")
    p.add_argument("--quiet", action="store_true", help="no progress display; summary and errors only")
    p.add_argument("--blender", metavar="PATH", help="a Blender 4.2+ binary (run with -b) instead of the bpy module")
    p.add_argument("--antialias", action="store_true",
                   help="anti-aliased renders, for viewing (the registered comparison samples pixel centres)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="S",
                   help=f"time limit of one POV-Ray render in seconds (default {DEFAULT_TIMEOUT:g})")
    p.add_argument("--cache", metavar="DIR", help="cache folder (default: DIR/cache under --out)")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")


# --- argument checks -------------------------------------------------------------------------

def parse_resolution(text: str) -> tuple[int, int | None]:
    """``WxH`` → (W, H); ``W`` → (W, None): the height then follows each scene's frame shape."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX×]\s*(\d+)\s*)?", text or "")
    ok = m and 1 <= int(m.group(1)) <= 16384 and (m.group(2) is None or 1 <= int(m.group(2)) <= 16384)
    if not ok:
        raise UsageError(f"--resolution must be WxH (or W) with sizes 1..16384, e.g. 320x240; got {text!r}")
    return int(m.group(1)), (int(m.group(2)) if m.group(2) else None)


def select_scenes(requested, known, have_blends: bool) -> list[str]:
    if requested is None:
        return [] if have_blends else list(known)
    if any(r == "all" for r in requested):
        return list(known)
    unknown = [r for r in requested if r not in known]
    if unknown:
        raise UsageError(f"unknown scene {', '.join(repr(u) for u in unknown)} for --scenes; "
                         f"known: {', '.join(known)} (or 'all')")
    return list(dict.fromkeys(requested))


def select_methods(requested, known) -> list[str]:
    if not requested or any(r == "all" for r in requested):
        chosen = list(known)
    else:
        unknown = [r for r in requested if r not in known]
        if unknown:
            raise UsageError(f"unknown method {', '.join(repr(u) for u in unknown)} for --methods; "
                             f"known: {', '.join(known)} (or 'all')")
        chosen = list(dict.fromkeys(requested))
    if "exact" not in chosen:
        chosen.insert(0, "exact")  # the baseline needs it
    return chosen


def check_blend(path_text: str) -> Path:
    p = Path(path_text)
    try:
        with open(p, "rb") as f:
            head = f.read(8)
    except OSError as e:
        raise UsageError(f"cannot read .blend file {path_text!r} (--blend): {e.strerror or e}") from None
    if p.is_dir() or not head.startswith(BLEND_MAGIC):
        raise UsageError(f"{path_text!r} (--blend) is not a .blend file (no Blender header)")
    return p.resolve()


def slug(name: str) -> str:
    """A file-system-safe folder name for a scene name (user file names can hold anything)."""
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "scene"
    if s != name:
        s = f"{s}-{cache.hash_obj(name)[:6]}"
    return s


# --- small helpers ---------------------------------------------------------------------------

def scene_exponents(data) -> list[float]:
    """Every phong_size found in a scene-data dict (walked generically: materials, objects...)."""
    found = []

    def walk(o):
        if isinstance(o, dict):
            for k, v in o.items():
                if k == "phong_size" and isinstance(v, int | float) and not isinstance(v, bool):
                    found.append(float(v))
                else:
                    walk(v)
        elif isinstance(o, list | tuple):
            for v in o:
                walk(v)

    walk(data)
    return sorted(set(found))


def _versions(blender_path) -> dict:
    from importlib import metadata

    import OpenImageIO as oiio

    from . import render_blender, render_povray

    v = {"python": platform.python_version(), "openimageio": oiio.VERSION_STRING}
    for dist in ("flip-evaluator", "bpy", "numpy", "rich", "jinja2", "matplotlib"):
        try:
            v[dist.replace("-", "_")] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            v[dist.replace("-", "_")] = None
    v["povray"] = render_povray.povray_version()
    v["povray_sandbox"] = "bubblewrap (job folder only)" if render_povray.sandbox_available() else "none"
    v["blender"] = render_blender.blender_version(blender_path)
    return v


def machine() -> dict:
    mem = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal"):
                    mem = round(int(line.split()[1]) / 1024 / 1024, 1)
    except OSError:
        pass
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"host": platform.node(), "system": platform.platform(), "cpu": cpu, "cores": os.cpu_count(),
            "memory_gb": mem}


# --- progress --------------------------------------------------------------------------------

class Progress:
    """Counts per stage with an ETA (rich), or nothing with --quiet / no terminal."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self._tasks = {}
        self._lock = threading.Lock()
        self._p = None
        if not quiet:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._p = Progress(TextColumn("[bold]{task.description:<9}"), BarColumn(), MofNCompleteColumn(),
                               TextColumn("{task.fields[note]}"), TimeElapsedColumn(), TextColumn("ETA"),
                               TimeRemainingColumn(), console=Console(stderr=True), transient=False)

    def __enter__(self):
        if self._p:
            self._p.start()
        return self

    def __exit__(self, *exc):
        if self._p:
            self._p.stop()

    def stage(self, name: str, total: int):
        if self._p:
            self._tasks[name] = self._p.add_task(name, total=max(total, 0), note="")

    def advance(self, name: str, n: int = 1, note: str = ""):
        if self._p and name in self._tasks:
            with self._lock:
                self._p.update(self._tasks[name], advance=n, note=note)

    def log(self, text: str):
        if self._p:
            self._p.console.print(text, markup=False, highlight=False)
        else:
            print(text, file=sys.stderr)


# --- the run ---------------------------------------------------------------------------------

@dataclass
class Scene:
    name: str
    slug: str
    blend: Path
    builtin: bool
    description: str = ""
    blend_hash: str = ""
    data: dict | None = None
    data_key: str = ""
    data_hash: str = ""
    exponents: list = field(default_factory=list)
    size: tuple = (0, 0)
    error: str | None = None
    pov: dict = field(default_factory=dict)  # pass -> manifest of the povray entry (or {"error": ...})


@dataclass
class Ctx:
    args: object
    out: Path
    store: cache.Store
    width: int
    height: int
    antialias: bool
    jobs: int
    progress: Progress
    versions: dict
    codes: dict
    counts: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


def _count(ctx, stage, what):
    ctx.counts.setdefault(stage, {"rendered": 0, "cached": 0, "failed": 0})
    ctx.counts[stage][what] += 1


class _Timer:
    def __init__(self, ctx, name):
        self.ctx, self.name = ctx, name

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.ctx.timings[self.name] = self.ctx.timings.get(self.name, 0.0) + time.perf_counter() - self.t0


def _code_versions() -> dict:
    from . import export_pov, render_blender, render_povray, scene_data

    here = Path(__file__).resolve().parent
    addon = here.parent.parent / "addon"
    return {
        "scene_data": cache.code_version(scene_data, addon / "blender", addon / "core" / "models.py"),
        "export_pov": cache.code_version(export_pov, scene_data),
        "render_povray": cache.code_version(render_povray),
        # the node groups and materials are what Blender renders with
        "render_blender": cache.code_version(render_blender, addon / "blender"),
        "compare": cache.code_version(metrics, addon / "core" / "models.py", here / "run.py"),
    }


def stage_scenes(ctx: Ctx, names: list[str], blends: list[Path]) -> list[Scene]:
    from . import scenes as scenes_mod

    out: list[Scene] = []
    ctx.progress.stage("scenes", len(names) + len(blends))
    scene_dir = ctx.store.root / "scenes"
    for name in names:
        obj = scenes_mod.SCENES[name]
        s = Scene(name, slug(name), Path(), True, getattr(obj, "description", ""))
        try:
            s.blend = Path(scenes_mod.ensure_scene_blend(name, scene_dir))
            s.blend_hash = cache.hash_file(s.blend)
        except Exception as e:  # a scene that can't be built is a failed job, not the end of the run
            s.error = f"building scene {name!r} failed: {type(e).__name__}: {e}"
        out.append(s)
        ctx.progress.advance("scenes", note=name)
    used = {s.name for s in out}
    for b in blends:
        name, k = b.name, 1
        if name in used:  # two files of the same name from different folders
            name = f"{b.parent.name}/{b.name}"
        while name in used:  # …or from folders of the same name, too
            k += 1
            name = f"{b.parent.name}/{b.name} ({k})"
        used.add(name)
        s = Scene(name, slug(name), b, False, f"user file {b}")
        s.blend_hash = cache.hash_file(b)
        out.append(s)
        ctx.progress.advance("scenes", note=name)
    return out


def stage_extract(ctx: Ctx, scenes: list[Scene]):
    from . import scene_data

    ctx.progress.stage("extract", len(scenes))
    for s in scenes:
        if s.error:
            ctx.progress.advance("extract")
            continue
        key = cache.make_key("scene_data", blend=s.blend_hash, code=ctx.codes["scene_data"])
        got = ctx.store.get("scene_data", key)
        if got is None:
            d = ctx.store.begin("scene_data", key)
            try:
                data = scene_data.extract(str(s.blend))
                scene_data.save(data, d)
            except Exception as e:
                msg = f"reading {s.name!r} ({s.blend}) failed: {type(e).__name__}: {e}"
                if not s.builtin:
                    # an unreadable user file is an input error (exit 2), after what's done is on disk
                    raise UsageError(msg) from e
                s.error = msg
                _count(ctx, "extract", "failed")
                ctx.progress.advance("extract")
                continue
            files = [str(p.relative_to(d)) for p in sorted(d.rglob("*")) if p.is_file()]
            got = ctx.store.commit("scene_data", key, files, {"scene": s.name})
            _count(ctx, "extract", "rendered")
        else:
            _count(ctx, "extract", "cached")
        s.data_key = key
        s.data = scene_data.load(Path(got["dir"]))
        s.data_hash = cache.hash_tree(got["dir"])
        s.exponents = scene_exponents(s.data)
        s.size = (ctx.width, ctx.height) if ctx.height else scene_data.frame_size(s.data, ctx.width)
        ctx.progress.advance("extract", note=s.name)


def _povray_job(ctx: Ctx, s: Scene, pass_name: str) -> dict:
    """Export one pass of one scene and render it with POV-Ray, in one cache entry.

    Export and render share the entry's folder: POV-Ray runs confined to it (render_povray's
    bubblewrap sandbox), and the .pov/.ini stay beside the image.
    """
    from . import export_pov, render_povray

    w, h, aa = s.size[0], s.size[1], ctx.antialias
    key = cache.make_key("povray", scene=s.data_hash, pass_name=pass_name, width=w, height=h, antialias=aa,
                         export_code=ctx.codes["export_pov"], version=ctx.versions["povray"],
                         code=ctx.codes["render_povray"])
    got = ctx.store.get("povray", key)
    if got is not None:
        _count(ctx, "povray", "cached")
        return {"ok": True, "cached": True, **got}
    d = ctx.store.begin("povray", key)
    try:
        res = export_pov.write_pov(s.data, d, pass_name, w, h, antialias=aa)
    except Exception as e:
        _count(ctx, "povray", "failed")
        return {"ok": False, "message": f"export of {s.name!r} ({pass_name}) failed: {type(e).__name__}: {e}"}
    r = render_povray.render(str(res["ini"]), ctx.args.timeout, pass_name=pass_name)
    if not r.get("ok"):
        _count(ctx, "povray", "failed")
        return {"ok": False, "seconds": r.get("seconds"),
                "message": f"POV-Ray failed on {s.name!r} ({pass_name}): {r.get('message') or 'no message'}"}
    img = render_povray.load_image(r["image"])
    metrics.write_exr(d / f"{pass_name}.exr", img)
    metrics.write_preview(d / "preview.png", img)
    files = [str(p.relative_to(d)) for p in sorted(d.rglob("*")) if p.is_file()]
    got = ctx.store.commit("povray", key, files, {
        "seconds": r.get("seconds"), "pass": pass_name, "scene": s.name, "scale": res.get("scale", 1.0),
        "pov": Path(res["pov"]).name, "ini": Path(res["ini"]).name})
    _count(ctx, "povray", "rendered")
    return {"ok": True, "cached": False, **got}


def stage_povray(ctx: Ctx, scenes: list[Scene], on_scene=None):
    """Every scene's POV-Ray jobs, ``ctx.jobs`` at a time; ``on_scene(s)`` once both passes of s are done."""
    todo = [(s, p) for s in scenes if not s.error for p in PASSES]
    ctx.progress.stage("POV-Ray", len(todo))
    with ThreadPoolExecutor(max_workers=max(1, ctx.jobs)) as ex:
        futs = {ex.submit(_povray_job, ctx, s, p): (s, p) for s, p in todo}
        for f in as_completed(futs):
            s, p = futs[f]
            try:
                r = f.result()
            except Exception as e:
                r = {"ok": False, "message": f"POV-Ray job {s.name!r} ({p}) failed: {type(e).__name__}: {e}"}
            if not r.get("ok"):
                ctx.progress.log(f"error: {r['message']}")
            s.pov[p] = r
            ctx.progress.advance("POV-Ray", note=f"{s.name}/{p}")
            if on_scene and all(q in s.pov for q in PASSES):
                on_scene(s)


BLENDER_FILES = ("beauty.exr", "specular.exr", "x.exr")


def blender_key(ctx: Ctx, s: Scene, method_id: str) -> str:
    from phong_approx.core import models

    return cache.make_key("blender", blend=s.blend_hash, method=cache.method_fingerprint(models.get(method_id)),
                          width=s.size[0], height=s.size[1], antialias=ctx.antialias,
                          version=ctx.versions["blender"], blender=ctx.args.blender or "bpy",
                          code=ctx.codes["render_blender"])


BATCH_MARK = "PHONG_APPROX_BATCH_RESULT "


def _batch_child_main(jobs_json: str) -> int:
    """In the child: the whole batch in this process' bpy, one marked JSON line per finished job."""
    from . import render_blender

    jobs = json.loads(Path(jobs_json).read_text())

    def report(i, r):
        print(BATCH_MARK + json.dumps({"index": i, "result": cache.clean_json(dict(r))}, default=str), flush=True)

    render_blender.render_batch(jobs, progress=report)
    return 0


def _batch_in_child(ctx: Ctx, jobs: list, on_progress) -> list:
    """Run render_batch (bpy mode) in ONE child Python process for the whole batch.

    Why not in this process: bpy holds the GIL while it renders, which would stall the pool that
    runs the comparisons; in a child, the comparisons overlap the renders.
    """
    import subprocess

    jobs_json = ctx.store.root / "tmp" / f"batch-{os.getpid()}.json"
    cache.atomic_write_json(jobs_json, jobs)
    cmd = [sys.executable, "-c", "import sys; from phong_pipeline.run import _batch_child_main as m; "
           "sys.exit(m(sys.argv[1]))", str(jobs_json)]
    out: list = [None] * len(jobs)
    tail: list = []
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace",
                          bufsize=1) as p:
        for line in p.stdout:
            if line.startswith(BATCH_MARK):
                msg = json.loads(line[len(BATCH_MARK):])
                out[msg["index"]] = msg["result"]
                on_progress(msg["index"], msg["result"])
            else:
                tail = (tail + [line.rstrip()])[-20:]
    jobs_json.unlink(missing_ok=True)
    if p.returncode != 0:
        why = "\n".join(tail[-8:])
        out = [r if r is not None else {"ok": False, "message": f"the Blender process exited with {p.returncode}: "
                                                                 f"{why}"} for r in out]
    return out


def stage_blender(ctx: Ctx, scenes: list[Scene], methods: list[str], comparer: Comparer | None = None) -> dict:
    """All (scene, method) renders that aren't cached, in one render_batch call (one Blender process).

    Each finished render is handed to ``comparer`` at once (comparisons overlap the batch).
    """
    from . import render_blender

    results: dict = {}
    todo = []
    for s in scenes:
        if s.error:
            continue
        for m in sorted(methods, key=lambda m: m != "exact"):  # exact first: the others' comparisons need it
            key = blender_key(ctx, s, m)
            got = ctx.store.get("blender", key)
            if got is not None:
                results[(s.name, m)] = {"ok": True, "cached": True, **got}
                _count(ctx, "blender", "cached")
                if comparer:
                    comparer.blender_result(s, m, results[(s.name, m)])
            else:
                todo.append((s, m, key))
    ctx.progress.stage("Blender", len(todo))
    if not todo:
        return results
    jobs = []
    for s, m, key in todo:
        d = ctx.store.begin("blender", key)
        jobs.append({"blend": str(s.blend), "method": m, "width": s.size[0], "height": s.size[1],
                     "out_dir": str(d), "antialias": ctx.antialias})
    committed = set()

    def finish(i, r):
        """Commit job i as soon as it is done, so that a run killed later keeps it."""
        if i in committed or r is None:
            return
        s, m, key = todo[i]
        committed.add(i)
        if r.get("ok"):
            try:
                got = ctx.store.commit("blender", key, BLENDER_FILES,
                                       {"seconds": r.get("seconds"), "scene": s.name, "method": m})
                results[(s.name, m)] = {"ok": True, "cached": False, **got}
                _count(ctx, "blender", "rendered")
            except FileNotFoundError as e:
                results[(s.name, m)] = {"ok": False, "message": f"Blender render of {s.name!r} with {m}: {e}"}
                _count(ctx, "blender", "failed")
        else:
            results[(s.name, m)] = {"ok": False, "seconds": r.get("seconds"),
                                    "message": f"Blender failed on {s.name!r} with {m}: "
                                               f"{r.get('message') or 'no message'}"}
            _count(ctx, "blender", "failed")
            ctx.progress.log(f"error: {results[(s.name, m)]['message']}")
        ctx.progress.advance("Blender", note=f"{s.name}/{m}")
        if comparer:
            comparer.blender_result(s, m, results[(s.name, m)])

    def on_progress(*a, **kw):
        # render_batch reports (index, result) when a job finishes; tolerate other shapes
        i = kw.get("index", a[0] if a else None)
        r = kw.get("result", a[1] if len(a) > 1 else None)
        if isinstance(i, int) and isinstance(r, dict) and 0 <= i < len(todo):
            finish(i, r)

    try:
        if ctx.args.blender:  # render_blender runs the Blender binary as its own process
            out = render_blender.render_batch(jobs, blender=ctx.args.blender, progress=on_progress)
        else:
            out = _batch_in_child(ctx, jobs, on_progress)
    except Exception as e:
        out = [{"ok": False, "message": f"the Blender batch failed: {type(e).__name__}: {e}"}] * len(jobs)
    for i, r in enumerate(out or []):
        finish(i, r)
    for i in range(len(todo)):
        if i not in committed:
            finish(i, {"ok": False, "message": "no result from the Blender batch"})
    return results


# --- comparison ------------------------------------------------------------------------------

def _compare_compute(d: str, ref_exr: str, test_dir: str, exact_dir: str | None, pass_name: str,
                     method_id: str, n: float | None, exponents: list) -> tuple[dict, list]:
    """Metrics of one (scene, method, pass), written into the cache entry ``d``; runs in a worker process.

    HDR-FLIP on the linear beauty pass and LDR-FLIP on its sRGB version (the specular pass alone is
    not an image anyone looks at); heatmaps at every gain; the models' predicted error from x, eq. (2).
    """
    from phong_approx.core import models

    t_start = time.process_time()  # CPU time of this worker (FLIP's own threads included)
    d, test_dir = Path(d), Path(test_dir)
    ref = metrics.read_image(ref_exr)
    test = metrics.read_image(test_dir / f"{pass_name}.exr")
    res = metrics.compare(ref, test)
    files = []
    if pass_name == "beauty":
        t_flip = time.process_time()
        hdr = metrics.flip(ref, test, hdr=True)
        ldr = metrics.flip(metrics.linear_to_srgb(metrics.rgb(ref)), metrics.linear_to_srgb(metrics.rgb(test)),
                           hdr=False)
        res["flip_s"] = time.process_time() - t_flip  # the benchmark reports FLIP's share of the work
        res.update(flip_mean=hdr["flip_mean"], flip_median=hdr["flip_median"],
                   flip_ldr_mean=ldr["flip_mean"], flip_ldr_median=ldr["flip_median"])
        metrics.write_png(d / "flip.png", metrics.false_colour(hdr["map"], "magma"))
        files.append("flip.png")
    err = metrics.abs_error(ref, test)
    for g in metrics.HEATMAP_GAINS:
        metrics.write_png(d / f"heat_g{g}.png", metrics.false_colour(err * g))
    metrics.write_preview(d / "test.png", test)
    files += [f"heat_g{g}.png" for g in metrics.HEATMAP_GAINS] + ["test.png"]

    # measured against predicted: the models core at the pixels' x, eq. (2)
    x = metrics.read_image(test_dir / "x.exr")[:, :, 0]
    res["by_x"] = metrics.error_by_x(x, err)
    if exact_dir is not None:
        spec_exact = metrics.read_image(Path(exact_dir) / "specular.exr")
        spec_m = metrics.read_image(test_dir / "specular.exr")
        method = models.get(method_id)
        if cache.method_fingerprint(method) == cache.method_fingerprint(models.get("exact")):
            pred = metrics.rgb(spec_exact)  # S = cos^n = 2^x, eq. (2): the exact pass itself, for any n
        else:
            pred = metrics.predicted_specular(method, x, spec_exact, n=n)
        diff_bl = np.abs(metrics.rgb(spec_m).astype(np.float64) - metrics.rgb(spec_exact))
        res["blender_vs_exact_mean_abs"] = float(diff_bl.mean())
        if pred is not None:
            perr = np.abs(pred.astype(np.float64) - metrics.rgb(spec_exact))
            res["predicted_mean_abs"] = float(perr.mean())
            res["predicted_max_abs"] = float(perr.max())
            res["predicted_basis"] = ("x" if metrics.x_only(method) or n is None else f"x, n={n:g}")
            res["predicted_by_x"] = metrics.error_by_x(x, perr.max(axis=2))
        else:
            res["predicted_basis"] = ("needs n: the scene has several phong_size values "
                                      f"({', '.join(f'{v:g}' for v in exponents[:6])})"
                                      if exponents else "needs n: unknown")
    res["compare_s"] = time.process_time() - t_start
    cache.atomic_write_json(d / "metrics.json", res)
    files.append("metrics.json")
    return res, files


def _record(s: Scene, m: str, p: str, status="ok", message="", **kw) -> dict:
    r = dict.fromkeys(RECORD_FIELDS)
    r.update(scene=s.name, method=m, **{"pass": p}, status=status, message=message)
    r.update({k: v for k, v in kw.items() if k in RECORD_FIELDS or k in ("dir", "by_x", "predicted_by_x")})
    return r


class Comparer:
    """Comparisons in a pool of worker processes, started as soon as each Blender render is there.

    So they overlap the Blender batch (whose single process leaves a core idle between renders)
    instead of following it. A method's comparison waits for the scene's `exact` render (the
    prediction needs its specular pass); `exact` comes first in the batch.
    """

    def __init__(self, ctx: Ctx, scenes: list[Scene], methods: list[str]):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.ctx, self.scenes, self.methods = ctx, scenes, methods
        self.bl: dict = {}
        self.submitted: set = set()
        self.futs: dict = {}
        self.results: dict = {}
        self._lock = threading.Lock()
        # spawn, not fork: this process holds bpy
        self.pool = ProcessPoolExecutor(max_workers=max(1, ctx.jobs), mp_context=multiprocessing.get_context("spawn"))
        n_todo = sum(1 for s in scenes if not s.error for _m in methods for _p in PASSES)
        ctx.progress.stage("compare", n_todo)

    def blender_result(self, s: Scene, m: str, b: dict):
        with self._lock:
            self.bl[(s.name, m)] = b
            self._submit_ready(s)

    def povray_result(self, s: Scene):
        """Both POV-Ray passes of ``s`` are done (the POV-Ray jobs run beside the Blender batch)."""
        with self._lock:
            self._submit_ready(s)

    def _submit_ready(self, s: Scene):
        if not all(p in s.pov for p in PASSES):
            return  # the references are not there yet (povray_result calls again)
        ex = self.bl.get((s.name, "exact"))
        if ex is None and "exact" in self.methods:
            return  # wait for the scene's exact render
        for mm in self.methods:
            if (s.name, mm) in self.bl and (s.name, mm) not in self.submitted:
                self.submitted.add((s.name, mm))
                self._submit(s, mm, self.bl[(s.name, mm)], ex if ex and ex.get("ok") else None)

    def _submit(self, s: Scene, m: str, b: dict, ex: dict | None):
        from phong_approx.core import models

        ctx = self.ctx
        n = s.exponents[0] if len(s.exponents) == 1 else None
        for p in PASSES:
            pov = s.pov.get(p) or {}
            if not (pov.get("ok") and b.get("ok")):
                ctx.progress.advance("compare")
                continue
            key = cache.make_key("compare", ref=pov["key"], test=b["key"], pass_name=p,
                                 exact=ex["key"] if ex else None, n=n, code=ctx.codes["compare"],
                                 method=cache.method_fingerprint(models.get(m)))
            got = ctx.store.get("compare", key)
            if got is not None:
                res = json.loads((Path(got["dir"]) / "metrics.json").read_text())
                res["dir"] = got["dir"]
                self.results[(s.name, m, p)] = res
                _count(ctx, "compare", "cached")
                ctx.progress.advance("compare")
                continue
            d = ctx.store.begin("compare", key)
            f = self.pool.submit(_compare_compute, str(d), str(Path(pov["dir"]) / f"{p}.exr"), b["dir"],
                                 ex["dir"] if ex else None, p, m, n, s.exponents)
            self.futs[f] = (s, m, p, key, d)

    def finish(self) -> list[dict]:
        ctx = self.ctx
        for s in self.scenes:  # anything whose exact never came (failed scene): compare without prediction
            for m in self.methods:
                if (s.name, m) in self.bl and (s.name, m) not in self.submitted:
                    self.submitted.add((s.name, m))
                    self._submit(s, m, self.bl[(s.name, m)], None)
        for f in as_completed(list(self.futs)):
            s, m, p, key, d = self.futs[f]
            try:
                res, files = f.result()
                ctx.store.commit("compare", key, files, {"scene": s.name, "method": m, "pass": p})
                res["dir"] = str(d)
                self.results[(s.name, m, p)] = res
                _count(ctx, "compare", "rendered")
            except Exception as e:
                _count(ctx, "compare", "failed")
                self.results[(s.name, m, p)] = e
            ctx.progress.advance("compare", note=f"{s.name}/{m}")
        self.pool.shutdown()
        return self.records()

    def records(self) -> list[dict]:
        out = []
        for s in self.scenes:
            for m in self.methods:
                b = self.bl.get((s.name, m)) or {}
                for p in PASSES:
                    pov = s.pov.get(p) or {}
                    times = {"blender_s": b.get("seconds"), "povray_s": pov.get("seconds"),
                             "cached": bool(b.get("cached")) and bool(pov.get("cached"))}
                    res = self.results.get((s.name, m, p))
                    if s.error:
                        out.append(_record(s, m, p, "error", s.error))
                    elif not pov.get("ok"):
                        out.append(_record(s, m, p, "error", pov.get("message", "no POV-Ray render"), **times))
                    elif not b.get("ok"):
                        out.append(_record(s, m, p, "error", b.get("message", "no Blender render"), **times))
                    elif isinstance(res, Exception):
                        out.append(_record(s, m, p, "error", f"comparing {s.name!r} {m} ({p}) failed: "
                                                              f"{type(res).__name__}: {res}", **times))
                    elif res is None:
                        out.append(_record(s, m, p, "error", "not compared", **times))
                    else:
                        out.append(_record(s, m, p, **times, **res))
        return out


def stage_compare(ctx: Ctx, scenes: list[Scene], methods: list[str], bl: dict) -> list[dict]:
    """All comparisons at once, for renders that are already there (tests, report fixtures)."""
    c = Comparer(ctx, scenes, methods)
    for s in scenes:
        for m in sorted(methods, key=lambda m: m != "exact"):
            if (s.name, m) in bl:
                c.blender_result(s, m, bl[(s.name, m)])
    return c.finish()


# --- verdicts and outputs --------------------------------------------------------------------

def baseline(records: list[dict]) -> dict:
    """Blender exact vs POV-Ray: mean abs ≤ 1e-4 and fail_fraction ≤ 0.002 on both passes of every scene."""
    rows = []
    for r in records:
        if r["method"] != "exact":
            continue
        ok = (r["status"] == "ok" and r["mean_abs"] is not None and r["mean_abs"] <= BASELINE_MEAN_ABS
              and r["fail_fraction"] <= BASELINE_FAIL_FRACTION)
        rows.append({"scene": r["scene"], "pass": r["pass"], "ok": ok, "mean_abs": r["mean_abs"],
                     "fail_fraction": r["fail_fraction"], "max_abs": r["max_abs"], "status": r["status"],
                     "message": r["message"]})
    return {"ok": bool(rows) and all(x["ok"] for x in rows), "rows": rows,
            "limits": {"mean_abs": BASELINE_MEAN_ABS, "fail_fraction": BASELINE_FAIL_FRACTION}}


def ranking(records: list[dict], methods: list[str]) -> list[dict]:
    """Methods ranked by their specular-pass mean abs error averaged over the scenes."""
    out = []
    for m in methods:
        rs = [r for r in records if r["method"] == m and r["status"] == "ok"]
        spec = [r for r in rs if r["pass"] == "specular"]
        beauty = [r for r in rs if r["pass"] == "beauty"]
        failed = len([r for r in records if r["method"] == m and r["status"] != "ok"])

        def avg(rows, k):
            v = [r[k] for r in rows if r.get(k) is not None]
            return float(np.mean(v)) if v else None

        out.append({
            "method": m, "scenes": len({r["scene"] for r in rs}), "failed": failed,
            "mean_abs": avg(spec, "mean_abs"), "max_abs": max((r["max_abs"] for r in spec), default=None),
            "p99_abs": avg(spec, "p99_abs"), "fail_fraction": avg(beauty, "fail_fraction"),
            "flip_mean": avg(beauty, "flip_mean"), "predicted_mean_abs": avg(spec, "predicted_mean_abs"),
            "blender_s": avg(beauty, "blender_s"),
        })
    out.sort(key=lambda r: (r["mean_abs"] is None, r["mean_abs"] if r["mean_abs"] is not None else 0))
    for i, r in enumerate(out):
        r["rank"] = i + 1
    return out


def thresholds(args, records: list[dict]) -> list[str]:
    bad = []
    checks = (("fail_mean", "mean_abs", "mean abs"), ("fail_max", "max_abs", "max abs"),
              ("fail_flip", "flip_mean", "mean FLIP"))
    for opt, key, label in checks:
        limit = getattr(args, opt, None)
        if limit is None:
            continue
        for r in records:
            if r["status"] != "ok" or r.get(key) is None or (key == "flip_mean" and r["pass"] != "beauty"):
                continue
            if r[key] > limit:
                bad.append(f"{r['method']} on {r['scene']} ({r['pass']}): {label} {r[key]:.3g} > "
                           f"--{opt.replace('_', '-')} {limit:g}")
    return bad


def write_csv(path: Path, records: list[dict]):
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=RECORD_FIELDS, extrasaction="ignore")
    w.writeheader()
    for r in records:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in RECORD_FIELDS})
    cache.atomic_write_text(path, buf.getvalue())


def publish(ctx: Ctx, scenes: list[Scene], methods: list[str], bl: dict, records: list[dict]) -> dict:
    """Readable copies (hard links) of the cached files under --out: renders/ and heatmaps/."""
    paths: dict = {}
    for s in scenes:
        for p in PASSES:
            pov = s.pov.get(p) or {}
            if pov.get("ok"):
                d = Path(pov["dir"])
                base = ctx.out / "renders" / s.slug / "povray"
                # the folder is the job itself: `povray <pass>.ini` there renders <pass>.png again
                # (16-bit linear, times the scale in <pass>.json); <pass>_srgb.png is the preview
                for name, as_name in ((f"{p}.exr", f"{p}.exr"), ("preview.png", f"{p}_srgb.png"),
                                      (f"{p}.png", f"{p}.png"), (f"{p}.json", f"{p}.json"),
                                      (f"{p}.log", f"{p}.log"),
                                      (pov.get("pov"), pov.get("pov")), (pov.get("ini"), pov.get("ini"))):
                    if name and (d / name).exists():
                        cache.link_or_copy(d / name, base / as_name, link=False)
                paths[(s.name, "povray", p)] = f"renders/{s.slug}/povray/{p}_srgb.png"
    for r in records:
        if r["status"] != "ok" or not r.get("dir"):
            continue
        s = next(x for x in scenes if x.name == r["scene"])
        b = bl[(s.name, r["method"])]
        base = ctx.out / "renders" / s.slug / r["method"]
        cache.link_or_copy(Path(b["dir"]) / f"{r['pass']}.exr", base / f"{r['pass']}.exr")
        cache.link_or_copy(Path(r["dir"]) / "test.png", base / f"{r['pass']}_srgb.png")
        if r["pass"] == "specular":
            cache.link_or_copy(Path(b["dir"]) / "x.exr", base / "x.exr")
        hb = ctx.out / "heatmaps" / s.slug / r["method"]
        for g in metrics.HEATMAP_GAINS:
            cache.link_or_copy(Path(r["dir"]) / f"heat_g{g}.png", hb / f"{r['pass']}_g{g}.png")
        if (Path(r["dir"]) / "flip.png").exists():
            cache.link_or_copy(Path(r["dir"]) / "flip.png", hb / f"{r['pass']}_flip.png")
    return paths


def print_summary(results: dict, quiet: bool, file=None):
    from rich.console import Console
    from rich.table import Table

    f = file or sys.stdout
    # a log or pipe gets 120 columns (rich would assume 80 and cut the numbers)
    con = Console(file=f, width=None if f.isatty() and not quiet else 120, no_color=quiet)
    b = results["baseline"]
    verdict = "PASSED" if b["ok"] else "FAILED"
    con.print(f"[bold]Baseline (Blender exact vs POV-Ray, mean abs ≤ {BASELINE_MEAN_ABS:g}, "
              f"fail_fraction ≤ {BASELINE_FAIL_FRACTION:g}): "
              f"[{'green' if b['ok'] else 'red'}]{verdict}[/]")
    t = Table(show_edge=False, pad_edge=False)
    for c in ("scene", "pass", "mean abs", "fail frac", "max abs", ""):
        t.add_column(c, justify="left" if c in ("scene", "pass", "") else "right")
    for row in b["rows"]:
        t.add_row(row["scene"], row["pass"], _fmt(row["mean_abs"]), _fmt(row["fail_fraction"]),
                  _fmt(row["max_abs"]), "ok" if row["ok"] else ("FAIL " + (row["message"] or ""))[:70],
                  style=None if row["ok"] else "red")
    con.print(t)
    t = Table(title="Methods ranked by specular mean abs error across scenes", show_edge=False, pad_edge=False)
    for c in ("#", "method", "mean abs", "max abs", "p99 abs", "fail frac", "FLIP", "predicted", "failed"):
        t.add_column(c, justify="left" if c == "method" else "right")
    for r in results["ranking"]:
        t.add_row(str(r["rank"]), r["method"], _fmt(r["mean_abs"]), _fmt(r["max_abs"]), _fmt(r["p99_abs"]),
                  _fmt(r["fail_fraction"]), _fmt(r["flip_mean"]), _fmt(r["predicted_mean_abs"]),
                  str(r["failed"]) if r["failed"] else "")
    con.print(t)
    for e in results.get("errors", []):
        con.print(f"[red]error:[/] {e}", markup=True, highlight=False)


def _fmt(v) -> str:
    if v is None:
        return "–"
    if v == 0:
        return "0"
    return f"{v:.2e}" if abs(v) < 1e-2 else f"{v:.4f}"


def build_results(ctx: Ctx, scenes: list[Scene], methods: list[str], bl: dict, records: list[dict]) -> dict:
    """The content of results.json (records without their cache folders) and the report's input."""
    from phong_approx.core import models

    args, width, height, versions = ctx.args, ctx.width, ctx.height, ctx.versions
    base = baseline(records)
    rank = ranking(records, methods)
    over = thresholds(args, records)
    errors = sorted({r["message"] for r in records if r["status"] != "ok" and r["message"]})
    render_s = {
        "povray": sum(float(p.get("seconds") or 0) for s in scenes for p in s.pov.values()
                      if p.get("ok") and not p.get("cached")),
        "blender": sum(float(b.get("seconds") or 0) for b in bl.values() if b.get("ok") and not b.get("cached")),
    }
    return {
        "baseline_ok": base["ok"],
        "baseline": base,
        "ok": base["ok"] and not over and not errors,
        "thresholds_exceeded": over,
        "errors": errors,
        "ranking": rank,
        "records": [{k: v for k, v in r.items() if k not in ("dir", "by_x", "predicted_by_x")} for r in records],
        "scenes": [{"name": s.name, "slug": s.slug, "builtin": s.builtin, "description": s.description,
                    "blend": str(s.blend), "exponents": s.exponents, "error": s.error, "size": list(s.size)}
                   for s in scenes],
        "methods": [{"id": m, "title": models.get(m).title, "doc": models.get(m).doc,
                     "ops": models.op_counts(m), "fingerprint": cache.method_fingerprint(models.get(m))[:12]}
                    for m in methods],
        "settings": {"width": width, "height": height, "antialias": ctx.antialias, "jobs": ctx.jobs,
                     "timeout_s": args.timeout, "thresholds": {"fail_mean": args.fail_mean,
                                                               "fail_max": args.fail_max,
                                                               "fail_flip": args.fail_flip}},
        "provenance": {"versions": versions, "command": shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
                       "cwd": os.getcwd(), "machine": machine(), "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                       "stage_s": ctx.timings, "counts": ctx.counts, "render_s": render_s},
    }


def main(args) -> int:
    t_start = time.perf_counter()
    from phong_approx.core import models

    from . import scenes as scenes_mod

    width, height = parse_resolution(args.resolution)
    if args.jobs < 1:
        raise UsageError(f"--jobs must be ≥ 1, got {args.jobs}")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f"--timeout must be a number of seconds > 0, got {args.timeout:g}")
    for opt in ("fail_mean", "fail_max", "fail_flip"):
        v = getattr(args, opt)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise UsageError(f"--{opt.replace('_', '-')} must be a finite number ≥ 0, got {v:g}")
    blends = [check_blend(b) for b in args.blend]
    names = select_scenes(args.scenes, list(scenes_mod.SCENES), bool(blends))
    methods = select_methods(args.methods, list(models.METHODS))
    if not names and not blends:
        raise UsageError("nothing to render: give --scenes and/or --blend")
    from . import render_povray

    try:
        exe = render_povray.povray_exe()
    except render_povray.PovrayMissing as e:
        raise UsageError(f"POV-Ray is missing: {e}") from None
    if not (Path(exe).is_file() and os.access(exe, os.X_OK)):
        raise UsageError(f"POV-Ray is missing: {exe!r} is not an executable file")
    if args.blender and not (Path(args.blender).is_file() and os.access(args.blender, os.X_OK)):
        raise UsageError(f"--blender {args.blender!r} is not an executable file")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    store = cache.Store(Path(args.cache) if args.cache else out / "cache")

    progress = Progress(args.quiet)
    t0 = time.perf_counter()
    versions = _versions(args.blender)
    ctx = Ctx(args, out, store, width, height, bool(args.antialias), args.jobs, progress, versions,
              _code_versions())
    ctx.timings["versions"] = time.perf_counter() - t0
    with progress:
        with _Timer(ctx, "scenes"):
            scenes = stage_scenes(ctx, names, blends)
        with _Timer(ctx, "extract"):
            stage_extract(ctx, scenes)
        comparer = Comparer(ctx, scenes, methods)

        def povray_side():
            with _Timer(ctx, "povray"):
                stage_povray(ctx, scenes, on_scene=comparer.povray_result)

        # POV-Ray's jobs (threads running povray processes) go on beside the Blender batch (one
        # child process): neither keeps both cores busy all the time on its own.
        pov_thread = threading.Thread(target=povray_side, name="povray-stage")
        pov_thread.start()
        try:
            with _Timer(ctx, "blender"):
                bl = stage_blender(ctx, scenes, methods, comparer)
        finally:
            pov_thread.join()
        with _Timer(ctx, "compare"):  # what is left of the comparisons after the batch
            records = comparer.finish()
    with _Timer(ctx, "publish"):
        paths = publish(ctx, scenes, methods, bl, records)
    results = build_results(ctx, scenes, methods, bl, records)
    base, over = results["baseline"], results["thresholds_exceeded"]
    report_error = None
    if not args.no_report:
        from . import report

        # the results are on disk before the report is tried: a failing report loses nothing
        cache.atomic_write_json(out / "results.json", results)
        write_csv(out / "results.csv", results["records"])
        try:
            with _Timer(ctx, "report"):
                report.write_report(out, results, records, scenes, paths)
        except Exception as e:
            report_error = f"the report {out / 'report' / 'index.html'} could not be written: {type(e).__name__}: {e}"
    ctx.timings["total"] = time.perf_counter() - t_start
    cache.atomic_write_json(out / "results.json", results)
    write_csv(out / "results.csv", results["records"])
    print_summary(results, args.quiet)
    if report_error:
        print(f"phong-approx run: error: {report_error}", file=sys.stderr)
    if not base["ok"]:
        print("phong-approx run: BASELINE FAILED — Blender exact does not match POV-Ray (see above)",
              file=sys.stderr)
    for o in over:
        print(f"phong-approx run: threshold exceeded: {o}", file=sys.stderr)
    print(f"results: {out / 'results.json'}   report: {out / 'report' / 'index.html'}"
          f"   ({ctx.timings['total']:.1f} s)")
    return 0 if results["ok"] and not report_error else 1
