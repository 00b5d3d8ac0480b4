"""The Blender half of Compare with POV-Ray, run in a child process on a saved copy of the user's file.

``blender -b --factory-startup --python compare_job.py -- job.json`` (Blender), or
``python compare_job.py job.json`` where Blender is the ``bpy`` module. It does what the comparison
pipeline does to a ``--blend`` file, with the same code: opens the copy (no UI, no embedded scripts),
gathers the scene (:func:`scene_data.extract_current`), writes the POV-Ray jobs
(:func:`phong_approx.core.export_pov.write_pov`), and unless ``export_only`` converts the materials
and renders with the pipeline's Cycles contract (:mod:`render_contract`) into ``blender.exr``
(single-layer float RGB: the pixels of the multilayer EXR's Combined pass). The user's open file is
never touched: everything happens to the copy, in another process. ``job.json``: ``blend``,
``scene``, ``method``, ``width``/``height`` (None: the scene's resolution × percentage),
``out_dir``, ``export_only``; the answer is ``out_dir/child.json`` (``ok``, ``message``,
``warnings``, ``width``, ``height``, ``blender_s``).
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
import traceback
from pathlib import Path


def _bootstrap():
    """Import this extension's package as ``phong_approx`` from where this file lies."""
    pkg = Path(__file__).resolve().parents[1]
    if "phong_approx" not in sys.modules:
        spec = importlib.util.spec_from_file_location("phong_approx", pkg / "__init__.py",
                                                      submodule_search_locations=[str(pkg)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules["phong_approx"] = mod
        spec.loader.exec_module(mod)


def run(job: dict) -> dict:
    import bpy
    from phong_approx.blender import render_contract, scene_data
    from phong_approx.core import export_pov, scene_desc

    out = Path(job["out_dir"])
    scene_data.open_blend(job["blend"])
    scene = bpy.context.scene
    if job.get("scene") and scene.name != job["scene"]:
        want = bpy.data.scenes.get(job["scene"])
        if want is None or bpy.context.window is None:
            raise scene_desc.SceneDataError(f"scene {job['scene']!r}: not the file's active scene here")
        bpy.context.window.scene = want
        scene = want
    data = scene_data.extract_current(job.get("source") or job["blend"])
    w, h = scene_desc.frame_size(data) if not job.get("width") else (int(job["width"]), int(job["height"]))
    res = {"ok": True, "message": "ok", "warnings": list(data.get("warnings", [])), "width": w, "height": h}
    passes = export_pov.PASSES if job.get("export_only") else ("beauty",)
    for p in passes:
        export_pov.write_pov(data, out / "povray", p, w, h)
    if job.get("export_only"):
        return res
    t0 = time.perf_counter()
    warnings: list = []
    render_contract.prepare_scene(job["method"], warnings)
    exr = out / "blender.exr"
    render_contract.apply_render_settings(scene, w, h, output=exr)
    ims = scene.render.image_settings
    if hasattr(ims, "media_type"):  # Blender 5.0: the media type before the format
        ims.media_type = "IMAGE"
    ims.file_format = "OPEN_EXR"
    ims.color_mode = "RGB"
    ims.color_depth = "32"
    with scene_data.blender_quiet() as q:
        bpy.ops.render.render(write_still=True)
    if not exr.is_file():
        raise RuntimeError("Blender wrote no image:\n" + "\n".join(q.text.splitlines()[-8:]))
    res["blender_s"] = time.perf_counter() - t0
    res["warnings"] = list(dict.fromkeys(res["warnings"] + warnings))
    return res


def main(argv) -> int:
    job = json.loads(Path(argv[0]).read_text())
    out = Path(job["out_dir"])
    try:
        _bootstrap()
        res = run(job)
    except Exception as e:  # the parent reports it; the traceback goes to the child's log
        traceback.print_exc()
        res = {"ok": False, "message": f"{type(e).__name__}: {e}", "warnings": []}
    tmp = out / ".child.json.tmp"
    tmp.write_text(json.dumps(res))
    tmp.replace(out / "child.json")
    return 0


if __name__ == "__main__":
    import os

    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    code = main(args)
    sys.stdout.flush()
    os._exit(code)  # a Blender binary would otherwise go on parsing its command line
