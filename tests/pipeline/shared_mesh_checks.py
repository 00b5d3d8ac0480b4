"""`python shared_mesh_checks.py OUT_DIR`: shared-mesh objects, one- and several-method jobs; one JSON line.

Renders make_shared_mesh_blend.py's file (three objects, one mesh, one DATA material slot) as
single-method jobs and as one several-method job, in one in-process batch, and reports per method
the largest difference between the two renders, the object ids seen, then the materials each object
renders with after ``prepare_comparison`` / ``prepare_scene`` and their finish.
"""

import json
import sys
from pathlib import Path

import bpy
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import make_shared_mesh_blend  # noqa: E402
from phong_approx.blender import scene_data  # noqa: E402
from phong_pipeline.compare import metrics  # noqa: E402
from phong_pipeline.workers import blender as render_blender  # noqa: E402

out = Path(sys.argv[1])
W, H = 48, 32
METHODS = ["exact", "schlick"]
blend = out / "shared-mesh.blend"
make_shared_mesh_blend.main(str(blend))


def job(d, **kw):
    return {"blend": str(blend), "width": W, "height": H, "out_dir": str(out / d), **kw}


jobs = [job(f"single-{m}", method=m) for m in METHODS] + [job("all", methods=METHODS)]
res = render_blender.render_batch(jobs)
report = {"ok": [r["ok"] for r in res], "messages": [r["message"] for r in res], "methods": {}}
for m in METHODS:
    row = {}
    for f in ("beauty", "specular"):
        a = metrics.read_image(out / f"single-{m}" / f"{f}.exr").astype(np.float64)
        b = metrics.read_image(out / "all" / m / f"{f}.exr").astype(np.float64)
        row[f"{f}_vs_single"] = float(np.abs(a - b).max())
    report["methods"][m] = row
ids = metrics.read_image(out / "all" / "objid.exr")[..., 0]
report["object_ids"] = sorted(float(v) for v in np.unique(ids) if v != 0)
report["highlight_max"] = float(metrics.read_image(out / "single-exact" / "specular.exr").max())


def used(prepare, arg):
    scene_data.open_blend(str(blend))
    warnings: list = []
    prepare(arg, warnings)
    mats = {ob.name: ob.material_slots[0].material for ob in bpy.context.scene.objects if ob.type == "MESH"}
    return {"materials": {k: m.name for k, m in mats.items()},
            "made": sorted(m.name for m in bpy.data.materials if m.name.startswith("PA")),
            "phong_size": {k: m.node_tree.nodes["PA Phong Size"].outputs[0].default_value
                           for k, m in mats.items()}}


report["comparison"] = used(render_blender.prepare_comparison, METHODS)
report["scene"] = used(render_blender.prepare_scene, "exact")
# the positive control: the file's finish is not the default one a re-conversion falls back to
scene_data.open_blend(str(blend))
report["finish_phong_size"] = {k: scene_data.params_for_material(mat)[0]["phong_size"]
                               for k, mat in (("file", bpy.data.materials["Seed"]), ("default", None))}
print(json.dumps(report))
