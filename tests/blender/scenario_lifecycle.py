"""The extension's life cycle in one Blender process, recording what it sees for the test.

usage: python scenario_lifecycle.py --zip ZIP --out DIR
(BLENDER_USER_RESOURCES must be a temp dir.) Writes renders <out>/*.exr, <out>/scene.blend
(saved with the groups, for scenario_reopen.py) and <out>/facts.json; the assertions are in
tests/test_addon_blender.py.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402

MODULE = "bl_ext.user_default.phong_approx"
SIZE = 48


def registered_names():
    """Everything of ours visible in bpy.types, Material and Scene properties, menus, handlers, add-ons."""
    names = sorted(n for n in dir(bpy.types) if "phong_approx" in n.lower())
    props = sorted(n for n in dir(bpy.types.Material) if n.startswith("phong_approx"))
    scene_props = sorted(n for n in dir(bpy.types.Scene) if n.startswith("phong_approx"))
    menu = getattr(bpy.types, "NODE_MT_shader_node_add_all", None) or bpy.types.NODE_MT_add
    draw_funcs = []
    for cls in {menu, bpy.types.NODE_MT_add, bpy.types.TOPBAR_MT_file_export, bpy.types.TOPBAR_MT_render,
                bpy.types.VIEW3D_MT_object}:
        funcs = getattr(cls.draw, "_draw_funcs", [])
        draw_funcs += [f"{f.__module__}.{f.__name__}" for f in funcs if "phong_approx" in f.__module__]
    handlers = [f"{f.__module__}.{f.__name__}" for hs in (bpy.app.handlers.load_post, bpy.app.handlers.depsgraph_update_post,
                                                          bpy.app.handlers.frame_change_post, bpy.app.handlers.save_pre)
                for f in hs if "phong_approx" in getattr(f, "__module__", "")]
    addons = sorted(a for a in bpy.context.preferences.addons.keys() if "phong_approx" in a)
    ops = hasattr(bpy.ops, "phong_approx") and any(True for _ in dir(bpy.ops.phong_approx))
    return {"types": names, "material_props": props, "scene_props": scene_props, "menu_draw": draw_funcs,
            "handlers": handlers, "addons": addons, "ops_namespace": bool(ops and names)}


def op_result(fn, **kw):
    try:
        return sorted(fn(**kw))
    except RuntimeError as e:  # an operator's ERROR report
        return ["ERROR: " + str(e).strip()]


def group_census():
    return sorted((g.name, g.get("phong_approx_version")) for g in bpy.data.node_groups)


def main():
    a = common.zip_out_args()
    facts = {"blender": bpy.app.version_string}
    common.reset()
    facts["before_install"] = registered_names()
    pkg = common.install_addon(a.zip)
    facts["package"] = pkg.__name__
    facts["enabled"] = registered_names()
    import importlib

    materials = importlib.import_module(MODULE + ".blender.materials")
    nodes = importlib.import_module(MODULE + ".blender.nodes")
    mapping = importlib.import_module(MODULE + ".blender.mapping")
    models = importlib.import_module(MODULE + ".core.models")
    facts["methods"] = list(models.METHODS)

    scene = bpy.context.scene
    common.setup_render(scene, SIZE, SIZE, aovs=[("specular", "COLOR"), ("x", "VALUE")])
    bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=1.0)
    sphere = bpy.context.active_object
    sphere.name = "Ball"
    bpy.ops.object.shade_smooth()
    src = bpy.data.materials.new("Paint")
    src.use_nodes = True
    bsdf = materials.find_principled(src)
    bsdf.inputs["Base Color"].default_value = (0.7, 0.3, 0.2, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.3
    sphere.data.materials.append(src)
    cam = common.ortho_camera(scene, scale=2.4)

    # no light: a clear error, nothing changed
    for ob in scene.objects:
        ob.select_set(ob in (sphere, cam))
    bpy.context.view_layer.objects.active = sphere
    facts["assign_no_light"] = op_result(bpy.ops.phong_approx.assign_material)
    facts["after_no_light"] = {"material": sphere.active_material.name, "materials": sorted(m.name for m in bpy.data.materials),
                               "groups": group_census()}

    light_data = bpy.data.lights.new("Lamp", "POINT")
    light_data.energy = 1000.0  # intensity 1 (bpy.data.lights.new gives 10 W)
    light = bpy.data.objects.new("Lamp", light_data)
    light.location = (2.0, 1.0, 5.0)
    scene.collection.objects.link(light)
    # a curve (it can hold materials, unlike the camera) is selected too: both must be skipped, named
    path = bpy.data.objects.new("Path", bpy.data.curves.new("Path", "CURVE"))  # no bevel: renders nothing
    scene.collection.objects.link(path)
    for ob in scene.objects:
        ob.select_set(ob in (sphere, cam, path))
    bpy.context.view_layer.objects.active = sphere
    import contextlib
    import io

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):  # Blender prints an operator's reports there
        facts["assign"] = op_result(bpy.ops.phong_approx.assign_material, method="schlick")
    facts["assign_reports"] = [ln for ln in printed.getvalue().splitlines() if ln.strip()]
    mat = sphere.active_material
    facts["material"] = {
        "name": mat.name, "is_phong": materials.is_phong_material(mat),
        "params": materials.material_params(mat), "lights": [o.name for o in materials.material_lights(mat)],
        "expected_phong_size": mapping.roughness_to_phong_size(0.3), "preview": materials.get_preview(mat),
        "curve_materials": [s.material.name if s.material else None for s in path.material_slots],
        "curve_data_materials": len(path.data.materials),
    }
    facts["groups_after_assign"] = group_census()
    common.render_to(scene, os.path.join(a.out, "approx.exr"))
    light.location = (-2.0, 1.0, 5.0)
    common.render_to(scene, os.path.join(a.out, "moved.exr"))
    light.location = (2.0, 1.0, 5.0)

    # previews: exact, heatmap; then back to the approximation
    facts["gain"] = materials.get_heatmap_gain(mat)
    facts["set_preview_exact"] = op_result(bpy.ops.phong_approx.set_preview, mode="exact")
    common.render_to(scene, os.path.join(a.out, "preview_exact.exr"))
    mat.phong_approx_preview = "heatmap"
    facts["preview_prop"] = mat.phong_approx_preview
    common.render_to(scene, os.path.join(a.out, "heatmap.exr"))
    facts["set_preview_approx"] = op_result(bpy.ops.phong_approx.set_preview, mode="approximation")
    common.render_to(scene, os.path.join(a.out, "approx_again.exr"))

    # switch method by the operator: the method group becomes exact, links stay
    links_before = len(mat.node_tree.links)
    facts["set_method"] = op_result(bpy.ops.phong_approx.set_method, method="exact")
    facts["after_set_method"] = {
        "method": materials.material_method(mat), "prop": mat.phong_approx_method,
        "links_same": len(mat.node_tree.links) == links_before,
        "light_tree": mat.node_tree.nodes[materials.LIGHT_NODE.format(0)].node_tree.name,
    }
    common.render_to(scene, os.path.join(a.out, "method_exact.exr"))
    mat.phong_approx_method = "schlick"

    # preferences drive the defaults; set_method(all_materials=True) reaches unselected objects
    prefs = bpy.context.preferences.addons[MODULE].preferences
    prefs.default_method, prefs.heatmap_gain = "lyon", 25.0
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.0, 0.0, -3.0))
    cube = bpy.context.active_object
    for ob in scene.objects:
        ob.select_set(ob is cube)
    facts["assign_default"] = op_result(bpy.ops.phong_approx.assign_material)
    cmat = cube.active_material
    facts["prefs_applied"] = {"method": materials.material_method(cmat), "gain": materials.get_heatmap_gain(cmat),
                              "principled_default_size": materials.material_params(cmat)["phong_size"]}
    for ob in scene.objects:
        ob.select_set(ob is cube)
    facts["set_method_all"] = op_result(bpy.ops.phong_approx.set_method, method="paper-log", all_materials=True)
    facts["after_set_method_all"] = sorted(materials.material_method(m) for m in bpy.data.materials
                                           if materials.is_phong_material(m))
    for ob in scene.objects:
        ob.select_set(ob is cube)
    facts["set_method_selected"] = op_result(bpy.ops.phong_approx.set_method, method="romanyuk")
    facts["after_set_method_selected"] = {"cube": materials.material_method(cmat),
                                          "sphere": materials.material_method(mat)}
    bpy.data.objects.remove(cube)
    bpy.data.materials.remove(cmat)
    mat.phong_approx_method = "schlick"

    # adding again reuses the groups; a version bump rebuilds in place
    for ob in scene.objects:
        ob.select_set(ob is sphere)
    facts["groups_before_assign_again"] = group_census()
    facts["assign_again"] = op_result(bpy.ops.phong_approx.assign_material, method="schlick")
    facts["groups_after_assign_again"] = group_census()
    facts["material_after_again"] = sphere.active_material.name
    tree = bpy.data.node_groups[nodes.phong_group_name("schlick")]
    ptr = tree.as_pointer()
    n_nodes = len(tree.nodes)
    tree["phong_approx_version"] = 0
    tree.nodes.remove(next(n for n in tree.nodes if n.bl_idname == "ShaderNodeNewGeometry"))  # "old" layout
    tree2 = nodes.ensure_phong_group("schlick")
    facts["rebuild"] = {"same_pointer": tree2.as_pointer() == ptr, "name": tree2.name,
                        "version": tree2.get("phong_approx_version"), "group_version": nodes.GROUP_VERSION,
                        "nodes_before": n_nodes, "nodes_after": len(tree2.nodes),
                        "groups": group_census()}
    common.render_to(scene, os.path.join(a.out, "rebuilt.exr"))
    # an outdated group in a saved file is rebuilt by the load_post handler
    spec = bpy.data.node_groups[nodes.specular_group_name("schlick")]
    spec["phong_approx_version"] = 0
    spec.nodes.clear()
    path = os.path.join(a.out, "outdated.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    spec = bpy.data.node_groups[nodes.specular_group_name("schlick")]
    facts["load_upgrade"] = {"version": spec.get("phong_approx_version"), "nodes": len(spec.nodes)}
    scene = bpy.context.scene
    common.render_to(scene, os.path.join(a.out, "upgraded.exr"))
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(a.out, "scene.blend"))

    # disable: nothing left; the file still renders; enable again
    bpy.ops.preferences.addon_disable(module=MODULE)
    facts["disabled"] = registered_names()
    common.render_to(scene, os.path.join(a.out, "disabled.exr"))
    bpy.ops.preferences.addon_enable(module=MODULE)
    facts["reenabled"] = registered_names()
    sphere = scene.objects["Ball"]
    for ob in scene.objects:
        ob.select_set(ob is sphere)
    bpy.context.view_layer.objects.active = sphere
    facts["assign_reenabled"] = op_result(bpy.ops.phong_approx.assign_material, method="refit-3"
                                          if "refit-3" in facts["methods"] else "lyon")
    facts["groups_reenabled"] = group_census()
    bpy.ops.preferences.addon_disable(module=MODULE)
    facts["disabled_again"] = registered_names()
    common.write_json(os.path.join(a.out, "facts.json"), facts)


if __name__ == "__main__":
    main()
