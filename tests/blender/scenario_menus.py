"""Where artists look: Material Properties' Phong Approx panel and Object → Phong Approx, from the zip.

usage: python scenario_menus.py --zip ZIP --out DIR   (BLENDER_USER_RESOURCES must be a temp dir)

The menus and panels are drawn (common.Layout records what they draw, checked against Blender's RNA)
and each operator is run with the properties its button carries, as clicking it would; each
property the panel shows is set through the panel's own (data, name). Writes <out>/menus.json; the
assertions are in tests/test_addon_menus.py.
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402

MODULE = "bl_ext.user_default.phong_approx"


def click(rec):
    """Run a recorded operator button with its properties; the operator's result (or its error)."""
    mod, name = rec["idname"].split(".")
    try:
        return sorted(getattr(getattr(bpy.ops, mod), name)(**rec["props"]))
    except RuntimeError as e:
        return ["ERROR: " + str(e).strip()]


def pick(cls_or_fn, *, as_menu=False):
    lay = common.Layout()
    (cls_or_fn.draw if as_menu else cls_or_fn)(lay, bpy.context)
    return lay


def appended(menu_cls):
    return [f"{f.__module__}.{f.__name__}" for f in getattr(menu_cls.draw, "_draw_funcs", [])
            if "phong_approx" in f.__module__]


def main():
    a = common.zip_out_args()
    common.reset()
    common.install_addon(a.zip)
    import importlib

    panels = importlib.import_module(MODULE + ".blender.panels")
    materials = importlib.import_module(MODULE + ".blender.materials")
    ui = importlib.import_module(MODULE + ".blender.ui")
    facts = {"blender": bpy.app.version_string}

    scene = bpy.context.scene
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0)
    ball = bpy.context.active_object
    ball.name = "Ball"
    light = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    light.location = (2.0, 1.0, 5.0)
    scene.collection.objects.link(light)
    common.ortho_camera(scene)
    for ob in scene.objects:
        ob.select_set(ob is ball)
    bpy.context.view_layer.objects.active = ball

    # the Object menu: our draw function appended, drawing our submenu
    obj_menu = bpy.types.VIEW3D_MT_object
    facts["object_menu_appended"] = appended(obj_menu)
    lay = common.Layout()
    for f in obj_menu.draw._draw_funcs:
        if "phong_approx" in f.__module__:
            f(lay, bpy.context)
    facts["object_menu"] = lay.items
    sub = getattr(bpy.types, lay.items[-1][1])
    facts["submenu"] = {"bl_label": sub.bl_label, "items": pick(sub, as_menu=True).items}

    # Material Properties: a panel in the Properties editor's material tab
    pt = bpy.types.MATERIAL_PT_phong_approx
    facts["panel_class"] = {"space": pt.bl_space_type, "region": pt.bl_region_type, "context": pt.bl_context,
                            "label": pt.bl_label, "poll": pt.poll(bpy.context)}
    before = pick(pt, as_menu=True)
    facts["panel_before"] = before.items
    # click its Assign button (no material yet: the default method, from the preferences)
    facts["assign_from_panel"] = click(before.ops[0])
    mat = ball.active_material
    facts["after_assign"] = {"is_phong": materials.is_phong_material(mat), "method": materials.material_method(mat)}
    after = pick(pt, as_menu=True)
    facts["panel_after"] = after.items
    # the panel's properties, set through what it draws (data, name)
    mat.phong_approx_method = "lyon"
    mat.phong_approx_preview = "heatmap"
    mat.phong_approx_heatmap_gain = 100.0
    facts["props_set"] = {"method": materials.material_method(mat), "preview": materials.get_preview(mat),
                          "gain": materials.get_heatmap_gain(mat)}
    facts["panel_heatmap"] = pick(pt, as_menu=True).items
    # the Shader Editor's sidebar tab draws the same body
    facts["sidebar_same"] = pick(lambda lay, ctx: ui.NODE_PT_phong_approx.draw(lay, ctx)).items == \
        facts["panel_heatmap"]

    # the submenu's buttons, clicked: Assign, then Set Method / Set Preview (enum menus: one value each)
    subl = pick(sub, as_menu=True)
    facts["submenu_ops"] = [o["idname"] for o in subl.ops]
    mat.phong_approx_preview = "approximation"
    runs = {}
    runs["assign"] = click(subl.ops[0])
    runs["assign_method"] = click({"idname": "phong_approx.assign_material", "props": {"method": "schlick"}})
    runs["method_after_assign"] = materials.material_method(ball.active_material)
    runs["set_method"] = click({"idname": "phong_approx.set_method", "props": {"method": "refit-2"}})
    runs["method_after_set"] = materials.material_method(ball.active_material)
    runs["set_preview"] = click({"idname": "phong_approx.set_preview", "props": {"mode": "exact"}})
    runs["preview_after_set"] = materials.get_preview(ball.active_material)
    compare_btn = next(o for o in subl.ops if o["idname"] == "phong_approx.compare_povray")
    runs["compare_props"] = compare_btn["props"]
    runs["compare_poll"] = bpy.ops.phong_approx.compare_povray.poll()
    choose_btn = next(o for o in subl.ops if o["idname"] == "phong_approx.choose_methods")
    runs["choose"] = click(choose_btn)
    runs["choose_rows"] = [r.material for r in scene.phong_approx_advice.rows]
    runs["material"] = ball.active_material.name
    materials.set_method(ball.active_material, runs["method_after_set"])  # as before, for what follows
    facts["submenu_runs"] = runs

    # a material that is not ours: the panel offers Assign, not the settings
    plain = bpy.data.materials.new("Plain")
    ball.material_slots[ball.active_material_index].material = plain
    facts["panel_plain"] = pick(pt, as_menu=True).items

    # a file saved by an older add-on (its rainbow heatmap ramp): opening it makes the ramp the palette
    mat = next(m for m in bpy.data.materials if materials.is_phong_material(m))
    mat.use_fake_user = True  # no object uses it any more (Plain took its slot): keep it in the file
    els = mat.node_tree.nodes[materials.N_RAMP].color_ramp.elements
    while len(els) > 2:
        els.remove(els[-1])
    els[0].color, els[1].color = (0.0, 0.0, 1.0, 1.0), (1.0, 0.0, 0.0, 1.0)
    path = os.path.join(a.out, "old_ramp.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)

    def ramp_of(m):
        return [[round(e.position, 6), [round(c, 6) for c in e.color]]
                for e in m.node_tree.nodes[materials.N_RAMP].color_ramp.elements]
    facts["ramp_saved"], name = ramp_of(mat), mat.name
    bpy.ops.wm.open_mainfile(filepath=path)
    facts["ramp_loaded"] = ramp_of(bpy.data.materials[name])

    # disabled: nothing left in the Object menu, no panel
    bpy.ops.preferences.addon_disable(module=MODULE)
    facts["disabled"] = {"object_menu_appended": appended(obj_menu),
                         "panel": hasattr(bpy.types, "MATERIAL_PT_phong_approx"),
                         "submenu": hasattr(bpy.types, "VIEW3D_MT_phong_approx")}
    facts["panels_module"] = panels.__name__
    with open(os.path.join(a.out, "menus.json"), "w") as f:
        json.dump(facts, f, indent=1)


if __name__ == "__main__":
    main()
