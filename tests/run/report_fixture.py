"""A small synthetic run (real images, real metrics) for the report tests: no renderer involved.

Two scenes (one with a hostile name) × methods: synthetic POV-Ray and Blender images go through the
pipeline's own compare task (stages.compare), records and results (results.py) and the cache.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from phong_approx.core import models
from phong_pipeline.client import cache, plan, provenance, results
from phong_pipeline.commands import run
from phong_pipeline.compare import metrics
from phong_pipeline.stages import compare
from phong_pipeline.workers import aov_files

EVIL = '<script>document.title="pwned"</script>&"\''


def _exr_bytes(tmp: Path, img: np.ndarray) -> bytes:
    p = metrics.write_exr(tmp / "img.exr", img.astype(np.float32))
    return Path(p).read_bytes()


def disc(h: int, w: int, n: float):
    """The synthetic disc's (t, inside, base, k): cos γ per pixel, the disc's mask, its diffuse part and
    the light colour."""
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (0.4 * h) ** 2
    t = np.clip(1 - 0.5 * r2, 0, 1)
    k = np.array([1.0, 0.9, 0.8])
    inside = (r2 < 1)[:, :, None]
    base = 0.1 + 0.5 * np.clip(1 - r2, 0, 1)[:, :, None] * np.array([0.8, 0.3, 0.2])
    return t, inside, base, k


def disc_image(h: int, w: int, n: float, method: str | None, pass_name: str) -> np.ndarray:
    """The disc as POV-Ray renders it (``method`` None: t^n) or as a method's group does, one pass."""
    t, inside, base, k = disc(h, w, n)
    s = t ** n if method is None else np.asarray(models.evaluate(method, t, n))
    return inside * (k * s[:, :, None] + (base if pass_name == "beauty" else 0))


def scene_inputs(tmp: Path, n: float, methods, h: int = 32, w: int = 48) -> tuple[dict, dict, dict]:
    """One synthetic disc scene's compare inputs: (POV-Ray files per pass, Blender results per
    method, the shared AOVs), as the compare task gets them."""
    t, inside, _base, k = disc(h, w, n)
    pov_files = {}
    for p in plan.PASSES:
        img = disc_image(h, w, n, None, p)
        metrics.write_preview(tmp / "preview.png", img.astype(np.float32))
        pov_files[p] = {f"{p}.exr": _exr_bytes(tmp, img), "preview.png": (tmp / "preview.png").read_bytes()}
    renders = {}
    for m in methods:
        files = {f"{p}.exr": _exr_bytes(tmp, disc_image(h, w, n, m, p)) for p in plan.PASSES}
        renders[m] = {"methods": {m: {"ok": True, "files": files}}}
    # the scene's per-light AOVs (aov_files' layout): one light, K = k inside the disc
    lit = inside[:, :, 0].astype(np.float64)
    planes = {"x.exr": (["x.0"], [models.x_of(t, n) * lit]), "t.exr": (["t.0"], [t * lit]),
              "K.exr": ([f"K.0.{c}" for c in "RGB"], [k[i] * lit for i in range(3)]),
              "n.exr": (["n"], [n * lit])}
    shared = {}
    for fname, (chans, data) in planes.items():
        aov_files.write_channels(tmp / fname, chans, data)
        shared[fname] = (tmp / fname).read_bytes()
    return pov_files, renders, {"shared": {"files": shared}}


# the fixture's id passes (renders/<slug>/ids, stages.plumbing.Extract.publish): the disc is object 2 "Ball"
# (material "Red"), the rows below it object 1 "Floor" (material "Wood") to POV-Ray; Cycles sees no
# floor in the first FLOOR_GAP columns (as where a floor lies beyond Blender's clip_end)
BALL, FLOOR, FLOOR_ROW, FLOOR_GAP = (2, "Ball", "Red"), (1, "Floor", "Wood"), 27, 6


def id_planes(h: int, w: int, n: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(POV-Ray's object ids, Cycles' object ids, Cycles' material ids), each (H, W) int."""
    from phong_approx.core.contract import material_id

    _t, inside, _base, _k = disc(h, w, n)
    pov = np.zeros((h, w), np.int64)
    pov[FLOOR_ROW:, :] = FLOOR[0]
    pov[inside[:, :, 0]] = BALL[0]
    bl = pov.copy()
    bl[FLOOR_ROW:, :FLOOR_GAP] = np.where(pov[FLOOR_ROW:, :FLOOR_GAP] == FLOOR[0], 0, pov[FLOOR_ROW:, :FLOOR_GAP])
    mat = np.select([bl == BALL[0], bl == FLOOR[0]], [material_id(BALL[2]), material_id(FLOOR[2])], 0)
    return pov, bl, mat


def write_ids(folder: Path, h: int, w: int, n: float) -> None:
    """The id passes as stages.plumbing.Extract.publish places them: POV-Ray's 16-bit id.png (id/65535,
    scale 1 in id.json), Cycles' objid.exr and matid.exr, names.json."""
    import json

    import OpenImageIO as oiio
    from phong_approx.core.contract import material_id

    pov, bl, mat = id_planes(h, w, n)
    folder.mkdir(parents=True, exist_ok=True)
    png = oiio.ImageOutput.create(str(folder / "id.png"))
    assert png.open(str(folder / "id.png"), oiio.ImageSpec(w, h, 3, oiio.UINT16))
    assert png.write_image(np.ascontiguousarray(np.repeat(pov[:, :, None], 3, axis=2).astype(np.uint16))) and png.close()
    (folder / "id.json").write_text(json.dumps({"scale": 1.0}))
    metrics.write_exr(folder / "objid.exr", bl.astype(np.float32))
    metrics.write_exr(folder / "matid.exr", mat.astype(np.float32))
    names = {"objects": {str(i): nm for i, nm, _m in (BALL, FLOOR)} | {"9": "Unseen"},
             "materials": {str(material_id(m)): m for _i, _n, m in (BALL, FLOOR)}}
    (folder / "names.json").write_text(json.dumps(names))


def build(out: Path, methods=("exact", "paper-quadratic", "schlick")):
    """→ (scene items, store, records, results, paths): what cmd_run hands to report.write_report; the
    EXRs are published under ``out/renders`` as cmd_run.publish does (``paths`` names them)."""
    out = Path(out)
    store = cache.Store(out / "cache")
    tmp = out / "fixture-tmp"
    tmp.mkdir(parents=True, exist_ok=True)
    h, w = 32, 48
    scenes, records, paths = [], [], {}
    for si, name in enumerate(["spheres", EVIL]):
        n = 20.0 * (si + 1)
        s = plan.SceneItem(name, plan.slug(name), si == 0, f"synthetic {name}")
        s.exponents = [n]
        s.size = (w, h)
        s.warnings = [f"light {name!r} is a SPOT light: not supported, skipped"]
        pov_files, renders, aovs = scene_inputs(tmp, n, methods, h, w)
        for who, files in [("povray", {k: v for f in pov_files.values() for k, v in f.items()}),
                           *((m, renders[m]["methods"][m]["files"]) for m in methods)]:
            for p in plan.PASSES:
                rel = f"renders/{s.slug}/{who}/{p}.exr"
                (out / rel).parent.mkdir(parents=True, exist_ok=True)
                (out / rel).write_bytes(files[f"{p}.exr"])
                paths[("exr", name, who, p)] = rel
        write_ids(out / "renders" / s.slug / "ids", h, w, n)
        paths[("ids", name)] = f"renders/{s.slug}/ids"
        for p in plan.PASSES:
            key = cache.make_key("povray", scene=name, pass_name=p)
            s.pov[p] = {"ok": True, "seconds": 0.1, **store.put("povray", key, pov_files[p], {"seconds": 0.1})}
        items = [[m, p] for m in methods for p in plan.PASSES]
        task = compare.compare_scene_task({p: {"files": pov_files[p]} for p in plan.PASSES},
                                          [renders[m] for m in methods], renders["exact"], aovs,
                                          {"exponents": s.exponents, "same_geometry": {}}, None, items)
        for m in methods:
            for p in plan.PASSES:
                got = task["results"][compare.item_key(m, p)]
                assert "error" not in got, got
                key = cache.make_key("compare", scene=name, method=m, pass_name=p)
                man = store.put("compare", key, got["files"])
                records.append(results.record(name, m, p, blender_s=0.2, povray_s=0.1, cached=False,
                                              **got["metrics"], dir=man["dir"]))
        scenes.append(s)
    scenes_json = [{"name": s.name, "slug": s.slug, "builtin": s.builtin, "description": s.description,
                    "exponents": s.exponents, "error": s.error, "warnings": s.warnings, "size": list(s.size)}
                   for s in scenes]
    res = results.build(records, list(methods), scenes_json, run.method_info(methods),
                        {"width": w, "height": h, "antialias": False, "jobs": 1, "scheduler": None,
                         "timeout_s": 60.0, "thresholds": {}},
                        provenance.record({"povray": "test", "blender": "test"}, None, {}, {}, {}, {}), {})
    return scenes, store, records, res, paths
