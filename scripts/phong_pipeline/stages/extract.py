"""Stage 2, extract: a .blend (bytes) → its scene data (scene.json + arrays.npz, as bytes).

Runs :func:`phong_approx.blender.scene_data.extract` in the worker's bpy host: the file is opened without
its UI and without running embedded scripts. Also the small, bpy-free facts the later stages need
from scene data: the frame size of a run and the scene's phong exponents.
"""

from __future__ import annotations

import time
from pathlib import Path

from phong_approx.core import scene_desc
from phong_approx.core.untrusted import display_name

from . import TaskFailed, TaskSkipped, bpy_host, publish_progress, require, scratch, worker_name


def write_files(files: dict, folder) -> Path:
    """Put a task input's ``{name: bytes}`` into ``folder`` (a task's own temporary folder)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        if "/" in name or name.startswith("."):
            raise ValueError(f"bad file name in a task input: {name!r}")
        (folder / name).write_bytes(data)
    return folder


def write_side_files(files: dict | None, folder) -> list[str]:
    """Write a task input's side files (images and libraries, ``client.side_files``: relative path →
    bytes) under ``folder``, the .blend copy's, at their relative paths, so that ``//tex/wood.png``
    and ``//lib.blend`` find their files there; a path that is absolute, climbs out or has a hidden
    part is not written, nor one naming a file already there (the copy itself: a library named
    ``scene.blend`` stays missing, and says so). Returns those written."""
    from phong_approx.core import external

    folder = Path(folder)
    done = []
    for rel, data in (files or {}).items():
        clean = external.clean_relative(str(rel))
        if clean is None or any(part.startswith(".") for part in clean.split("/")) \
                or external.outside(folder, folder / clean) or (folder / clean).exists():
            continue
        (folder / clean).parent.mkdir(parents=True, exist_ok=True)
        (folder / clean).write_bytes(data)
        done.append(clean)
    return done


def extract_task(blend: dict, source: str, auto_camera: bool = True, aspect: float | None = None,
                 limits: dict | None = None, scene_name: str | None = None, area_grid: int = 2) -> dict:
    """``{"files": {scene.json, arrays.npz}, "warnings", "seconds"}`` of ``blend["files"]["scene.blend"]``.

    ``source`` is how messages name the file (the user's path, or the built-in scene's name). A file
    without a camera or light is framed automatically (:mod:`phong_approx.blender.auto_frame`) unless
    ``auto_camera`` is False; ``aspect`` (W/H of the run, or None for the file's own) fits that camera.
    ``limits`` (the run's task-scope limits, :mod:`phong_pipeline.limits`): Blender's reading is
    stopped after ``read_timeout``.
    ``scene_name`` (``--scene``) and ``area_grid`` (``--area-grid``): ``scene_data.extract``'s.
    """
    from .. import limits as limits_mod

    require("bpy", f"reading {display_name(source)}")
    t0 = time.perf_counter()
    with bpy_host.scratch("pa-extract-") as tmp:
        tmp = Path(tmp)
        path = tmp / "scene.blend"
        path.write_bytes(blend["files"]["scene.blend"])
        write_side_files(blend.get("side"), tmp)  # the images and libraries the user's file names beside it
        out = tmp / ".data"  # hidden: no side file is written there
        read_timeout = limits_mod.value(limits, "read_timeout")
        try:
            got = bpy_host.call("extract", {"blend": str(path), "out_dir": str(out), "source": source,
                                            "auto_camera": bool(auto_camera), "aspect": aspect,
                                            "scene_name": scene_name, "area_grid": int(area_grid)},
                                f"reading {display_name(source)}", timeout=read_timeout,
                                on_progress=lambda m: publish_progress(
                                    source, f"{display_name(source)}: {m['done']:,} {m['what']}"))
        except TaskSkipped as e:  # the file renders nothing: skipped, named by the user's path
            raise TaskSkipped(str(e).replace(str(path), source)) from None
        except bpy_host.HostTimeout:
            raise TaskFailed(limits_mod.message("read_timeout", read_timeout, read_timeout,
                                                display_name(source))) from None
        except Exception as e:
            raise TaskFailed(f"reading {display_name(source)} failed: {str(e).replace(str(path), source)}") from None
        meta = scene_desc.load_meta(out)
        files = {name: (out / name).read_bytes() for name in scene_desc.data_files(meta)}
    return {"files": files, "warnings": got.get("warnings", []), "seconds": time.perf_counter() - t0,
            "worker": worker_name()}


def load_data(data: dict) -> dict:
    """Scene data (with numpy arrays) from an extract result's files."""
    from phong_approx.core import scene_desc

    with scratch("pa-data-") as tmp:
        return scene_desc.load(write_files(data["files"], tmp))


def scene_meta(data: dict) -> dict:
    """The parts of scene data that are small (no meshes): render settings, camera, lights, warnings
    (the document's version checked: :func:`phong_approx.core.scene_desc.load_meta`)."""
    from phong_approx.core import scene_desc

    return scene_desc.load_meta(data["files"][scene_desc.META_FILE])


def check_budget(meta: dict, scene: str, limits: dict | None) -> None:
    """Fail a render task of a scene over the run's triangle budget (before any work)."""
    from .. import limits as limits_mod

    why = limits_mod.over("max_triangles", int(meta.get("triangles") or 0), limits, display_name(scene))
    if why:
        raise TaskFailed(why)


def exponents(meta: dict) -> list[float]:
    """Every phong_size of the scene's materials, sorted, once each."""
    return sorted({float(m["phong_size"]) for m in meta.get("materials", [])})


def compare_facts(data: dict) -> dict:
    """What the compare tasks need of the scene data (a task of its own: small, sent to each; reads
    scene.json alone): the exponents, the coincident objects, and for the breakdown by object
    (``core.breakdown``) the names of the object and material ids with what is known of each object
    (``objects``: the extraction's ``object_facts``) and of the scene (``scene_facts``)."""
    from phong_approx.core import breakdown, object_facts

    meta = scene_meta(data)
    return {"exponents": exponents(meta), "same_geometry": meta.get("same_geometry") or {},
            "objects": breakdown.object_table(meta), "scene_facts": object_facts.scene_facts(meta)}


FRAME_FIX = "give --resolution WxH to set both sides, or --max-pixels to raise the limit in all"


def frame_size(meta: dict, width: int, height: int | None, max_pixels: int) -> tuple[int, int]:
    """The run's render size: ``width`` × ``height``, or the scene's frame shape when height is None;
    ``scene_desc.FrameTooLarge`` beyond the frame limits (``max_pixels``: the run's ``--max-pixels``)."""
    from phong_approx.core import scene_desc

    if height:
        return scene_desc.check_frame(int(width), int(height), "--resolution", FRAME_FIX, int(max_pixels))
    return scene_desc.frame_size(meta, width, FRAME_FIX, int(max_pixels))


def task_frame_size(meta: dict, width: int, height: int | None, scene: str, limits: dict | None) -> tuple[int, int]:
    """:func:`frame_size` in a task, with the ``max_pixels`` of the task's ``limits`` (the run's): a frame
    beyond the limits is the scene's failure (TaskFailed)."""
    from phong_approx.core import scene_desc

    from .. import limits as limits_mod

    try:
        return frame_size(meta, width, height, limits_mod.value(limits, "max_pixels"))
    except scene_desc.FrameTooLarge as e:
        raise TaskFailed(f"{display_name(scene)}: {e}") from None
