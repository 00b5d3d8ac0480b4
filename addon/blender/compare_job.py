"""The Blender half of Compare with POV-Ray, run in a child process on a saved copy of the user's file.

``blender -b --factory-startup --python compare_job.py -- job.json`` (Blender), or
``python compare_job.py job.json`` where Blender is the ``bpy`` module. It does what the comparison
pipeline does to a ``--blend`` file, with the same code: gathers the copy (:func:`scene_data.extract`:
no UI, no embedded scripts, a camera/light added where it has none), writes the POV-Ray jobs
(:func:`phong_approx.core.export_pov.write_pov`), and unless ``export_only`` opens it afresh,
converts the materials and renders with the pipeline's Cycles contract
(:func:`render_contract.open_and_prepare`, :func:`render_contract.apply_render_settings`) into ``blender.exr``
(single-layer float RGB: the pixels of the multilayer EXR's Combined pass). The user's open file is
never touched: everything happens to the copy, in another process. ``job.json``: ``blend``,
``scene``, ``method``, ``width``/``height`` (the scene's resolution × percentage), ``out_dir``,
``export_only``; the answer is ``out_dir/child.json`` (``ok``, ``message``,
``warnings``, ``width``, ``height``, ``blender_s``).
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
import traceback
from pathlib import Path


def bootstrap():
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
    from phong_approx.core import export_pov, scene_desc, textures

    out = Path(job["out_dir"])
    w, h = int(job["width"]), int(job["height"])
    aspect = w / h  # as `phong-approx run --resolution WxH` frames a file without camera or light
    # the pipeline's extraction: open (no UI, no scripts), frame, gather through the render depsgraph
    data = scene_data.extract(job["blend"], auto_camera=True, aspect=aspect, source=job.get("source"))
    if job.get("scene") and data.get("scene") != job["scene"]:
        raise scene_desc.SceneDataError(f"scene {job['scene']!r} is not the file's active scene")
    res = {"ok": True, "message": "ok", "warnings": list(data.get("warnings", [])), "width": w, "height": h}
    passes = export_pov.PASSES if job.get("export_only") else ("beauty",)
    for p in passes:
        export_pov.write_pov(data, out / "povray", p, w, h)
    if job.get("export_only"):
        return res
    # the pipeline's Blender stage: the file opened afresh, framed alike, converted, the contract
    t0 = time.perf_counter()
    # the converted Base Color images the POV-Ray job reads, for the comparison material too
    tex = textures.texture_job(data, data.get(scene_desc.TEXTURE_BYTES) or {}, out / "povray")
    scene, warnings, _mats = render_contract.open_and_prepare(job["blend"], job["method"], True, aspect,
                                                              textures=tex)
    exr = out / "blender.exr"
    render_contract.apply_render_settings(scene, w, h, output=exr)
    render_contract.rgb_exr_output(scene, exr)
    with scene_data.blender_quiet() as q:
        bpy.ops.render.render(write_still=True)
    if not exr.is_file():
        raise RuntimeError("Blender wrote no image:\n" + "\n".join(q.text.splitlines()[-8:]))
    res["blender_s"] = time.perf_counter() - t0
    res["warnings"] = list(dict.fromkeys(res["warnings"] + warnings))
    return res


def main(argv, job_run=None) -> int:
    """Run ``job_run`` (default :func:`run`) on the job file ``argv[0]`` and write its answer to
    ``out_dir/child.json``; an exception is the answer's message (its traceback in the child's log)."""
    job = json.loads(Path(argv[0]).read_text())
    out = Path(job["out_dir"])
    try:
        bootstrap()
        res = (job_run or run)(job)
    except Exception as e:  # the parent reports it; the traceback goes to the child's log
        traceback.print_exc()
        res = {"ok": False, "message": f"{type(e).__name__}: {e}", "warnings": []}
    tmp = out / ".child.json.tmp"
    tmp.write_text(json.dumps(res))
    tmp.replace(out / "child.json")
    return 0


def serve(job_run=None) -> None:
    """The child's entry point (``if __name__ == "__main__"``): the job file after ``--`` (Blender) or first."""
    import os

    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    code = main(args, job_run)
    sys.stdout.flush()
    os._exit(code)  # a Blender binary would otherwise go on parsing its command line


if __name__ == "__main__":
    serve()
