"""`phong-approx run`: scenes → extract → POV-Ray / Blender → compare → results → report.

The client (this process) validates the options (:mod:`..client.config`), plans every result with
its cache key (:mod:`..client.plan`), runs the missing ones as pure tasks on Dask
(:mod:`..client.executor`; the stages are :mod:`..stages.registry`'s, their tasks in :mod:`..stages`),
stores each result as its stage's plumbing says (``stages.plumbing``: ``ingest``), publishes what
each stage describes (``publish``), and alone writes the cache and ``--out``: results.json,
results.csv, renders/, heatmaps/ and the report.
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
from ..stages import registry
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
        renderers = [s.name for s in registry.STAGES.values() if s.renderer]
        self.render_s = dict.fromkeys(renderers, 0.0)  # wall time of each renderer's tasks
        self.render_cpu_s = dict.fromkeys(renderers, 0.0)  # their CPU time, every thread
        self.warmup_s = 0.0  # comparison workers' one-off start (compare_scene_task's warmup_s)
        self.spans: list = []  # (start, end) of each POV-Ray process: the stage's busy time
        self.povray_thread_s = 0.0  # how long POV-Ray tasks held their workers' threads
        self.transfer: dict = {}
        self.inputs = {k: [a.key for a in plan_mod.refs_in(spec.kwargs)] for spec in plan.tasks for k in spec.nodes}
        # the report's pixel scripts, made as the images arrive (report_pixels.Prefetch)
        self.pixels = report_pixels.Prefetch() if cfg.report else None
        self.slugs = {s.name: s.slug for s in items}

    def _pixels(self, n, files: dict) -> None:
        """Hand the images of a new result that the report reads out (its stage's ``pixels``) to
        :attr:`pixels`, under the keys the report gives them (report.write_report)."""
        if self.pixels is None or n.manifest is None or n.scene not in self.slugs:
            return
        d, slug = Path(n.manifest["dir"]), self.slugs[n.scene]
        for key, name in stage(n.stage).hooks().pixels(n, files):
            self.pixels.add(f"{slug}/{key}", d / name)

    def _put(self, node, files: dict, meta: dict):
        try:
            node.manifest = self.store.put(node.kind, node.key, files, meta)
        except OSError as e:
            raise _disk_error(e, f"the cache entry {node.kind}/{node.key[:12]} of {display_name(node.scene)}") from None

    def on_done(self, spec, result, error):
        """Store a finished task's results, each as its node's stage says (``stages.plumbing``:
        ``ingest``), and add its figures to the run's (``account``)."""
        t = self.transfer.setdefault(spec.stage, {"tasks": 0, "result_bytes": 0})
        t["tasks"] += 1
        if error is not None:
            for k in spec.nodes:
                self.plan.nodes[k].error = error
            return
        t["result_bytes"] += _nbytes(result)
        if stage(spec.stage).renderer:  # a renderer's task: its time (a Blender task: all its methods')
            self.render_s[spec.stage] = self.render_s.get(spec.stage, 0.0) + float(result.get("seconds") or 0)
            self.render_cpu_s[spec.stage] = self.render_cpu_s.get(spec.stage, 0.0) + float(result.get("cpu_s") or 0)
        figures = stage(spec.stage).hooks().account(spec, result)
        self.spans += figures.get("spans", [])
        self.povray_thread_s += figures.get("thread_s", 0.0)
        self.warmup_s += figures.get("warmup_s", 0.0)
        for k in spec.nodes:
            n = self.plan.nodes[k]
            meta = {"scene": n.scene, "seconds": result.get("seconds"), "worker": result.get("worker")}
            got = stage(n.stage).hooks().ingest(spec, n, result, meta)
            if "error" in got:
                n.error = got["error"]
                continue
            self._put(n, got["files"], got["meta"])
            self._pixels(n, got["files"])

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
                res = stage("compare").hooks().figures(c)
                out.append(res_mod.record(s.name, m, p, **times, **res, dir=c.manifest["dir"]))
    return out


class _View:
    """What a stage's ``publish`` reads: the run's plan, and each scene's compared records."""

    def __init__(self, run: Run, records: list[dict]):
        self.plan = run.plan
        self._records = records

    def records(self, item) -> list[dict]:
        return [r for r in self._records if r["scene"] == item.name and r["status"] == "ok" and r.get("dir")]


def publish(cfg, run: Run, records: list[dict]) -> dict:
    """Readable copies (hard links) of the cached files under --out, as each stage's ``publish``
    describes them (renders/ and heatmaps/); the report's names for them."""
    paths: dict = {}
    view = _View(run, records)
    for st in registry.STAGES.values():
        hooks = st.hooks()
        for s in run.items:
            for f in hooks.publish(view, s):
                if f.src is None:  # a file the stage describes: written here
                    cache.atomic_write_json(cfg.out / f.dest, f.json)
                elif f.optional and not f.src.exists():
                    continue
                else:
                    cache.link_or_copy(f.src, cfg.out / f.dest, link=f.link)
                if f.key:
                    paths[f.key] = f.names or f.dest
    return paths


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
                if ex.timeline is not None:
                    cache.atomic_write_json(cfg.out / "timeline.json", ex.timeline)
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
