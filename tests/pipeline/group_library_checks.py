"""`python group_library_checks.py OUT_DIR BLEND_DIR`: compare groups built once and appended later
(phong_approx.blender.comparison.use_group_library); prints one JSON line.

Renders spheres, torus (one light each) and two-lights with every method, in one process: with the
library off, then on (the first file of each light count builds its group, the others append it),
then on again (all appended), a file holding a stale group of the compare group's name (renamed
aside by render_contract.rename_aside_own_names, ours appended), then the library folder made
writable by others, then one library file owned by another user (each refused, the group built).
Reports the counts and, per scene and pass, the largest pixel difference to the library-off render.
"""

import json
import os
import sys
from pathlib import Path

import bpy
import numpy as np
from phong_approx.blender import comparison, nodes
from phong_approx.core import models
from phong_pipeline.compare import metrics
from phong_pipeline.workers import blender as render_blender
from phong_pipeline.workers import scenes

out, blend_dir = Path(sys.argv[1]), Path(sys.argv[2])
METHODS = list(models.METHODS)
NAMES = ("spheres", "torus", "two-lights")
files = {name: scenes.ensure_scene_blend(name, blend_dir) for name in NAMES}


def render(tag, blends):
    jobs = [{"blend": str(b), "methods": METHODS, "width": 40, "height": 24, "out_dir": str(out / tag / name)}
            for name, b in blends.items()]
    res = render_blender.render_batch(jobs)
    assert all(r["ok"] for r in res), [r["message"] for r in res]
    return comparison.library_counts()


def diff(tag, name):
    worst = 0.0
    for m in METHODS:
        for p in ("beauty", "specular"):
            a = metrics.read_image(out / tag / name / m / f"{p}.exr").astype(np.float64)
            b = metrics.read_image(out / "off" / name / m / f"{p}.exr").astype(np.float64)
            worst = max(worst, float(np.abs(a - b).max()))
    return worst


report = {"off": render("off", files)}
lib = out / "lib"
lib.mkdir(mode=0o700)  # a private folder, as the bpy host's (core.private.make_dir)
comparison.use_group_library(lib)
report["on"] = render("on", files)
report["on_again"] = render("on2", files)
report["library_files"] = sorted(p.name for p in lib.iterdir())
# a file with a stale group under the compare group's name (another digest inside)
bpy.ops.wm.open_mainfile(filepath=str(files["spheres"]), load_ui=False)
digest = next(p.stem for p in lib.iterdir() if p.suffix == ".blend")
stale_name = None
for p in lib.iterdir():
    with bpy.data.libraries.load(str(p), link=False) as (src, _dst):
        one = [n for n in src.node_groups if n.startswith(comparison.COMPARE_PREFIX + "1 lights")]
    if one:
        stale_name, digest = one[0], p.stem
stale = bpy.data.node_groups.new(stale_name, "ShaderNodeTree")
stale[nodes.PROP_DIGEST] = "stale"
stale.use_fake_user = True
bpy.ops.wm.save_as_mainfile(filepath=str(out / "stale.blend"), check_existing=False, copy=True)
report["stale"] = render("stale", {"spheres": out / "stale.blend"})
# a library another user could have written is never loaded: the group is built again
os.chmod(lib, 0o777)
report["shared_folder"] = {**render("shared", {"spheres": files["spheres"]}), "refused": comparison.library_refused()}
os.chmod(lib, 0o700)
planted = lib / f"{digest}.blend"  # the one-light group's: spheres refuses it, rebuilds, replaces it
os.chown(planted, 65534, 65534)  # as if another user (nobody) had put it there
report["foreign_file"] = {**render("foreign", {"spheres": files["spheres"], "torus": files["torus"]}),
                          "refused": comparison.library_refused()}
report["diff"] = {f"{tag}/{name}": diff(tag, name) for tag in ("on", "on2") for name in NAMES}
report["diff"]["shared/spheres"] = diff("shared", "spheres")
report["diff"]["stale/spheres"] = diff("stale", "spheres")
report["control"] = float(np.abs(metrics.read_image(out / "on" / "spheres" / "schlick" / "specular.exr").astype(
    np.float64) - metrics.read_image(out / "off" / "spheres" / "exact" / "specular.exr")).max())
print(json.dumps(report))
