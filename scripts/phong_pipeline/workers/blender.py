"""The Blender stage: render jobs with the Phong Approx node groups in Cycles.

:func:`render_batch` ``(jobs, blender=None, progress=None)`` → one result dict per job,
``{ok, seconds, message, warnings}``; ``progress(index, result)`` is called as each job finishes.
A job is one of two forms (same keys otherwise; ``antialias`` optional, default False):

* **one method** ``{"blend": path, "method": id, "width": W, "height": H, "out_dir": dir,
  "antialias": False}`` (:func:`prepare_scene`, the add-on's own material with ``set_method``):
  writes ``out_dir/beauty.exr`` (the Emission colour), ``specular.exr`` (the "specular" AOV) —
  float32 RGB — and ``x.exr`` (the "x" AOV of the first light, one float32 channel);
* **several methods** ``{"blend", "methods": [id, ...], "width", "height", "out_dir",
  "antialias"}`` (:func:`prepare_comparison`, ``phong_approx.blender.comparison``): ONE Cycles
  render for all of them, split by ``aov_files.split_comparison_exr`` into
  ``out_dir/<method>/beauty.exr`` and ``out_dir/<method>/specular.exr`` per method (the same pixels
  as the one-method job of that method, bit for bit) and the method-independent per-light AOVs
  ``out_dir/x.exr``, ``t.exr``, ``K.exr``, ``n.exr`` (layout: ``aov_files``). Its result also has
  ``lights`` (the scene's sub-light names, ``core.lights``: x/t/K hold one channel set per sub-light) and
  ``layer``. Method ids must match ``[A-Za-z0-9][A-Za-z0-9_-]*`` (they name folders): anything
  else, or an empty list, is a ValueError before any rendering; an unknown id fails its job only.

Both forms take ``"auto_camera": True, "aspect": None`` too (as given to the extraction:
:func:`phong_approx.blender.auto_frame.prepare_file`, so both renderers see the same automatic camera),
and also write ``out_dir/objid.exr`` (the object-ID pass of :mod:`phong_approx.blender.object_id`, one
channel "ID"; for the coverage comparison).

ONE Blender process renders the whole batch:

* ``blender=None``: this process' ``bpy`` module, jobs in order, each file opened afresh
  (``open_mainfile`` with ``load_ui=False`` and no embedded scripts; that resets bpy between jobs);
* ``blender=PATH`` (Blender 4.2+): one ``PATH -b --factory-startup --python render_blender.py --
  jobs.json`` subprocess for the batch; this file, run as a script, puts the repository's ``addon``
  (as package ``phong_approx``) and ``scripts`` on ``sys.path`` and needs nothing but bpy. Should
  Blender die in a job, that job fails with Blender's last messages and a new process takes the rest.

The multilayer EXR Blender writes is split with OpenImageIO in the calling process.

Materials and settings (:func:`prepare_scene`, :func:`prepare_comparison`, :func:`apply_render_settings`:
all in :mod:`phong_approx.blender.render_contract`, which the extension's Compare with POV-Ray uses too),
per job: user materials that are not Phong Approx materials are replaced by Phong Approx
ones built from :func:`phong_approx.blender.scene_data.params_for_material` (Principled BSDF mapping;
empty slots and material-less objects get the default Principled's), over the scene's
sub-lights (``core.lights``; others: warning, skipped); Phong Approx materials driven by other lights are rebuilt
over the scene's lights, those driven by exactly the scene's lights keep their own light order
(the order of the sums, hence of the rounding). One-method jobs then ``materials.set_method`` them;
several-method jobs build a comparison material from the same parameters and light order.

Render settings (the contract): Cycles CPU, 1 sample, no denoising, no adaptive sampling, filter
width 0.01 px (samples at pixel centres, like POV-Ray without anti-aliasing), view transform
Standard, look None, exposure 0, gamma 1, film opaque, black world, 0 bounces, no clamping, no
motion blur / depth of field / compositor / sequencer / Freestyle, lights invisible to the camera; view-layer
AOVs "specular" (COLOR) and "x" (VALUE), or for several methods those of ``phong_approx.core.passes``
with the view layer renamed "PA" (Blender caps an EXR channel name at 63 characters and allows no
dot in an AOV name); multilayer 32-bit EXR. ``antialias=True`` (for viewing only): 64 samples,
filter width 1.5 px.

:func:`blender_version` ``(blender=None)`` → e.g. ``"5.0.1"``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

MARK = "PHONG_APPROX_JOB"


class BlenderMissing(Exception):
    """The given Blender binary cannot be run."""


# --- bpy side (the contract lives in the extension: phong_approx.blender.render_contract) ------

def apply_render_settings(scene, width, height, antialias=False, output=None, aovs=None):
    """The contract's render settings: :func:`phong_approx.blender.render_contract.apply_render_settings`."""
    from phong_approx.blender import render_contract

    return render_contract.apply_render_settings(scene, width, height, antialias, output, aovs)


def prepare_scene(method_id: str, warnings: list) -> list:
    """Phong Approx materials with ``method_id``: :func:`phong_approx.blender.render_contract.prepare_scene`."""
    from phong_approx.blender import render_contract

    return render_contract.prepare_scene(method_id, warnings)


def prepare_comparison(method_ids: list, warnings: list) -> list:
    """Comparison materials: :func:`phong_approx.blender.render_contract.prepare_comparison`."""
    from phong_approx.blender import render_contract

    return render_contract.prepare_comparison(method_ids, warnings)


SVM_STACK_ERROR = "out of SVM stack space"  # Cycles' message for a shader it cannot compile


class SvmStackFull(RuntimeError):
    """Cycles could not compile the comparison shader for this many sub-lights (``n_lights``)."""

    def __init__(self, message: str, n_lights: int):
        super().__init__(message)
        self.n_lights = n_lights


def render_job_bpy(job: dict) -> dict:
    """Open, convert, render one job in this process' bpy; writes out_dir/render.exr.

    Returns ``{"warnings"}``, and for a several-method job also ``"lights"`` (the scene's sub-lights,
    whose count is the number of ``x.<i>``/``K.<i>`` AOVs) and ``"layer"``. A several-method job
    whose shader Cycles cannot compile for all its sub-lights at once (out of SVM stack) is rendered
    in batches of sub-lights (:func:`render_batches`) unless ``"light_batches"`` is False.
    """
    if "methods" in job and job.get("light_batches", True):
        return render_batches(job)
    return _render_once(job, None, Path(job["out_dir"]))


def render_batches(job: dict) -> dict:
    """A several-method job in one render, or, when Cycles' shader stack cannot hold its sub-lights,
    in batches of them: the render contract has no shadows and no bounces, so every pass is linear in
    the lights (beauty and specular summed over the batches, the ambient term in the first batch
    only; x, t and K are per light anyway). The batch size halves until a batch compiles; each
    batch is a render of its own (the file opened and converted again), each failed try too.
    Adds ``"light_batches"``: [[a, b], …] (sub-lights a … b−1 each) and ``"batch_tries"`` (renders
    that failed for the stack first), and a warning saying the cost."""
    import math
    import shutil

    out_dir = Path(job["out_dir"])
    try:
        return _render_once(job, None, out_dir)
    except SvmStackFull as e:
        n, first_error = e.n_lights, e
    size, tries = math.ceil(n / 2), 1
    while True:
        ranges = [(a, min(a + size, n)) for a in range(0, n, size)]
        try:
            res = None
            for k, rng in enumerate(ranges):
                got = _render_once(job, rng, out_dir / f"batch{k}")
                res = res or got
            break
        except SvmStackFull:
            tries += 1
            for k in range(len(ranges)):
                shutil.rmtree(out_dir / f"batch{k}", ignore_errors=True)
            if size == 1:
                raise first_error from None
            size = math.ceil(size / 2)
    res["light_batches"] = [list(r) for r in ranges]
    res["batch_tries"] = tries
    res["warnings"] = [*res["warnings"], (
        f"Cycles' shader stack does not hold the comparison shader for {n} sub-lights at once: rendered in "
        f"{len(ranges)} batches of at most {size} sub-lights, summed (the renders are linear in the lights); "
        f"cost: {len(ranges)} renders, and {tries} that ran out of stack first")]
    return res


def _render_once(job: dict, light_range, out_dir: Path) -> dict:
    """One render of ``job`` (its sub-lights ``light_range`` (a, b) only, or all) to out_dir/render.exr."""
    import bpy
    from phong_approx.blender import render_contract, scene_data, user_scene
    from phong_approx.core import passes

    out_dir.mkdir(parents=True, exist_ok=True)
    # open, frame as the extraction did, convert (one method, or the comparison material), object ids
    scene, warnings, _mats = render_contract.open_and_prepare(
        job["blend"], list(job["methods"]) if "methods" in job else job["method"], job.get("auto_camera", True),
        job.get("aspect"), job.get("scene_name"), job.get("area_grid", 2), job.get("textures"),
        **({"light_range": light_range} if light_range is not None else {}))
    extra: dict = {}
    aovs = None
    if "methods" in job:
        lights = user_scene.light_entries(scene, area_grid=job.get("area_grid", 2))
        mine = lights if light_range is None else lights[light_range[0]:light_range[1]]
        aovs = passes.comparison_aovs(job["methods"], len(mine))
        extra = {"lights": [o.name for o, _sub in lights]}
    vl = bpy.context.view_layer
    if aovs is not None:
        vl.name = passes.LAYER  # keeps "<layer>.<pass>.<channel>" within Blender's 63 characters
        extra["layer"] = vl.name
    exr = out_dir / "render.exr"
    if exr.exists():
        exr.unlink()
    apply_render_settings(scene, job["width"], job["height"], job.get("antialias", False), output=exr, aovs=aovs)
    if aovs is not None:  # a temporary file, read once: uncompressed is faster to write and to read
        scene.render.image_settings.exr_codec = "NONE"
        # the hit's normal and position: where a light lies in a surface's plane (core.grazing)
        vl.use_pass_normal = vl.use_pass_position = True
    with scene_data.blender_quiet() as q:
        bpy.ops.render.render(write_still=True)
    if not exr.is_file():
        raise RuntimeError(f"Blender wrote no image for {job['blend']}:\n" + "\n".join(q.text.splitlines()[-8:]))
    if SVM_STACK_ERROR in q.text:  # Cycles renders such a shader black, silently but for this line
        n = len(mine) if "methods" in job else \
            len(user_scene.light_entries(scene, area_grid=job.get("area_grid", 2)))
        raise SvmStackFull(f"{job['blend']}: Cycles cannot run the comparison shader for {n} lights (area lights "
                           f"count as their sub-lights) and {len(job.get('methods', [1]))} method(s): out of SVM "
                           "stack space; compare fewer methods at once (--methods) or use a smaller --area-grid",
                           n)
    return {"warnings": warnings, **extra}


# --- splitting the multilayer EXR (calling process, OpenImageIO) ------------------------------

def split_exr(exr_path, out_dir) -> None:
    """render.exr (multilayer) → beauty.exr, specular.exr (RGB), x.exr, objid.exr and matid.exr (1 channel), float32."""
    from . import aov_files

    exr_path, out_dir = Path(exr_path), Path(out_dir)
    chans, layer = aov_files.read_multilayer(exr_path)
    rgb = ("R", "G", "B")
    for key, pass_name, src, names in (("beauty", "Combined", rgb, rgb), ("specular", "specular", rgb, rgb),
                                       ("x", "x", ("X",), ("X",)), ("objid", "objid", ("X",), ("ID",)),
                                       ("matid", "matid", ("X",), ("ID",))):
        planes = [chans.get(f"{layer}{pass_name}.{c}") for c in src]
        if any(p is None for p in planes):
            if key in ("objid", "matid"):  # optional: the coverage and material passes (blender.object_id)
                continue
            raise OSError(f"{exr_path}: no {key} pass (channels found: {sorted(chans)[:12]})")
        aov_files.write_channels(out_dir / f"{key}.exr", list(names), planes)


def _finish_job(job: dict, res: dict) -> dict:
    """Split the EXR of a rendered job (its time is added to the job's ``seconds``: the Blender
    stage's cost is both); turns a split failure into a failed job."""
    if not res.get("ok"):
        return res
    exr = Path(job["out_dir"]) / "render.exr"
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        if "methods" in job and res.get("light_batches"):
            from . import aov_files

            aov_files.combine_batches(job["out_dir"], job["methods"], res["light_batches"])
        elif "methods" in job:
            from . import aov_files

            aov_files.split_comparison_exr(exr, job["out_dir"], job["methods"], len(res.get("lights", [])))
            exr.unlink()
        else:
            split_exr(exr, job["out_dir"])
            exr.unlink()
    except OSError as e:
        res.update(ok=False, message=f"{_what(job)}: {e}")
    res["seconds"] = float(res.get("seconds") or 0.0) + time.perf_counter() - t0
    if res.get("cpu_s") is not None:
        res["cpu_s"] += time.process_time() - cpu0
    return res


# --- the batch -------------------------------------------------------------------------------

_METHOD_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")  # a folder name of out_dir in several-method jobs


def _what(job: dict) -> str:
    """The job in a message: its file and its method(s)."""
    return f"{job['blend']} ({', '.join(job['methods']) if 'methods' in job else job['method']})"


def _norm_job(j: dict) -> dict:
    out = {"blend": str(j["blend"]), "width": int(j["width"]), "height": int(j["height"]),
           "out_dir": str(Path(j["out_dir"]).resolve()), "antialias": bool(j.get("antialias", False)),
           "auto_camera": bool(j.get("auto_camera", True)),
           "aspect": None if j.get("aspect") is None else float(j["aspect"]),
           "scene_name": None if j.get("scene_name") is None else str(j["scene_name"]),
           "area_grid": int(j.get("area_grid", 2)), "light_batches": bool(j.get("light_batches", True)),
           # material name → the converted Base Color image it reads (stages.blender.texture_job)
           "textures": {str(k): {"path": str(v["path"]), "uv_map": str(v.get("uv_map") or "")}
                        for k, v in (j.get("textures") or {}).items()}}
    if "methods" in j:
        methods = list(dict.fromkeys(str(m) for m in j["methods"]))
        bad = [m for m in methods if not _METHOD_ID.match(m)]
        if not methods or bad:
            raise ValueError(f"job for {j['blend']}: 'methods' must be a non-empty list of method ids"
                             + (f" (not a method id: {bad[0]!r})" if bad else ""))
        out["methods"] = methods
    else:
        out["method"] = str(j["method"])
    return out


def _run_inprocess(jobs, progress):
    results = []
    for i, job in enumerate(jobs):
        t0, cpu0 = time.perf_counter(), time.process_time()
        try:
            extra = render_job_bpy(job)
            res = {"ok": True, "message": "ok", **extra}
        except Exception as e:  # one bad file must not stop the batch
            res = {"ok": False, "message": f"{_what(job)}: {type(e).__name__}: {e}",
                   "warnings": []}
        res["seconds"] = time.perf_counter() - t0
        res["cpu_s"] = time.process_time() - cpu0  # this process, Cycles' threads included
        res = _finish_job(job, res)
        results.append(res)
        if progress is not None:
            progress(i, res)
    return results


def _blender_cmd(blender, jobs_json: Path) -> list:
    return [str(blender), "-b", "--factory-startup", "--python", str(Path(__file__).resolve()), "--",
            str(jobs_json)]


def _run_subprocess(jobs, blender, progress, timeout=None, wrap=None, tmp_root=None):
    import signal
    import threading

    results: list = [None] * len(jobs)
    pending = list(range(len(jobs)))
    with tempfile.TemporaryDirectory(prefix="phong-approx-blender-", dir=tmp_root) as tmp:
        while pending:
            batch = [dict(jobs[i], index=i) for i in pending]
            jobs_json = Path(tmp) / "jobs.json"
            jobs_json.write_text(json.dumps(batch))
            cmd = _blender_cmd(blender, jobs_json)
            try:  # wrapped: its own session, so that a kill reaches a sandbox's inner processes too
                proc = subprocess.Popen(wrap(cmd) if wrap else cmd, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, errors="replace",
                                        start_new_session=bool(wrap))
            except OSError as e:
                raise BlenderMissing(f"cannot run Blender {blender!r}: {e}") from None

            def kill(proc=proc):
                try:
                    os.killpg(proc.pid, signal.SIGKILL) if wrap else proc.kill()
                except ProcessLookupError:
                    pass

            # the whole batch's time limit (the run's --timeout): a hung Blender is killed
            timer = threading.Timer(timeout, kill) if timeout else None
            timer and timer.start()
            tail: list = []
            current = None
            for line in proc.stdout:
                tail = (tail + [line.rstrip()])[-30:]
                m = re.match(rf"^{MARK} (START|DONE) (.*)$", line.strip())
                if not m:
                    continue
                if m.group(1) == "START":
                    current = int(m.group(2))
                    continue
                res = json.loads(m.group(2))
                i = int(res.pop("index"))
                res = _finish_job(jobs[i], res)
                results[i] = res
                pending.remove(i)
                current = None
                if progress is not None:
                    progress(i, res)
            rc = proc.wait()
            if wrap and rc > 128:  # bubblewrap exits 128 + the signal that ended Blender
                rc = 128 - rc
            timed_out = bool(timer) and not timer.is_alive() and rc < 0
            timer and timer.cancel()
            if not pending:
                break
            msg = "\n".join(tail[-12:])
            if timed_out:  # the batch's time is spent: nothing is started again
                what = _what(jobs[current]) if current is not None else "its jobs"
                for i in pending:
                    results[i] = {"ok": False, "seconds": 0.0, "warnings": [],
                                  "message": f"Blender {blender} took more than {timeout:g} s rendering {what}, "
                                             "over the time limit (--timeout; raise it to render this scene)"}
                    if progress is not None:
                        progress(i, results[i])
                break
            if current is None:  # died before or between jobs: nothing to retry safely
                for i in list(pending):
                    results[i] = {"ok": False, "seconds": 0.0, "warnings": [],
                                  "message": f"Blender {blender} exited (status {rc}) before rendering "
                                             f"{jobs[i]['blend']}:\n{msg}"}
                    if progress is not None:
                        progress(i, results[i])
                break
            how = f"crashed (signal {-rc})" if rc < 0 else f"died (status {rc})"
            results[current] = {"ok": False, "seconds": 0.0, "warnings": [],
                                "message": f"Blender {blender} {how} rendering "
                                           f"{_what(jobs[current])}:\n{msg}"}
            pending.remove(current)
            if progress is not None:
                progress(current, results[current])
    return results


def render_batch(jobs, blender=None, progress=None, timeout=None, wrap=None, tmp_root=None) -> list[dict]:
    """Render every job in one Blender process (module doc); never raises for a failing job.
    ``timeout`` (seconds, a ``blender`` binary only): the batch's time limit; the bpy module's
    renders are time-limited by their bpy host (:func:`phong_pipeline.stages.bpy_host.call`).
    ``wrap(argv)`` (a ``blender`` binary only): the command line it runs in (its limits and sandbox:
    ``stages.bpy_host.blender_wrap``), started in a session of its own; ``tmp_root``: where its jobs
    file goes (a folder the sandbox shows it)."""
    jobs = [_norm_job(j) for j in jobs]
    if not jobs:
        return []
    if blender is None:
        return _run_inprocess(jobs, progress)
    return _run_subprocess(jobs, blender, progress, timeout, wrap, tmp_root)


def blender_version(blender=None) -> str:
    if blender is None:
        from importlib import metadata

        try:  # the wheel's version is Blender's ("5.0.1"), without the half-second import of bpy
            return metadata.version("bpy")
        except metadata.PackageNotFoundError:
            import bpy

            return bpy.app.version_string.split()[0]
    try:
        p = subprocess.run([str(blender), "-b", "--factory-startup", "--version"], capture_output=True,
                           text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise BlenderMissing(f"cannot run Blender {blender!r}: {e}") from None
    m = re.search(r"Blender\s+(\d+\.\d+(?:\.\d+)?)", p.stdout + p.stderr)
    if not m:
        raise BlenderMissing(f"{blender}: not a Blender binary (no version in its output)")
    return m.group(1)


# --- run as a script inside a Blender binary --------------------------------------------------

def _bootstrap_packages():
    """Make ``phong_approx`` (repo's addon/) and ``phong_pipeline`` importable in Blender's Python."""
    import importlib.util

    here = Path(__file__).resolve()
    scripts_dir, repo = here.parents[2], here.parents[3]
    if str(scripts_dir) not in sys.path:
        sys.path.insert(0, str(scripts_dir))
    if "phong_approx" not in sys.modules:
        addon = repo / "addon"
        if not (addon / "__init__.py").is_file():  # installed from a wheel: beside phong_pipeline
            addon = scripts_dir / "phong_approx"
        spec = importlib.util.spec_from_file_location("phong_approx", addon / "__init__.py",
                                                      submodule_search_locations=[str(addon)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules["phong_approx"] = mod
        spec.loader.exec_module(mod)


def script_main(argv) -> int:
    _bootstrap_packages()
    jobs = json.loads(Path(argv[0]).read_text())
    from phong_approx.blender import comparison

    # the batch's compare groups: built once, appended into the later files (as the bpy host does)
    comparison.use_group_library(tempfile.mkdtemp(prefix="pa-groups-", dir=Path(argv[0]).parent))
    for job in jobs:
        i = job["index"]
        print(f"{MARK} START {i}", flush=True)
        t0, cpu0 = time.perf_counter(), time.process_time()
        try:
            extra = render_job_bpy(job)
            res = {"ok": True, "message": "ok", **extra}
        except Exception as e:
            traceback.print_exc()
            res = {"ok": False, "message": f"{_what(job)}: {type(e).__name__}: {e}",
                   "warnings": []}
        res["seconds"] = time.perf_counter() - t0
        res["cpu_s"] = time.process_time() - cpu0
        res["index"] = i
        print(f"{MARK} DONE {json.dumps(res)}", flush=True)
    return 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    code = script_main(args)
    sys.stdout.flush()
    os._exit(code)  # Blender would otherwise go on parsing its own command line
