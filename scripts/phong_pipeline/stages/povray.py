"""Stage 3, POV-Ray: scene data (bytes) → the exported job and its rendered exact references (bytes).

Export (:mod:`phong_approx.core.export_pov`) and render (:mod:`phong_pipeline.workers.povray`, confined
to the job folder by bubblewrap — refused without it unless the run allows it —, with the run's
memory and CPU-time limits: :mod:`.worker_limits`) share one temporary job folder on the worker; the
result carries, per pass, every file of its job, so that the client's copy is runnable again with
``povray <pass>.ini``, plus ``<pass>.exr`` (float32, the scale multiplied back) and a preview.

POV-Ray mostly waits (:mod:`phong_approx.core.povray_run`: a small pass is mostly its own message
polling, at the start and end of a run and between frames, not CPU). So a scene's passes are ONE
POV-Ray run, a frame each (:func:`phong_approx.core.export_pov.write_passes`), with
``--antialias`` one run for the anti-aliased passes and one for the id pass. A task does not hold
its worker's thread while POV-Ray waits: once POV-Ray runs (or its wave waits), the task *secedes*
from the worker's thread pool (``distributed.secede``) and the worker takes its next task at once.
How many run at once is the run's bound (:mod:`.bounds`): at most ``--jobs`` POV-Ray processes on
the whole cluster, each within the memory budget (its estimate from the scene's triangles and
frames); an exported job takes the next free slot, whatever the other jobs' exports. With
``--no-bounds`` (the old scheduling) up to :func:`in_flight` POV-Ray processes run at a time per
worker process, and the runs of a wave start together, once every job of it is exported
(:func:`wait_for_wave`, ``client.executor.povray_waves``), so that their waits overlap. The images
are those of each pass rendered alone, bit for bit (tested).
"""

from __future__ import annotations

import functools
import os
import threading
import time
from pathlib import Path

from phong_approx.core.contract import ID_PASS
from phong_approx.core.untrusted import display_name

from . import (
    TaskFailed,
    bounds,
    leave_thread_pool,
    publish_progress,
    require,
    scratch,
    worker_limits,
    worker_name,
)
from .extract import check_budget, load_data, scene_meta, task_frame_size

# POV-Ray processes at once per worker process: 12 start all of the default suite's 8 runs at once
# on 2 workers (a small run is mostly idle, so many overlap well: docs/benchmarks); larger jobs are
# CPU-bound and share the
# cores, and the bound keeps the memory of many big scenes' POV-Rays in check.
IN_FLIGHT = 12
IN_FLIGHT_ENV = "PHONG_APPROX_POVRAY_IN_FLIGHT"


def in_flight() -> int:
    """POV-Ray processes at once per worker: $PHONG_APPROX_POVRAY_IN_FLIGHT (an integer ≥ 1), else 12."""
    v = os.environ.get(IN_FLIGHT_ENV, "").strip()
    if not v:
        return IN_FLIGHT
    try:
        n = int(v)
    except ValueError:
        n = 0
    if n < 1:
        raise TaskFailed(f"{IN_FLIGHT_ENV}={v!r} on worker {worker_name()}: expected an integer ≥ 1")
    return n


@functools.cache
def _slots(n: int) -> threading.BoundedSemaphore:
    return threading.BoundedSemaphore(n)


def run_slot(meta: dict, w: int, h: int, frames: int, what: str):
    """The slot a POV-Ray run of ``frames`` frames of ``w`` × ``h`` holds while it runs: one of the run's
    ``--jobs`` and its estimated memory (:func:`.bounds.slot`), or without bounds one of this worker's
    :func:`in_flight`."""
    if bounds.settings() is None:
        return _slots(in_flight())
    need = bounds.povray_bytes(int(meta.get("triangles") or 0), w * h, frames)
    return bounds.slot("povray", need, f"POV-Ray jobs {what}")


def povray_task(data: dict, scene: str, passes, width: int, height: int | None, antialias: bool,
                timeout_s: float, limits: dict | None = None, scale_from: str = "image",
                start_after: dict | None = None) -> dict:
    """``{"passes": {pass: {"files", "scale", "pov", "ini", "size", "seconds", "cpu_s"}}, "seconds", "cpu_s",
    "span", "thread_s", "confined", "size", "worker"}``: the passes ``passes`` of one scene, in ONE
    POV-Ray run (:func:`phong_approx.core.export_pov.write_passes`: a frame per pass), and where a
    pass's image is far below its bound, a second run of further exposures (``exposure_frames``,
    ``exposure_s``, ``exposure_span``; each pass's ``exposures``: the scales its EXR was merged
    from, ``quant_floor``: the floor they leave). ``seconds``:
    POV-Ray's wall time, both runs; ``cpu_s``: its CPU time, every thread (each pass: an equal share of both);
    ``span``: when the first run started and ended, epoch seconds (``exported``: when its job was written);
    ``thread_s``: how long the task held its
    worker's thread: all of it but POV-Ray's run, once it seceded; ``limits``: the run's task-scope limits
    (:mod:`phong_pipeline.limits`); ``timeout_s``: the time limit of one pass (the run has it once per pass);
    ``start_after``: its place in its wave (``{"wave", "index", "size"}``, ``client.executor.povray_waves``):
    the exported job waits, outside the thread pool, for the wave's other jobs to be exported
    (:func:`wait_for_wave`), and they start together. ``scale_from``: ``"image"`` (the default)
    renders a shading pass again at its image's own scale, with brackets where it is bright
    (:func:`render_exposures`), ``"bound"`` keeps the bound's one render (the old behaviour).
    Each pass's ``files`` are its own (``<pass>.*``, its ``preview.png``, the beauty pass's
    textures) and the run's (``passes.*``, the log as ``<pass>.log``): the client's copy renders
    again with ``povray <pass>.ini``."""
    from phong_approx.core import export_pov, textures

    t_enter = time.perf_counter()

    from ..compare import metrics
    from ..workers import povray

    passes = list([passes] if isinstance(passes, str) else passes)
    what = f"{display_name(scene)} ({', '.join(passes)})"
    require("povray", f"POV-Ray jobs {what}")
    meta = scene_meta(data)
    check_budget(meta, scene, limits)
    w, h = task_frame_size(meta, width, height, scene, limits)
    bounds.check(bounds.povray_bytes(int(meta.get("triangles") or 0), w * h, len(passes)), f"POV-Ray jobs {what}")
    with scratch("pa-povray-") as tmp:
        job = Path(tmp) / "job"
        n_inst = int(meta.get("instances") or 0)
        if n_inst >= 10_000:  # a big file: say what the worker is doing
            publish_progress(scene, f"{what}: exporting {n_inst:,} instances")
        if scale_from not in SCALE_FROM:
            raise TaskFailed(f"POV-Ray jobs {what}: scale_from {scale_from!r}, expected one of {', '.join(SCALE_FROM)}")
        try:
            scene_data = load_data(data)
            res = export_pov.write_passes(scene_data, job, passes, w, h, antialias=antialias)
        except Exception as e:
            raise TaskFailed(f"export of {what} failed: {type(e).__name__}: {e}") from None
        # not rejoined afterwards: rejoin() waits for a free thread, i.e. for whatever long task
        # took this one's (a comparison), and would hold back this result and those waiting for
        # it; what remains (reading the images, writing two per pass) is small next to a render
        exported = time.time()
        seceded, t_left = False, 0.0
        if start_after:  # said before waiting for the slot: a wave-mate never waits on this one's turn
            seceded, t_left = leave_thread_pool(), time.perf_counter()
            wait_for_wave(start_after, timeout_s)
        elif bounds.settings() is not None:  # its slot is waited for outside the thread pool
            seceded, t_left = leave_thread_pool(), time.perf_counter()
        with run_slot(meta, w, h, len(passes), what):
            start = time.time()
            pov = povray.start(str(res["ini"]), timeout_s * len(passes), pass_name=passes[0],
                               **worker_limits.povray_limits())
            if not seceded:
                seceded, t_left = leave_thread_pool(), time.perf_counter()
            r = pov.result()
            span = [start, time.time()]
            t_back = time.perf_counter()
        cpu = max(r.get("cpu_s") or 0.0, _logged_cpu(r.get("log")))
        if not r.get("ok"):
            msg = (r.get("message") or "no message").replace(str(job), "<job>")
            raise TaskFailed(f"POV-Ray failed on {what}: {msg}")
        log = Path(r["log"]).read_bytes() if r.get("log") and Path(r["log"]).is_file() else b""
        run_files = {f.name: f.read_bytes() for f in job.glob(f"{export_pov.PASSES_STEM}.*") if f.suffix in (".pov", ".ini")}
        images = {p: _read(job, res["images"][p], p, scene) for p in passes}
        extra = {"seconds": 0.0, "cpu_s": 0.0, "frames": 0, "span": None}
        if scale_from == "image":
            plan = {p: povray.exposure_plan(images[p], res["passes"][p]["scale"]) for p in passes if p != ID_PASS}
            if any(plan.values()):
                frames = sum(len(v) for v in plan.values())
                # the thread left its pool at the first run: this one is waited for outside it too
                with run_slot(meta, w, h, frames, what):
                    extra = render_exposures(scene_data, job, plan, w, h, antialias, timeout_s, what)
                t_back = time.perf_counter()
                log += extra.pop("log")
                run_files.update(extra.pop("run_files"))
                for p, shots in extra.pop("images").items():
                    scales = [res["passes"][p]["scale"], *(sc for sc, _ in shots)]
                    images[p] = povray.merge_all([(images[p], scales[0]), *((im, sc) for sc, im in shots)])
                    _note_exposures(job / f"{p}.json", scales, [f"{p}-e{i}.png" for i in range(1, len(scales))])
        out = {}
        for p in passes:
            img = images[p]
            metrics.write_exr(job / f"{p}.exr", img)
            metrics.write_preview(job / f"{p}.preview.png", img)
            files = {f.name: f.read_bytes() for f in sorted([*job.glob(f"{p}.*"), *job.glob(f"{p}-e*.*")]) if f.is_file()}
            files["preview.png"] = files.pop(f"{p}.preview.png")
            files.update({**run_files, f"{p}.log": log})
            if p == "beauty":  # the converted textures its SDL names
                files.update({f.name: f.read_bytes() for f in job.iterdir() if textures.is_texture_name(f.name)})
            pr = res["passes"][p]
            scales = _exposure_scales(job / f"{p}.json", pr.get("scale", 1.0))
            out[p] = {"files": files, "scale": pr.get("scale", 1.0), "pov": Path(pr["pov"]).name,
                      "ini": Path(pr["ini"]).name, "size": [w, h], "exposures": scales,
                      "quant_floor": povray.quantisation_floor(img, scales) if p != ID_PASS else 0.0,
                      "seconds": ((r.get("seconds") or 0.0) + extra["seconds"]) / len(passes),
                      "cpu_s": (cpu + extra["cpu_s"]) / len(passes)}
        held = time.perf_counter() - t_enter - ((t_back - t_left) if seceded else 0.0)
        return {"passes": out, "seconds": (r.get("seconds") or 0.0) + extra["seconds"], "cpu_s": cpu + extra["cpu_s"],
                "span": span, "exported": exported, "thread_s": held, "exposure_frames": extra["frames"],
                "exposure_s": extra["seconds"], "exposure_span": extra["span"], "confined": r.get("confined", False), "size": [w, h],
                "worker": worker_name()}


SCALE_FROM = ("image", "bound")  # where a shading pass's scale comes from (povray_task's scale_from)


def _read(job: Path, image: str, p: str, scene: str):
    """The image ``image`` of the job renamed to ``<p>.png`` (beside its sidecar) and read."""
    from ..workers import povray

    png = job / f"{p}.png"
    if image != png.name:
        os.replace(job / image, png)
    try:
        return povray.load_image(png)
    except OSError as e:  # an unreadable image or sidecar (render_povray.SidecarError)
        raise TaskFailed(f"POV-Ray's image of {display_name(scene)} ({p}) cannot be read: "
                         f"{str(e).replace(str(job), '<job>')}") from None


def render_exposures(scene_data: dict, job: Path, plan: dict, w: int, h: int, antialias: bool, timeout_s: float,
                     what: str) -> dict:
    """The further exposures of ``plan`` (``{pass: [scale, …]}``, ``workers.povray.exposure_plan``)
    in ONE POV-Ray run, each job ``<pass>-e<i>.*`` (``povray <pass>-e<i>.ini`` renders it again):
    ``{"images": {pass: [(scale, image), …]}, "seconds", "cpu_s", "frames", "span", "log", "run_files"}``.
    Their cost is one more POV-Ray start (~0.5 s of waiting) and a frame each."""
    from phong_approx.core import export_pov

    from ..workers import povray

    jobs = [{"stem": f"{p}-e{i}", "pass": p, "scale": sc} for p, scs in plan.items() for i, sc in enumerate(scs, 1)]
    try:
        res = export_pov.write_frames(scene_data, job, jobs, w, h, antialias=antialias)
    except Exception as e:
        raise TaskFailed(f"export of {what}'s further exposures failed: {type(e).__name__}: {e}") from None
    t0 = time.time()
    r = povray.start(str(res["ini"]), timeout_s * len(jobs), pass_name=jobs[0]["stem"],
                     **worker_limits.povray_limits()).result()
    span = [t0, time.time()]
    if not r.get("ok"):
        msg = (r.get("message") or "no message").replace(str(job), "<job>")
        raise TaskFailed(f"POV-Ray failed on {what}'s further exposures (the image's own scale; "
                         f"--povray-scale bound renders once): {msg}")
    images: dict = {}
    for j in jobs:
        images.setdefault(j["pass"], []).append((res["passes"][j["stem"]]["scale"],
                                                 _read(job, res["images"][j["stem"]], j["stem"], what)))
    log = Path(r["log"]).read_bytes() if r.get("log") and Path(r["log"]).is_file() else b""
    run_files = {f.name: f.read_bytes() for f in job.glob(f"{export_pov.EXPOSURES_STEM}.*") if f.suffix in (".pov", ".ini")}
    return {"images": images, "seconds": r.get("seconds") or 0.0,
            "cpu_s": max(r.get("cpu_s") or 0.0, _logged_cpu(r.get("log"))), "frames": len(jobs),
            "span": span, "log": b"\n" + log, "run_files": run_files}


def _note_exposures(sidecar: Path, scales: list, images: list) -> None:
    """Record in a pass's sidecar the scales of the exposures its EXR was merged from (the compare
    stage's quantisation floor reads them) and their images."""
    import json

    meta = json.loads(sidecar.read_text())
    meta.update(exposures=[float(s) for s in scales], exposure_images=images)
    sidecar.write_text(json.dumps(meta, indent=1))


def _exposure_scales(sidecar: Path, scale: float) -> list:
    import json

    try:
        return [float(s) for s in json.loads(sidecar.read_text()).get("exposures") or [scale]]
    except (OSError, ValueError, TypeError):
        return [float(scale)]


def wave_event(place: dict, index: int | None = None) -> str:
    """The name of the Dask ``Event`` that says a wave's task ``index`` (default: ``place``'s own)
    has exported its job (or ended): ``place`` is ``{"wave", "index", "size"}``."""
    return f"{place['wave']}-{place['index'] if index is None else index}"


def wait_for_wave(place: dict, timeout_s: float) -> None:
    """Say this task has exported (its wave's Event), then wait for every other task of its wave to
    say so (the client says it for one that failed or never ran: ``client.executor``); past
    ``timeout_s`` in all, go on. Outside a Dask worker there is nothing to wait for."""
    try:
        from distributed import Event, get_client

        get_client()
    except (ImportError, ValueError):
        return
    Event(wave_event(place)).set()
    end = time.monotonic() + float(timeout_s)
    for i in range(int(place["size"])):
        if i != place["index"] and not Event(wave_event(place, i)).wait(timeout=max(0.0, end - time.monotonic())):
            return


def pass_files(result: dict, pass_name: str) -> dict:
    """The files of ``pass_name`` in a POV-Ray stage result (a task's, or one pass loaded from the
    cache), or in ``{"files"}``, one pass's files alone."""
    return result["passes"][pass_name]["files"] if "passes" in result else result["files"]


def _logged_cpu(log) -> float:
    """The CPU-seconds POV-Ray's log reports for its parse, bounding and trace phases, every
    thread: a confined POV-Ray runs in its own PID namespace, whose processes' CPU time never
    reaches this process' children's (``getrusage``), so its own count is the one there is."""
    import re

    try:
        text = Path(log).read_text(errors="replace") if log else ""
    except OSError:
        return 0.0
    return sum(float(v) for v in re.findall(r"with\s+([0-9.]+)\s+CPU-seconds total", text))
