"""Choose Methods for This Scene, from the zip: a rough (n = 10) and a glossy (n = 400) Phong Approx
material and a plain Principled one; the budget set on the panel's properties, the operator run, the
materials' node trees read, one undo, a bad budget.

usage: python scenario_advise.py --zip ZIP --out DIR   (BLENDER_USER_RESOURCES must be a temp dir)

Undo: after the scene is built an undo step is pushed, then a sentinel scene property is set and a
second step pushed. The operator is called with bpy.ops' ``undo`` argument True (the third
positional one), as a button calls it: a script's call pushes no undo step otherwise. One ``ed.undo`` after the operator must land on the sentinel's step (the
operator pushed its own step: sentinel there, methods as before); an operator that pushes no step
(the control, the same class registered without UNDO) lands one step further back, without the
sentinel. Writes <out>/advise.json; the assertions are in tests/test_addon_advise.py.
"""

import json
import os
import sys
import types

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402

MODULE = "bl_ext.user_default.phong_approx"
MATS = {"PA Rough": (10.0, "exact"), "PA Glossy": (400.0, "schlick")}


def clear():
    """An empty file, the add-on still enabled (factory settings would reset the preferences)."""
    for coll in (bpy.data.objects, bpy.data.meshes, bpy.data.materials, bpy.data.lights, bpy.data.cameras,
                 bpy.data.node_groups):
        for idb in list(coll):
            coll.remove(idb)
    for key in list(bpy.context.scene.keys()):
        del bpy.context.scene[key]


def build(materials):
    clear()
    scene = bpy.context.scene
    light = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    light.location = (2.0, 1.0, 5.0)
    scene.collection.objects.link(light)
    common.ortho_camera(scene)
    for k, (name, (n, method)) in enumerate(MATS.items()):
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.5, location=(1.2 * k, 0.0, 0.0))
        ob = bpy.context.active_object
        mat = materials.build_material(name, method, (0.8, 0.2, 0.2), 0.1, 0.6, 1.0, n, [light])
        ob.data.materials.append(mat)
    plain = bpy.data.materials.new("Plain")
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(-1.2, 0.0, 0.0))
    bpy.context.active_object.data.materials.append(plain)
    return scene


def state(materials) -> dict:
    """Each Phong Approx material's method, and the node groups of its method and exact nodes."""
    out = {}
    for name in MATS:
        m = bpy.data.materials[name]
        nt = m.node_tree
        out[name] = {"method": materials.material_method(m),
                     "light_groups": sorted({n.node_tree.name for n in nt.nodes if n.name.startswith("PA Light ")}),
                     "exact_groups": sorted({n.node_tree.name for n in nt.nodes if n.name.startswith("PA Exact ")})}
    out["Plain"] = {"custom": sorted(bpy.data.materials["Plain"].keys())}
    out["sentinel"] = bpy.context.scene.get("sentinel")
    return out


def draw_dialog(advise) -> list:
    """What the operator's dialog draws: its own draw(), on the recorder, with its own plan."""
    op = advise.PHONG_APPROX_OT_choose_methods
    lay = common.Layout()
    fake = types.SimpleNamespace(layout=lay, report=lambda kind, msg: lay.label(text=f"REPORT {msg}"))
    fake._plan = lambda ctx: op._plan(fake, ctx)
    op.draw(fake, bpy.context)
    return lay.items


def undo_run(op_call, materials) -> dict:
    """Build, set the budget, push two undo steps around the sentinel, run ``op_call``, undo once, redo."""
    scene = build(materials)
    s = scene.phong_approx_advice
    s.max_error, s.target = 0.01, "sm_90"
    bpy.ops.ed.undo_push(message="scene built")
    scene["sentinel"] = 1
    bpy.ops.ed.undo_push(message="sentinel")
    got = {"result": sorted(op_call())}
    got["after"] = state(materials)
    got["undo"] = sorted(bpy.ops.ed.undo())
    got["after_undo"] = state(materials)
    got["redo"] = sorted(bpy.ops.ed.redo())
    got["after_redo"] = state(materials)
    return got


def main():
    a = common.zip_out_args()
    common.reset()
    common.install_addon(a.zip)
    import importlib

    materials = importlib.import_module(MODULE + ".blender.materials")
    advise = importlib.import_module(MODULE + ".blender.advise")
    facts = {"blender": bpy.app.version_string}

    scene = build(materials)
    facts["targets"] = [i.identifier for i in
                        type(scene.phong_approx_advice).bl_rna.properties["target"].enum_items]
    facts["poll"] = bpy.ops.phong_approx.choose_methods.poll()
    pt = bpy.types.MATERIAL_PT_phong_approx_advice
    facts["panel"] = {"parent": pt.bl_parent_id, "context": pt.bl_context, "label": pt.bl_label}
    lay = common.Layout()
    advise.draw_advice(lay, bpy.context)
    facts["panel_before"] = lay.items
    facts["before"] = state(materials)

    # the budget through the panel's own properties, then the button (as clicking it)
    s = scene.phong_approx_advice
    s.max_error, s.target = 0.01, "sm_90"
    facts["run"] = sorted(bpy.ops.phong_approx.choose_methods())
    facts["after"] = state(materials)
    facts["rows"] = advise.stored_rows(s)
    facts["done"] = {"target": s.done_target, "unit": s.done_unit, "max_error": s.done_max_error}
    lay = common.Layout()
    advise.draw_advice(lay, bpy.context)
    facts["panel_after"] = lay.items
    lay = common.Layout()  # the Shader Editor's sidebar sub-panel, as the panel's own draw() does it
    bpy.types.NODE_PT_phong_approx_advice.draw(lay, bpy.context)
    facts["sidebar_after"] = lay.items
    facts["sidebar_parent"] = bpy.types.NODE_PT_phong_approx_advice.bl_parent_id

    # the dialog shows the same table before OK (its draw run on the recorder), for the budget now set
    for m, (_n, method) in MATS.items():
        materials.set_method(bpy.data.materials[m], method)
    facts["dialog"] = draw_dialog(advise)
    try:  # invoking in background mode (no window to hold a dialog)
        facts["invoke"] = sorted(bpy.ops.phong_approx.choose_methods("INVOKE_DEFAULT"))
    except RuntimeError as e:
        facts["invoke"] = ["ERROR: " + str(e).strip()]
    facts["after_invoke"] = state(materials)

    # a bad budget: refused with a message, nothing changed
    for m, (_n, method) in MATS.items():
        materials.set_method(bpy.data.materials[m], method)
    s.max_error = -0.5
    try:
        facts["bad"] = sorted(bpy.ops.phong_approx.choose_methods())
    except RuntimeError as e:
        facts["bad"] = ["ERROR: " + str(e).strip()]
    try:
        facts["bad_invoke"] = sorted(bpy.ops.phong_approx.choose_methods("INVOKE_DEFAULT"))
    except RuntimeError as e:
        facts["bad_invoke"] = ["ERROR: " + str(e).strip()]
    facts["bad_dialog"] = draw_dialog(advise)
    facts["after_bad"] = state(materials)

    # one undo step, and the control: the same operator registered without UNDO
    facts["undo"] = undo_run(lambda: bpy.ops.phong_approx.choose_methods("EXEC_DEFAULT", True), materials)

    class NoUndo(advise.PHONG_APPROX_OT_choose_methods):
        bl_idname = "phong_approx.choose_methods_no_undo"
        bl_options = {"REGISTER"}

    bpy.utils.register_class(NoUndo)
    facts["undo_control"] = undo_run(lambda: bpy.ops.phong_approx.choose_methods_no_undo("EXEC_DEFAULT", True), materials)

    common.write_json(os.path.join(a.out, "advise.json"), facts)
    print(json.dumps(facts)[:400])


if __name__ == "__main__":
    main()
