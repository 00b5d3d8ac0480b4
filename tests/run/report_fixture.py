"""A small synthetic run (real images, real metrics) for the report test: no renderer involved."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from phong_approx.core import models
from phong_pipeline import cache, metrics, run

EVIL = '<script>document.title="pwned"</script>&"\''


def build(out: Path, methods=("exact", "paper-quadratic", "schlick")):
    """Two scenes (one with a hostile name) × methods, through run.py's own compare job and report."""
    out = Path(out)
    store = cache.Store(out / "cache")
    h, w = 32, 48
    yy, xx = np.mgrid[0:h, 0:w]
    scenes = []
    for si, name in enumerate(["spheres", EVIL]):
        n = 20.0 * (si + 1)
        s = run.Scene(name, run.slug(name), Path(f"/nowhere/{si}.blend"), si == 0, f"synthetic {name}")
        s.exponents = [n]
        s.size = (w, h)
        r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (0.4 * h) ** 2
        t = np.clip(1 - 0.5 * r2, 0, 1)
        k = np.array([1.0, 0.9, 0.8])
        inside = (r2 < 1)[:, :, None]
        base = 0.1 + 0.5 * np.clip(1 - r2, 0, 1)[:, :, None] * np.array([0.8, 0.3, 0.2])
        for p in run.PASSES:
            key = cache.make_key("povray", scene=name, pass_name=p)
            d = store.begin("povray", key)
            spec = k * (t ** n)[:, :, None]
            img = (inside * (spec + (base if p == "beauty" else 0))).astype(np.float32)
            metrics.write_exr(d / f"{p}.exr", img)
            metrics.write_preview(d / "preview.png", img)
            s.pov[p] = {"ok": True, "seconds": 0.1, **store.commit("povray", key, [f"{p}.exr", "preview.png"])}
        bl = {}
        for m in methods:
            key = cache.make_key("blender", scene=name, method=m)
            d = store.begin("blender", key)
            spec = k * np.asarray(models.evaluate(m, t, n))[:, :, None]
            for p in run.PASSES:
                img = (inside * (spec + (base if p == "beauty" else 0))).astype(np.float32)
                metrics.write_exr(d / f"{p}.exr", img)
            metrics.write_exr(d / "x.exr", (models.x_of(t, n) * inside[:, :, 0]).astype(np.float32)[:, :, None])
            bl[(name, m)] = {"ok": True, "seconds": 0.2, **store.commit("blender", key, run.BLENDER_FILES)}
        s.bl = bl
        scenes.append(s)
    return scenes, store
