"""Instanced collections through extraction, POV-Ray and Blender: `python instances_suite.py OUT_DIR`.

Writes instances.blend: a red smooth sphere and a green cube in a collection that is NOT linked to
the scene, instanced twice by empties (collection instances, as asset libraries use them), beside a
plain blue cube; extracts it, exports and renders both passes in POV-Ray and renders Blender's
``exact`` (this process' bpy); OUT_DIR/results.json holds the objects found and the baseline
numbers. Asserts nothing (tests/test_render_fixes.py does).
"""

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
WIDTH = 64


def build(path):
    import bmesh
    import bpy
    from blendkit import mesh_object, principled
    from mathutils import Vector

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 160, 100, 100

    def mesh(name, make, loc, smooth, mat, collection):
        return mesh_object(name, make, loc, smooth, mat, collection)

    props = bpy.data.collections.new("Props")  # not linked to the scene: only instanced
    mesh("Ball", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=0.7),
         (0.0, 0.0, 0.0), True, principled("Red", (0.8, 0.15, 0.1), 0.3), props)
    mesh("Block", lambda bm: bmesh.ops.create_cube(bm, size=0.6), (0.0, 0.0, 1.0), False,
         principled("Green", (0.2, 0.7, 0.2), 0.4), props)
    for name, loc in (("Props A", (-1.6, 0.0, 0.0)), ("Props B", (0.2, 1.0, -0.3))):
        e = bpy.data.objects.new(name, None)
        e.instance_type = "COLLECTION"
        e.instance_collection = props
        e.location = loc
        scene.collection.objects.link(e)
    mesh("Plain cube", lambda bm: bmesh.ops.create_cube(bm, size=1.0), (1.8, 0.0, 0.0), False,
         principled("Blue", (0.1, 0.2, 0.8), 0.5), scene.collection)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -7.0, 2.0)
    cam.rotation_mode = "QUATERNION"
    cam.rotation_quaternion = (Vector((0.0, 0.0, 0.2)) - cam.location).to_track_quat("-Z", "Y")
    scene.camera = cam
    light = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    light.data.energy = 900.0
    light.location = (-2.0, -5.0, 4.0)
    scene.collection.objects.link(light)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(HERE))
    from baseline_suite import metrics_of, read_exr  # imports bpy: only in this child process
    from phong_approx.blender import scene_data
    from phong_approx.core import export_pov
    from phong_pipeline.workers import blender as render_blender
    from phong_pipeline.workers import povray

    blend = out / "instances.blend"
    build(blend)
    d = scene_data.extract(blend)
    w, h = scene_data.frame_size(d, WIDTH)
    res = {"objects": [o["name"] for o in scene_data.objects(d)],
           "materials": [m["name"] for m in d["materials"]], "baseline": {}, "povray": {}}
    for p in export_pov.PASSES:
        export_pov.write_pov(d, out / "pov", p, w, h)
        r = povray.render(out / "pov" / f"{p}.ini", pass_name=p)
        res["povray"][p] = {"ok": r["ok"], "message": r["message"]}
    b = render_blender.render_batch([{"blend": str(blend), "method": "exact", "width": w, "height": h,
                                      "out_dir": str(out / "blender")}])[0]
    res["blender"] = {"ok": b["ok"], "message": b["message"]}
    for p in export_pov.PASSES:
        if b["ok"] and res["povray"][p]["ok"]:
            ref = povray.load_image(out / "pov" / f"{p}.png")
            test, _ = read_exr(out / "blender" / f"{p}.exr")
            res["baseline"][p] = metrics_of(ref, test[..., :3])
            res["baseline"][p]["lit_fraction"] = float(np.mean(ref.max(axis=-1) > 0.01))
    (out / "results.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main(sys.argv[1])
