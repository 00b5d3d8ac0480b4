"""Stage 4, Blender: a .blend (bytes) → Cycles renders of some methods (bytes per method).

:func:`render_task` renders the scene once per method with the Phong Approx node groups under the
render contract (:mod:`phong_pipeline.render_blender`), in the worker's bpy host — or, with
``blender=PATH``, in that Blender binary (a process per task; should it die, the rest of the task's
jobs go on in a new one). Per method: ``beauty.exr``, ``specular.exr``, ``x.exr`` and ``objid.exr``
(which object each pixel shows: :mod:`phong_approx.blender.object_id`). The camera and light of a file
without them come from :mod:`phong_approx.blender.auto_frame` with the same ``auto_camera`` and ``aspect``
as its extraction, so both renderers see the same automatic camera.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from phong_approx.core.untrusted import display_name

from . import TaskFailed, bpy_host, require, worker_name
from .extract import frame_size, scene_meta

BLENDER_FILES = ("beauty.exr", "specular.exr", "x.exr", "objid.exr")


def render_task(blend: dict, data: dict, scene: str, methods: list[str], width: int, height: int | None,
                antialias: bool, blender: str | None = None, auto_camera: bool = True,
                aspect: float | None = None) -> dict:
    """``{"methods": {id: {"ok", "files", "seconds", "warnings", "message"}}, "size"}``.

    A method whose render fails is ``ok: False`` with Blender's message; the task fails only when
    no method could be rendered.
    """
    from .. import render_blender

    what = f"rendering {display_name(scene)} in Blender"
    require("bpy", what)
    if blender and not (Path(blender).is_file() and os.access(blender, os.X_OK)):
        raise TaskFailed(f"worker {worker_name()} cannot run {what}: --blender {blender!r} is not an "
                         "executable file there")
    w, h = frame_size(scene_meta(data), width, height)
    with tempfile.TemporaryDirectory(prefix="pa-blender-") as tmp:
        tmp = Path(tmp)
        path = tmp / "scene.blend"
        path.write_bytes(blend["files"]["scene.blend"])
        jobs = [{"blend": str(path), "method": m, "width": w, "height": h, "out_dir": str(tmp / m),
                 "antialias": bool(antialias), "auto_camera": bool(auto_camera), "aspect": aspect} for m in methods]
        if blender:
            results = render_blender.render_batch(jobs, blender=blender)
        else:
            results = bpy_host.call("render", {"jobs": jobs}, f"rendering {display_name(scene)} "
                                    f"({', '.join(methods)})")["results"]
        out = {}
        for m, job, r in zip(methods, jobs, results, strict=True):
            msg = str(r.get("message") or "").replace(str(path), scene)
            entry = {"ok": bool(r.get("ok")), "seconds": r.get("seconds"), "warnings": r.get("warnings") or [],
                     "message": msg if not r.get("ok") else ""}
            if entry["ok"]:
                try:
                    entry["files"] = {f: (Path(job["out_dir"]) / f).read_bytes() for f in BLENDER_FILES}
                except OSError as e:
                    entry.update(ok=False, message=f"Blender wrote no {e.filename} for {display_name(scene)} ({m})")
            if not entry["ok"]:
                entry["message"] = f"Blender failed on {display_name(scene)} with {m}: {entry['message'] or 'no message'}"
            out[m] = entry
    if not any(e["ok"] for e in out.values()):
        raise TaskFailed("; ".join(dict.fromkeys(e["message"] for e in out.values())))
    return {"methods": out, "size": [w, h], "worker": worker_name()}
