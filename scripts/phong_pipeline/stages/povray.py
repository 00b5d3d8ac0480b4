"""Stage 3, POV-Ray: scene data (bytes) → the exported job and its rendered exact reference (bytes).

Export (:mod:`phong_approx.core.export_pov`) and render (:mod:`phong_pipeline.workers.povray`, confined
to the job folder by bubblewrap — refused without it unless the run allows it —, with the run's
memory and CPU-time limits: :mod:`.limits`) share one temporary job folder on the worker; the
result carries every file of the job, so that the client's copy is runnable again with
``povray <pass>.ini``, plus ``<pass>.exr`` (float32, the scale multiplied back) and a preview.
"""

from __future__ import annotations

import time
from pathlib import Path

from phong_approx.core.untrusted import display_name

from . import TaskFailed, children_cpu, limits, require, scratch, worker_name
from .extract import load_data, scene_meta, task_frame_size


def povray_task(data: dict, scene: str, pass_name: str, width: int, height: int | None, antialias: bool,
                timeout_s: float) -> dict:
    """``{"files", "seconds", "cpu_s", "scale", "pov", "ini", "confined", "size"}`` of one pass of one scene
    (``seconds``: POV-Ray's wall time; ``cpu_s``: its CPU time, every thread)."""
    from phong_approx.core import export_pov

    from ..compare import metrics
    from ..workers import povray

    require("povray", f"POV-Ray jobs ({display_name(scene)}, {pass_name})")
    w, h = task_frame_size(scene_meta(data), width, height, scene)
    with scratch("pa-povray-") as tmp:
        job = Path(tmp) / "job"
        try:
            res = export_pov.write_pov(load_data(data), job, pass_name, w, h, antialias=antialias)
        except Exception as e:
            raise TaskFailed(f"export of {display_name(scene)} ({pass_name}) failed: {type(e).__name__}: {e}") from None
        cpu0 = children_cpu()
        r = povray.render(str(res["ini"]), timeout_s, pass_name=pass_name, **limits.povray_limits())
        cpu = max(children_cpu() - cpu0, _logged_cpu(r.get("log")))
        if not r.get("ok"):
            msg = (r.get("message") or "no message").replace(str(job), "<job>")
            raise TaskFailed(f"POV-Ray failed on {display_name(scene)} ({pass_name}): {msg}")
        t0 = time.perf_counter()
        try:
            img = povray.load_image(r["image"])
        except OSError as e:  # an unreadable image or sidecar (render_povray.SidecarError)
            raise TaskFailed(f"POV-Ray's image of {display_name(scene)} ({pass_name}) cannot be read: "
                             f"{str(e).replace(str(job), '<job>')}") from None
        metrics.write_exr(job / f"{pass_name}.exr", img)
        metrics.write_preview(job / "preview.png", img)
        files = {p.name: p.read_bytes() for p in sorted(job.iterdir()) if p.is_file()}
        return {"files": files, "seconds": r.get("seconds"), "cpu_s": cpu, "convert_s": time.perf_counter() - t0,
                "scale": res.get("scale", 1.0), "pov": Path(res["pov"]).name, "ini": Path(res["ini"]).name,
                "confined": r.get("confined", False), "size": [w, h], "worker": worker_name()}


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
