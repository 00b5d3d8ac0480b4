"""`phong-approx run`: scenes → extract → POV-Ray / Blender → compare → results → report.

The client (this process) validates the options (:mod:`..client.config`), plans every result with
its cache key (:mod:`..client.plan`), runs the missing ones as pure tasks on Dask
(:mod:`..client.executor`; the stages are :mod:`..stages.registry`'s, their tasks in :mod:`..stages`),
stores each result as its stage's ``ingest`` says (:meth:`Run.ingest_files` and the others), and
alone writes the cache and ``--out``: results.json, results.csv, renders/, heatmaps/ and the report.
It never imports bpy (tests/test_run.py checks it). An unchanged re-run finds every result cached
and starts no cluster.

Exit status: 0 all good (files that render nothing are skipped, said, and not an error); 1 a threshold
exceeded, the baseline failed, a scene or job failed (the others are complete), a --blend file that is
missing, empty or not a .blend (its error row; the rest of the batch runs), or the disk filled up (every
finished result stays cached: free space and run the same command again); 2 a usage error, or no usable
input at all, before any work.
"""

from __future__ import annotations

import errno
import json
import sys
import time
from pathlib import Path

from phong_approx.core import scene_desc
from phong_approx.core.untrusted import display_name

from ..cli import UsageError
from ..client import cache, config, gates, report_pixels
from ..client import plan as plan_mod
from ..client import results as res_mod
from ..compare import metrics
from ..stages import compare as compare_stage
from ..stages.registry import get as stage

add_arguments = config.add_arguments
PASSES = plan_mod.PASSES


class DiskError(Exception):
    """Writing the cache or --out failed (no space, read-only): the run stops with this message."""


def _disk_error(e: OSError, what: str) -> DiskError:
    why = "no space left on the device" if e.errno == errno.ENOSPC else (e.strerror or str(e))
    return DiskError(f"cannot write {what}: {why} ({getattr(e, 'filename', None) or ''}). Every result "
                     "finished before this is kept in the cache; free space and run the same command again")


class Run:
    """The client's state of one run: the plan's nodes fill in as tasks complete."""

    def __init__(self, cfg, store, plan, items, progress):
        self.cfg, self.store, self.plan, self.items, self.progress = cfg, store, plan, items, progress
        self.render_s = {"povray": 0.0, "blender": 0.0}  # wall time of each renderer's tasks
        self.render_cpu_s = {"povray": 0.0, "blender": 0.0}  # their CPU time, every thread
        self.warmup_s = 0.0  # comparison workers' one-off start (compare_scene_task's warmup_s)
        self.spans: list = []  # (start, end) of each POV-Ray process: the stage's busy time
        self.povray_thread_s = 0.0  # how long POV-Ray tasks held their workers' threads
        self.transfer: dict = {}
        self.inputs = {k: [a.key for a in plan_mod.refs_in(spec.args)] for spec in plan.tasks for k in spec.nodes}
        # the report's pixel scripts, made as the images arrive (report_pixels.Prefetch)
        self.pixels = report_pixels.Prefetch() if cfg.report else None
        self.slugs = {s.name: s.slug for s in items}

    def _pixels(self, n, who: str, files: dict) -> None:
        """Hand the images of a new result that the report reads out to :attr:`pixels`, under the
        keys the report gives them (report.write_report)."""
        if self.pixels is None or n.manifest is None or n.scene not in self.slugs:
            return
        d, slug = Path(n.manifest["dir"]), self.slugs[n.scene]
        for p in PASSES:
            if f"{p}.exr" in files:
                self.pixels.add(f"{slug}/{who}/{p}", d / f"{p}.exr")
        if "flip.png" in files:
            self.pixels.add(f"{slug}/{who}/{n.pass_name}/flip", d / "flip.png")

    def _put(self, node, files: dict, meta: dict):
        try:
            node.manifest = self.store.put(node.kind, node.key, files, meta)
        except OSError as e:
            raise _disk_error(e, f"the cache entry {node.kind}/{node.key[:12]} of {display_name(node.scene)}") from None

    def on_done(self, spec, result, error):
        t = self.transfer.setdefault(spec.stage, {"tasks": 0, "result_bytes": 0})
        t["tasks"] += 1
        if error is not None:
            for k in spec.nodes:
                self.plan.nodes[k].error = error
            return
        t["result_bytes"] += _nbytes(result)
        if spec.stage in self.render_s:  # a renderer's task: its time (a Blender task: all its methods')
            self.render_s[spec.stage] += float(result.get("seconds") or 0)
            self.render_cpu_s[spec.stage] += float(result.get("cpu_s") or 0)
        for k in spec.nodes:
            n = self.plan.nodes[k]
            meta = {"scene": n.scene, "seconds": result.get("seconds"), "worker": result.get("worker")}
            getattr(self, f"ingest_{stage(n.stage).ingest}")(spec, n, result, meta)

    # how each stage's result goes into the cache (stages.registry's ``ingest``)

    def ingest_files(self, spec, n, result, meta):
        self._put(n, result["files"], meta)

    def ingest_extract(self, spec, n, result, meta):
        self._put(n, result["files"], {**meta, "warnings": result.get("warnings", [])})

    def ingest_povray(self, spec, n, result, meta):
        """One POV-Ray run: the scene's passes, each its own cache entry."""
        if n.key == spec.nodes[0]:  # the run's busy time and the time its task held a thread, once
            for k in ("span", "exposure_span"):  # the POV-Ray processes (a second one: further exposures)
                if result.get(k):
                    self.spans.append(tuple(result[k]))
            self.povray_thread_s += float(result.get("thread_s") or 0)
        mine = result["passes"][n.pass_name]
        meta.update({k: mine.get(k) for k in ("scale", "pov", "ini", "size", "seconds", "cpu_s", "exposures", "quant_floor")},
                    **{k: result.get(k) for k in ("confined", "span", "exported", "thread_s", "exposure_span", "exposure_frames")}, **{"pass": n.pass_name},
                    passes=sorted(result["passes"]))
        self._put(n, mine["files"], meta)
        self._pixels(n, "povray", mine["files"])

    def ingest_render(self, spec, n, result, meta):
        """One Cycles render: every method's images, and the scene's shared AOVs."""
        files = result["methods"][n.method]["files"] if n.method else result["shared"]["files"]
        self._put(n, files, {**meta, "method": n.method, "methods": sorted(result["methods"]),
                             "warnings": result.get("warnings", []), "size": result["size"],
                             "lights": result.get("lights", []), "light_batches": result.get("light_batches"),
                             "batch_tries": result.get("batch_tries")})
        if n.method:
            self._pixels(n, n.method, files)

    def ingest_items(self, spec, n, result, meta):
        """One compare task: several (method, pass) items of a scene."""
        if n.key == spec.nodes[0]:
            self.warmup_s += float(result.get("warmup_s") or 0.0)
        item = result["results"][compare_stage.item_key(n.method, n.pass_name)]
        if "error" in item:
            n.error = item["error"]
            return
        meta.update(method=n.method, **{"pass": n.pass_name})
        self._put(n, item["files"], meta)
        self._pixels(n, n.method, {k: v for k, v in item["files"].items() if k == "flip.png"})

    def failure(self, key) -> str | None:
        """Why a result is missing: its own error, or the first failed input's (upstream first)."""
        n = self.plan.nodes[key]
        for k in self.inputs.get(key, []):
            if k in self.plan.nodes and self.plan.nodes[k].manifest is None:
                why = self.failure(k)
                if why:
                    return why
        return n.error if n.manifest is None else None

    def counts(self) -> dict:
        out: dict = {}
        for k, n in self.plan.nodes.items():
            c = out.setdefault(stage(n.stage).counted_as, {"rendered": 0, "cached": 0, "failed": 0})
            if n.manifest is not None:
                c["rendered" if n.needed else "cached"] += 1
            elif scene_desc.is_skipped(n.error):  # a file that renders nothing, where it was found
                if not any(scene_desc.is_skipped(self.plan.nodes[i].error) for i in self.inputs.get(k, [])
                           if i in self.plan.nodes):
                    c["skipped"] = c.get("skipped", 0) + 1
            elif n.error and not any(self.plan.nodes[i].manifest is None and self.plan.nodes[i].error
                                     for i in self.inputs.get(k, []) if i in self.plan.nodes):
                c["failed"] += 1
        return out


def busy_time(spans) -> float:
    """Seconds during which at least one of the ``(start, end)`` intervals was running (their union)."""
    total, end = 0.0, None
    for a, b in sorted(spans):
        if end is None or a > end:
            total += b - a
            end = b
        elif b > end:
            total += b - end
            end = b
    return total


def _nbytes(o) -> int:
    if isinstance(o, bytes | bytearray):
        return len(o)
    if isinstance(o, dict):
        return sum(_nbytes(v) for v in o.values())
    if isinstance(o, list | tuple):
        return sum(_nbytes(v) for v in o)
    return 0


def _scene_facts(run: Run, s: plan_mod.SceneItem):
    """Fill a scene item from its cached results: size, exponents, warnings, per-pass POV-Ray entries."""
    from ..stages.extract import exponents, frame_size

    ex = run.plan.get("extract", s.name)
    if ex is None:  # never planned: its error is known from the start (a file that is no .blend)
        return
    if ex.manifest is None:
        s.error = run.failure(ex.key) or f"reading {s.name!r} gave no scene data"
        if scene_desc.is_skipped(s.error):  # it renders nothing: skipped, not failed
            s.skipped, s.error = s.error, None
        return
    meta = scene_desc.load_meta(Path(ex.manifest["dir"]), s.name)
    s.exponents = exponents(meta)
    try:
        s.size = frame_size(meta, run.cfg.width, run.cfg.height, run.cfg.max_pixels)
    except scene_desc.FrameTooLarge as e:
        s.error = f"{display_name(s.name)}: {e}"
        return
    warns = list(meta.get("warnings") or [])
    for m in run.cfg.methods:
        b = run.plan.get("blender", s.name, m)
        if b.manifest:
            warns += b.manifest.get("warnings") or []
    s.warnings = list(dict.fromkeys(warns))
    s.compared = meta.get("compared")
    for p in PASSES:
        n = run.plan.get("povray", s.name, pass_name=p)
        s.pov[p] = ({"ok": True, **n.manifest} if n.manifest else
                    {"ok": False, "message": run.failure(n.key) or "no POV-Ray render"})


def _records(run: Run) -> list[dict]:
    out = []
    for s in run.items:
        for m in run.cfg.methods:
            b = run.plan.get("blender", s.name, m)
            if b is None:  # not planned (plan.make_plan): the scene's own error on each of its records
                out += [res_mod.record(s.name, m, p, "error", s.error or "not compared", cached=False)
                        for p in PASSES]
                continue
            for p in PASSES:
                pov = run.plan.get("povray", s.name, pass_name=p)
                c = run.plan.get("compare", s.name, m, p)
                times = {"blender_s": (b.manifest or {}).get("seconds"), "povray_s": (pov.manifest or {}).get("seconds"),
                         "light_batches": (b.manifest or {}).get("light_batches"),
                         "cached": not b.needed and not pov.needed}
                if c.manifest is None:
                    why = s.error or s.skipped or run.failure(c.key) or "not compared"
                    out.append(res_mod.record(s.name, m, p, "skipped" if s.skipped else "error", why, **times))
                    continue
                res = json.loads((Path(c.manifest["dir"]) / "metrics.json").read_text())
                out.append(res_mod.record(s.name, m, p, **times, **res, dir=c.manifest["dir"]))
    return out


def publish(cfg, run: Run, records: list[dict]) -> dict:
    """Readable copies (hard links) of the cached files under --out: renders/ and heatmaps/."""
    paths: dict = {}
    for s in run.items:
        for p in PASSES:
            pov = s.pov.get(p) or {}
            if not pov.get("ok"):
                continue
            d = Path(pov["dir"])
            base = cfg.out / "renders" / s.slug / "povray"
            # the folder is the job itself: `povray <pass>.ini` there renders <pass>.png again
            # (16-bit linear, times the scale in <pass>.json); <pass>_srgb.png is the preview
            for name, as_name in ((f"{p}.exr", f"{p}.exr"), ("preview.png", f"{p}_srgb.png"),
                                  (f"{p}.png", f"{p}.png"), (f"{p}.json", f"{p}.json"), (f"{p}.log", f"{p}.log"),
                                  (pov.get("pov"), pov.get("pov")), (pov.get("ini"), pov.get("ini"))):
                if name and (d / name).exists():
                    cache.link_or_copy(d / name, base / as_name, link=False)
            paths[(s.name, "povray", p)] = f"renders/{s.slug}/povray/{p}_srgb.png"
            if (base / f"{p}.exr").is_file():
                paths[("exr", s.name, "povray", p)] = f"renders/{s.slug}/povray/{p}.exr"  # the report's links, readout
        publish_ids(cfg, run, s, paths)
    slugs = {s.name: s.slug for s in run.items}
    for r in records:
        if r["status"] != "ok" or not r.get("dir"):
            continue
        b = run.plan.get("blender", r["scene"], r["method"]).manifest
        base = cfg.out / "renders" / slugs[r["scene"]] / r["method"]
        cache.link_or_copy(Path(b["dir"]) / f"{r['pass']}.exr", base / f"{r['pass']}.exr")
        paths[("exr", r["scene"], r["method"], r["pass"])] = f"renders/{slugs[r['scene']]}/{r['method']}/{r['pass']}.exr"
        cache.link_or_copy(Path(r["dir"]) / "test.png", base / f"{r['pass']}_srgb.png")
        if r["pass"] == "specular":  # the scene's per-light x, eq. (2), n and material ids beside each method
            aovs = run.plan.get("aovs", r["scene"]).manifest
            for name in ("x.exr", "n.exr", "matid.exr"):
                if (Path(aovs["dir"]) / name).is_file():
                    cache.link_or_copy(Path(aovs["dir"]) / name, base / name)
        hb = cfg.out / "heatmaps" / slugs[r["scene"]] / r["method"]
        for g in metrics.HEATMAP_GAINS:
            cache.link_or_copy(Path(r["dir"]) / f"heat_g{g}.png", hb / f"{r['pass']}_g{g}.png")
        if (Path(r["dir"]) / "flip.png").exists():
            cache.link_or_copy(Path(r["dir"]) / "flip.png", hb / f"{r['pass']}_flip.png")
    return paths


def publish_ids(cfg, run: Run, s, paths: dict) -> None:
    """A scene's id passes under ``renders/<slug>/ids`` (``paths[("ids", scene)]``, the report's pixel
    readout, ``report_pixels.IdPlanes``): POV-Ray's ``id.png`` and its sidecar ``id.json`` (id/65535),
    Cycles' ``objid.exr`` and ``matid.exr``, and ``names.json``, the names of their ids
    (``core.breakdown.object_table``)."""
    from phong_approx.core import breakdown
    from phong_approx.core.contract import ID_PASS

    pov, aov, ex = (run.plan.get("povray", s.name, pass_name=ID_PASS), run.plan.get("aovs", s.name),
                    run.plan.get("extract", s.name))
    base = cfg.out / "renders" / s.slug / "ids"
    found = [(Path(n.manifest["dir"]) / f, f) for n, names in ((pov, ("id.png", "id.json")), (aov, ("objid.exr", "matid.exr")))
             if n is not None and n.manifest for f in names if (Path(n.manifest["dir"]) / f).is_file()]
    if not found or ex is None or not ex.manifest:
        return
    for src, name in found:
        cache.link_or_copy(src, base / name)
    table = breakdown.object_table(scene_desc.load_meta(Path(ex.manifest["dir"]), s.name))
    cache.atomic_write_json(base / "names.json", {"objects": {k: o["name"] for k, o in table["objects"].items()},
                                                  "materials": table["materials"]})
    paths[("ids", s.name)] = f"renders/{s.slug}/ids"


def method_info(methods) -> list[dict]:
    from phong_approx.core import models

    return [{"id": m, "title": models.get(m).title, "doc": models.get(m).doc, "ops": models.op_counts(m),
             "fingerprint": cache.method_fingerprint(models.get(m))[:12]} for m in methods]


def _check_povray(cfg):
    import os

    from phong_approx.core import povray_run

    from ..stages import TaskFailed
    from ..stages import povray as povray_stage
    from ..workers import povray

    try:  # the embedded cluster's workers read it from this environment
        povray_stage.in_flight()
    except TaskFailed as e:
        raise UsageError(str(e).replace(" on worker this process", "")) from None

    try:
        exe = povray.povray_exe()
        povray_run.limits_prefix(cfg.memory_bytes)
    except povray.PovrayMissing as e:
        raise UsageError(f"POV-Ray is missing: {e}") from None
    if not (Path(exe).is_file() and os.access(exe, os.X_OK)):
        raise UsageError(f"POV-Ray is missing: {exe!r} is not an executable file")
    if cfg.scheduler:  # each worker reports its own sandbox (executor.route)
        return
    if not povray.sandbox_available():  # the bpy host's sandbox is the same bubblewrap (stages.bpy_sandbox)
        from ..stages import bpy_sandbox

        if not cfg.allow_unconfined:
            raise UsageError(f"{povray_run.UNCONFINED_WARNING}, and so does the bpy host. Install bubblewrap "
                             "(apt-get install bubblewrap) or pass --allow-unconfined to run POV-Ray and Blender "
                             "without it")
        print(f"phong-approx run: warning: --allow-unconfined: {povray_run.UNCONFINED_WARNING}", file=sys.stderr)
        print(f"phong-approx run: warning: --allow-unconfined: {bpy_sandbox.UNCONFINED_WARNING}", file=sys.stderr)


def confinement(items) -> dict:
    """How the run's POV-Ray references were rendered, as each worker recorded it (cached ones too):
    ``{"povray": "bubblewrap" | "unconfined" | "mixed" | None, "unconfined": ["scene/pass", …]}``."""
    done = [(s.name, p, bool(r.get("confined"))) for s in items for p, r in s.pov.items() if r.get("ok")]
    bad = [f"{n}/{p}" for n, p, c in done if not c]
    state = None if not done else "unconfined" if len(bad) == len(done) else "mixed" if bad else "bubblewrap"
    return {"povray": state, "unconfined": bad}


RUN_TMP_PREFIX = "pa-run-"


def main(args) -> int:
    """The run (module doc), with a private temporary directory of its own (``private.own_tempdir``):
    the Dask cluster's scratch and TLS files, the pools' and the workers' temporary files go there."""
    from phong_approx.core import private

    with private.own_tempdir(RUN_TMP_PREFIX):
        return _main(args)


def _main(args) -> int:
    from ..client import provenance
    from ..client.progress import Progress

    t_start = time.perf_counter()
    cfg = config.from_args(args)
    _check_povray(cfg)
    from ..stages import sweep_scratch

    sweep_scratch()  # scratch folders of our killed runs (pid and owner checked)
    items = plan_mod.scene_items(cfg)
    for what in gates.unused(cfg.gate_file, [s.name for s in items], cfg.methods):
        print(f"phong-approx run: note: --thresholds {cfg.gate_file['file']} names {what}, which this run "
              "does not compare: its thresholds check nothing here", file=sys.stderr)
    timings: dict = {}
    t0 = time.perf_counter()
    versions = provenance.versions(cfg.blender, cfg.cache)
    store = cache.Store(cfg.cache)
    plan = plan_mod.make_plan(cfg, items, store, versions, plan_mod.code_versions())
    timings["plan"] = time.perf_counter() - t0
    progress = Progress(cfg.quiet)
    run = Run(cfg, store, plan, items, progress)
    cluster = None
    try:
        if plan.tasks:
            from ..client.executor import Executor

            t0 = time.perf_counter()
            with progress, Executor(cfg, versions, progress) as ex:
                timings["cluster"] = time.perf_counter() - t0
                cluster = ex.describe()
                t0 = time.perf_counter()
                ex.run(plan, run.on_done)
                timings["tasks"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        for s in items:
            _scene_facts(run, s)
        records = _records(run)
        try:
            paths = publish(cfg, run, records)
        except OSError as e:
            raise _disk_error(e, f"the renders under --out {str(cfg.out)!r}") from None
        timings["publish"] = time.perf_counter() - t0
    except DiskError as e:
        print(f"phong-approx run: error: {e}", file=sys.stderr)
        if run.pixels is not None:
            run.pixels.close()
        return 1
    scenes_json = [{"name": s.name, "slug": s.slug, "builtin": s.builtin, "description": s.description,
                    "blend": str(s.blend) if s.blend else None, "exponents": s.exponents, "error": s.error,
                    "skipped": s.skipped,
                    "warnings": s.warnings, "compared": s.compared,
                    "light_batches": (getattr(run.plan.get("blender", s.name, "exact"), "manifest", None) or {}).get("light_batches"),
                    "size": list(s.size)} for s in items]
    settings = {"width": cfg.width, "height": cfg.height, "antialias": cfg.antialias, "jobs": cfg.jobs, "flip": cfg.flip,
                "scheduler": cfg.scheduler, "timeout_s": cfg.timeout, "thresholds": cfg.thresholds(),
                "memory_limit_gb": cfg.memory_bytes / 2**30, "allow_unconfined": cfg.allow_unconfined,
                "povray_scale": cfg.povray_scale, "light_batches": cfg.light_batches, "bounds": cfg.bounds,
                "memory_budget_gb": cfg.memory_budget / 2**30 if cfg.memory_budget else None}

    def build():
        prov = provenance.record(versions, cluster, timings, run.counts(), run.render_s, run.transfer,
                                 run.render_cpu_s, run.warmup_s,
                                 {"busy_s": busy_time(run.spans), "thread_s": run.povray_thread_s})
        out = res_mod.build(records, list(cfg.methods), scenes_json, method_info(cfg.methods), settings, prov,
                            cfg.gates, cfg.gate_file)
        out["confinement"] = confinement(items)
        return out

    try:
        return _write_outputs(cfg, build, records, items, paths, t_start, timings, run.pixels)
    finally:
        if run.pixels is not None:
            run.pixels.close()


def _write_outputs(cfg, build, records, items, paths, t_start, timings, pixels=None) -> int:
    results = build()
    report_error = None
    try:
        # the results are on disk before the report is tried: a failing report loses nothing
        cache.atomic_write_json(cfg.out / "results.json", results)
        cache.atomic_write_text(cfg.out / "results.csv", res_mod.csv_text(results["records"]))
        cache.atomic_write_text(cfg.out / "results_by_object.csv", res_mod.by_object_csv_text(results["records"]))
        if cfg.report:
            from ..client import report

            t0 = time.perf_counter()
            try:
                report.write_report(cfg.out, results, records, items, paths, pixels=pixels)
            except OSError:
                raise
            except Exception as e:
                report_error = (f"the report {cfg.out / 'report' / 'index.html'} could not be written: "
                                f"{type(e).__name__}: {e}")
            timings["report"] = time.perf_counter() - t0
        timings["total"] = time.perf_counter() - t_start
        results = build()
        cache.atomic_write_json(cfg.out / "results.json", results)
    except OSError as e:
        print(f"phong-approx run: error: {_disk_error(e, f'the results under --out {str(cfg.out)!r}')}",
              file=sys.stderr)
        return 1
    # with --json, stdout is the JSON alone: the summary and the paths go to stderr
    human = sys.stderr if cfg.json else sys.stdout
    try:  # the outputs are on disk already: a console that fails (a closed pipe, a rich bug) loses nothing
        res_mod.print_summary(results, cfg.quiet, file=human)
    except (Exception, SystemExit) as e:  # rich ends a broken pipe with SystemExit(1): not the run's status
        print(f"phong-approx run: error: the summary could not be printed ({type(e).__name__}: {e}); "
              f"the results are in {cfg.out / 'results.json'}", file=sys.stderr)
    if report_error:
        print(f"phong-approx run: error: {report_error}", file=sys.stderr)
    if not results["baseline"]["ok"]:
        print("phong-approx run: BASELINE FAILED — Blender exact does not match POV-Ray (see above)",
              file=sys.stderr)
    for o in results["thresholds_exceeded"]:
        print(f"phong-approx run: threshold exceeded: {o}", file=sys.stderr)
    print(f"results: {cfg.out / 'results.json'}   report: {cfg.out / 'report' / 'index.html'}"
          f"   ({timings['total']:.1f} s)", file=human)
    if cfg.json:
        print(json.dumps(verdicts(results) | {"report_error": report_error}, indent=2, ensure_ascii=False))
    return 0 if results["ok"] and not report_error else 1


def verdicts(results: dict) -> dict:
    """What ``run --json`` prints: the verdicts, the gates and the ranking (results.json has the records)."""
    keys = ("schema_version", "ok", "baseline_ok", "baseline", "thresholds_exceeded", "gates", "errors", "ranking")
    return {k: results[k] for k in keys} | {"version": results["provenance"]["phong_approx"]["version"]}
