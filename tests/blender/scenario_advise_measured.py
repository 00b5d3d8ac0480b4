"""Choose Methods, Measured, from the zip: a rough (n = 10) and a glossy (n = 300) sphere and a flat
(n = 4) plane behind them, all Phong Approx materials on exact, lit by a white sun of strength 1
from the camera's side (phong 1: the specular pass is cos γ^n itself), an orthographic camera.

usage: python scenario_advise_measured.py --zip ZIP --out DIR   (BLENDER_USER_RESOURCES must be a temp dir)

The operator runs with Measured on (budget 0.01, then 0.005), its renders kept in <out>/renders-<budget>/
(``advise_measure.keep_dir``) for the test to read with OpenImageIO; then with Measured off (the
control: the model's choice); then measured once more, undone in one step. Writes <out>/measured.json;
the assertions are in tests/test_addon_advise_measured.py.
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402

MODULE = "bl_ext.user_default.phong_approx"
MATS = {"PA Rough": 10.0, "PA Glossy": 300.0, "PA Flat": 4.0}


def build(materials):
    scene = bpy.context.scene
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 1.0
    sun.location = (0.0, 0.0, 6.0)  # pointing down −Z: L = +Z, the camera's direction
    scene.collection.objects.link(sun)
    common.ortho_camera(scene, scale=2.8)
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 320, 160, 50
    where = {"PA Rough": ("sphere", (-0.65, 0.0, 0.0)), "PA Glossy": ("sphere", (0.65, 0.0, 0.0)),
             "PA Flat": ("plane", (0.0, 0.0, -2.0))}
    for name, n in MATS.items():
        kind, loc = where[name]
        if kind == "sphere":
            bpy.ops.mesh.primitive_uv_sphere_add(radius=0.6, location=loc, segments=64, ring_count=32)
            bpy.ops.object.shade_smooth()
        else:
            bpy.ops.mesh.primitive_plane_add(size=6.0, location=loc)
        ob = bpy.context.active_object
        mat = materials.build_material(name, "exact", (0.8, 0.2, 0.2), 0.1, 0.6, 1.0, n, [sun])
        ob.data.materials.append(mat)
    return scene


def state(materials) -> dict:
    return {name: materials.material_method(bpy.data.materials[name]) for name in MATS}


def run(advise, advise_measure, materials, budget, measured, out, tag):
    for name in MATS:
        materials.set_method(bpy.data.materials[name], "exact")
    s = bpy.context.scene.phong_approx_advice
    s.max_error, s.target, s.measured = budget, "sm_90", measured
    advise_measure.keep_dir = os.path.join(out, f"renders-{tag}") if measured else None
    got = {"result": sorted(bpy.ops.phong_approx.choose_methods())}
    got["after"] = state(materials)
    got["rows"] = advise.stored_rows(s)
    got["done_measured"] = s.done_measured
    lay = common.Layout()
    advise.draw_advice(lay, bpy.context)
    got["panel"] = lay.items
    return got


def main():
    a = common.zip_out_args()
    common.reset()
    common.install_addon(a.zip)
    import importlib

    materials = importlib.import_module(MODULE + ".blender.materials")
    advise = importlib.import_module(MODULE + ".blender.advise")
    advise_measure = importlib.import_module(MODULE + ".blender.advise_measure")
    contract = importlib.import_module(MODULE + ".core.contract")
    build(materials)
    facts = {"blender": bpy.app.version_string, "dirty_before": bpy.data.is_dirty,
             "ids": {name: contract.material_id(name) for name in MATS}}
    facts["m01"] = run(advise, advise_measure, materials, 0.01, True, a.out, "0.01")
    facts["m005"] = run(advise, advise_measure, materials, 0.005, True, a.out, "0.005")
    facts["model"] = run(advise, advise_measure, materials, 0.01, False, a.out, "model")
    # one undo step, measured
    for name in MATS:
        materials.set_method(bpy.data.materials[name], "exact")
    s = bpy.context.scene.phong_approx_advice
    s.max_error, s.measured = 0.01, True
    advise_measure.keep_dir = None
    bpy.ops.ed.undo_push(message="scene built")
    bpy.context.scene["sentinel"] = 1
    bpy.ops.ed.undo_push(message="sentinel")
    u = {"result": sorted(bpy.ops.phong_approx.choose_methods("EXEC_DEFAULT", True)), "after": state(materials)}
    u["undo"] = sorted(bpy.ops.ed.undo())
    u["after_undo"], u["sentinel"] = state(materials), bpy.context.scene.get("sentinel")
    facts["undo"] = u
    # no camera: refused with a message, nothing changed
    bpy.context.scene.camera = None
    try:
        facts["no_camera"] = sorted(bpy.ops.phong_approx.choose_methods())
    except RuntimeError as e:
        facts["no_camera"] = ["ERROR: " + str(e).strip()]
    facts["after_no_camera"] = state(materials)
    common.write_json(os.path.join(a.out, "measured.json"), facts)
    print(json.dumps(facts)[:400])


if __name__ == "__main__":
    main()
