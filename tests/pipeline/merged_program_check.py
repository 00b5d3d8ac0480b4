"""`python merged_program_check.py OUT_DIR BLEND_DIR`: the Blender stage's several-method job on two
built-in scenes, with the comparison material's merged specular program and (``merged=False``)
with one specular group per method and light, the layout before the merge; prints one JSON line.

Reports, per scene, the largest difference between the two renders' per-method files (beauty,
specular) and shared files (x, t, K, n), and a control: exact's beauty against schlick's.
"""

import json
import sys
from pathlib import Path

import numpy as np
from phong_approx.blender import comparison
from phong_approx.core import models
from phong_pipeline.compare import metrics
from phong_pipeline.workers import aov_files, scenes
from phong_pipeline.workers import blender as render_blender

out, blend_dir = Path(sys.argv[1]), Path(sys.argv[2])
METHODS = list(models.METHODS)
SCENES = ["spheres", "torus"]


def render(tag, merged):
    comparison.ensure_compare_group.__defaults__ = (merged,)
    jobs = [{"blend": str(scenes.ensure_scene_blend(s, blend_dir)), "methods": METHODS, "width": 64, "height": 36,
             "out_dir": str(out / tag / s)} for s in SCENES]
    res = render_blender.render_batch(jobs)
    assert all(r["ok"] for r in res), [r["message"] for r in res]


def read(path):
    return metrics.read_image(path).astype(np.float64)


render("merged", True)
render("separate", False)
comparison.ensure_compare_group.__defaults__ = (True,)
report = {}
for s in SCENES:
    a, b = out / "merged" / s, out / "separate" / s
    worst = {f"{m}/{f}": float(np.abs(read(a / m / f) - read(b / m / f)).max())
             for m in METHODS for f in aov_files.METHOD_FILES}
    worst.update({f: float(np.abs(read(a / f) - read(b / f)).max()) for f in aov_files.SHARED_FILES})
    lit = float(np.count_nonzero(read(a / "exact" / aov_files.SPECULAR) > 1e-3))
    control = float(np.abs(read(a / "exact" / aov_files.BEAUTY) - read(b / "schlick" / aov_files.BEAUTY)).max())
    report[s] = {"worst": worst, "control": control, "highlight_pixels": lit}
print(json.dumps(report))
