"""Stage 4, Blender: a .blend (bytes) → ONE Cycles render for several methods (bytes per method).

:func:`render_task` renders the scene once with a comparison material that holds every asked
method's node group, fed from one per-light geometry (:mod:`phong_pipeline.workers.blender`,
several-method jobs), under the render contract, in the worker's bpy host — or, with
``blender=PATH``, in that Blender binary. Per method: ``beauty.exr`` and ``specular.exr`` (the same
pixels as a single-method render of that method, bit for bit). Shared by all methods of the scene:
``x.exr``, ``t.exr``, ``K.exr``, ``n.exr`` (per-light AOVs for the predicted error, see
:mod:`phong_pipeline.workers.aov_files`) and ``objid.exr`` (which object each pixel shows:
:mod:`phong_approx.blender.object_id`). The camera and light of a file without them come from
:mod:`phong_approx.blender.auto_frame` with the same ``auto_camera`` and ``aspect`` as its extraction.
"""

from __future__ import annotations

import os
from pathlib import Path

from phong_approx.core import textures
from phong_approx.core.untrusted import display_name

from ..workers import aov_files
from . import TaskFailed, bpy_host, require, scratch, worker_name
from .extract import check_budget, scene_meta, task_frame_size, write_side_files

METHOD_FILES = aov_files.METHOD_FILES
SHARED_FILES = (*aov_files.SHARED_FILES, aov_files.OBJID)


def render_task(blend: dict, data: dict, scene: str, methods: list[str], width: int, height: int | None,
                antialias: bool, blender: str | None = None, auto_camera: bool = True,
                aspect: float | None = None, limits: dict | None = None, timeout_s: float | None = None,
                scene_name: str | None = None, area_grid: int = 2) -> dict:
    """``{"methods": {id: {"ok", "files"}}, "shared": {"files"}, "seconds", "warnings", "size"}``.

    A scene over the triangle budget (``limits``) fails before Blender opens it; the render in the
    bpy host is stopped after ``timeout_s`` (the run's --timeout, as POV-Ray's)."""
    from ..workers import blender as render_blender

    what = f"rendering {display_name(scene)} in Blender ({', '.join(methods)})"
    require("bpy", what)
    if blender and not (Path(blender).is_file() and os.access(blender, os.X_OK)):
        raise TaskFailed(f"worker {worker_name()} cannot run {what}: --blender {blender!r} is not an "
                         "executable file there")
    meta = scene_meta(data)
    check_budget(meta, scene, limits)
    w, h = task_frame_size(meta, width, height, scene)
    with scratch("pa-blender-") as tmp:
        tmp = Path(tmp)
        path = tmp / "scene.blend"
        path.write_bytes(blend["files"]["scene.blend"])
        write_side_files(blend.get("side"), tmp)  # its libraries (and images) beside it, as the extraction's
        out = tmp / ".out"  # hidden: no side file is written there
        job = {"blend": str(path), "methods": list(methods), "width": w, "height": h, "out_dir": str(out),
               "antialias": bool(antialias), "auto_camera": bool(auto_camera), "aspect": aspect,
               "scene_name": scene_name, "area_grid": int(area_grid),
               "textures": textures.texture_job(meta, data["files"], tmp / ".tex")}
        if blender:
            r = render_blender.render_batch([job], blender=blender, timeout=timeout_s)[0]
        else:
            try:
                r = bpy_host.call("render", {"jobs": [job]}, what, timeout=timeout_s)["results"][0]
            except bpy_host.HostTimeout:
                raise TaskFailed(f"{display_name(scene)}: Blender's render: more than {timeout_s:g} s, over the "
                                 "time limit (--timeout; raise it to render this scene)") from None
        if not r.get("ok"):
            msg = str(r.get("message") or "no message").replace(str(path), scene)
            raise TaskFailed(f"Blender failed on {display_name(scene)} ({', '.join(methods)}): {msg}")
        try:
            per = {m: {"ok": True, "files": {f: (out / m / f).read_bytes() for f in METHOD_FILES}} for m in methods}
            shared = {"files": {f: (out / f).read_bytes() for f in SHARED_FILES}}
        except OSError as e:
            raise TaskFailed(f"Blender wrote no {Path(e.filename or '?').name} for {display_name(scene)}") from None
    return {"methods": per, "shared": shared, "seconds": r.get("seconds"), "cpu_s": r.get("cpu_s"),
            "warnings": r.get("warnings") or [],
            "lights": r.get("lights") or [], "size": [w, h], "worker": worker_name()}
