"""Stage 4, Blender: a .blend (bytes) → ONE Cycles render for several methods (bytes per method).

:func:`render_task` renders the scene once with a comparison material that holds every asked
method's node group, fed from one per-light geometry (:mod:`phong_pipeline.workers.blender`,
several-method jobs), under the render contract, in the worker's bpy host — or, with
``blender=PATH``, in that Blender binary. Per method: ``beauty.exr`` and ``specular.exr`` (the same
pixels as a single-method render of that method, bit for bit). Shared by all methods of the scene:
``x.exr``, ``t.exr``, ``K.exr``, ``n.exr`` (per-light AOVs for the predicted error, see
:mod:`phong_pipeline.workers.aov_files`), ``objid.exr`` (which object each pixel shows:
:mod:`phong_approx.blender.object_id`) and ``matid.exr`` (which material). The camera and light of a file without them come from
:mod:`phong_approx.blender.auto_frame` with the same ``auto_camera`` and ``aspect`` as its extraction.
"""

from __future__ import annotations

import os
from pathlib import Path

from phong_approx.core import textures
from phong_approx.core.untrusted import display_name

from ..limits import option
from ..workers import aov_files
from . import TaskFailed, bounds, bpy_host, leave_thread_pool, require, worker_name
from .extract import check_budget, scene_meta, task_frame_size, write_side_files

METHOD_FILES = aov_files.METHOD_FILES
SHARED_FILES = (*aov_files.SHARED_FILES, aov_files.OBJID)


def render_task(blend: dict, data: dict, scene: str, methods: list[str], width: int, height: int | None,
                antialias: bool, blender: str | None = None, auto_camera: bool = True,
                aspect: float | None = None, limits: dict | None = None, timeout_s: float | None = None,
                scene_name: str | None = None, area_grid: int = 2, light_batches: bool = True) -> dict:
    """``{"methods": {id: {"ok", "files"}}, "shared": {"files"}, "seconds", "warnings", "size"}``.

    A scene over the triangle budget (``limits``) fails before Blender opens it; the render in the
    bpy host is stopped after ``timeout_s`` (the run's --timeout, as POV-Ray's). ``light_batches``:
    render the sub-lights in batches where Cycles' shader stack cannot hold them all
    (``workers.blender.render_batches``; the result's ``light_batches``: how many renders)."""
    from ..workers import blender as render_blender

    what = f"rendering {display_name(scene)} in Blender ({', '.join(methods)})"
    require("bpy", what)
    if blender and not (Path(blender).is_file() and os.access(blender, os.X_OK)):
        raise TaskFailed(f"worker {worker_name()} cannot run {what}: --blender {blender!r} is not an "
                         "executable file there")
    meta = scene_meta(data)
    check_budget(meta, scene, limits)
    w, h = task_frame_size(meta, width, height, scene, limits)
    with bpy_host.scratch("pa-blender-") as tmp:
        tmp = Path(tmp)
        path = tmp / "scene.blend"
        path.write_bytes(blend["files"]["scene.blend"])
        write_side_files(blend.get("side"), tmp)  # its libraries (and images) beside it, as the extraction's
        out = tmp / ".out"  # hidden: no side file is written there
        job = {"blend": str(path), "methods": list(methods), "width": w, "height": h, "out_dir": str(out),
               "antialias": bool(antialias), "auto_camera": bool(auto_camera), "aspect": aspect,
               "scene_name": scene_name, "area_grid": int(area_grid), "light_batches": bool(light_batches),
               "textures": textures.texture_job(meta, data["files"], tmp / ".tex")}
        need = bounds.bpy_bytes(int(meta.get("triangles") or 0), w * h)
        if blender:  # in the bpy host's sandbox, with its limits (or unconfined where the run allows it)
            from . import worker_limits

            wrap = bpy_host.blender_wrap(blender, timeout_s,
                                         bpy_host.confinement(worker_limits.LIMITS["allow_unconfined"]))
            leave_thread_pool()
            with bounds.slot("bpy", need, f"Blender {what}"):
                r = render_blender.render_batch([job], blender=blender, timeout=timeout_s, wrap=wrap,
                                                tmp_root=str(tmp))[0]
        else:
            try:
                r = bpy_host.call("render", {"jobs": [job]}, what, timeout=timeout_s, nbytes=need)["results"][0]
            except bpy_host.HostTimeout:
                raise TaskFailed(f"{display_name(scene)}: Blender's render: more than {timeout_s:g} s, over the "
                                 f"time limit ({option('timeout')}; raise it to render this scene)") from None
        if not r.get("ok"):
            msg = str(r.get("message") or "no message").replace(str(path), scene)
            raise TaskFailed(f"Blender failed on {display_name(scene)} ({', '.join(methods)}): {msg}")
        warnings = list(r.get("warnings") or [])
        if (out / aov_files.GEOMETRY).is_file() and (out / aov_files.OBJID).is_file():
            warnings += lights_in_planes(out, meta)
        try:
            per = {m: {"ok": True, "files": {f: (out / m / f).read_bytes() for f in METHOD_FILES}} for m in methods}
            shared = {"files": {f: (out / f).read_bytes() for f in SHARED_FILES}}
            if (out / aov_files.MATID).is_file():  # the material pass (optional: core.breakdown)
                shared["files"][aov_files.MATID] = (out / aov_files.MATID).read_bytes()
            if (out / aov_files.NL).is_file():
                shared["files"][aov_files.NL] = (out / aov_files.NL).read_bytes()
        except OSError as e:
            raise TaskFailed(f"Blender wrote no {Path(e.filename or '?').name} for {display_name(scene)}") from None
    return {"methods": per, "shared": shared, "seconds": r.get("seconds"), "cpu_s": r.get("cpu_s"),
            "warnings": warnings,
            "lights": r.get("lights") or [], "size": [w, h], "worker": worker_name(),
            "light_batches": len(r.get("light_batches") or []) or 1, "batch_tries": r.get("batch_tries") or 0}


def lights_in_planes(out: Path, meta: dict) -> list:
    """Write ``nl.exr`` (min |N·L| per pixel, :mod:`phong_approx.core.grazing`) from the render's
    normal and position, and return a warning per light lying in the plane of a visible surface."""
    import numpy as np
    from phong_approx.core import grazing

    geo = aov_files.read_channels(out / aov_files.GEOMETRY)
    normal = np.stack([geo[f"N.{c}"] for c in "XYZ"], axis=-1)
    position = np.stack([geo[f"P.{c}"] for c in "XYZ"], axis=-1)
    ids = np.rint(aov_files.read_channels(out / aov_files.OBJID)["ID"]).astype(np.int64)
    lights = meta.get("lights") or []
    aov_files.write_channels(out / aov_files.NL, ["NL"], [grazing.min_abs_nl(normal, position, lights, ids != 0)])
    names = {int(s["object_id"]): s["name"] for s in meta.get("sources") or []}
    return [grazing.warning(p) for p in grazing.in_plane(normal, position, ids, lights, names)]
