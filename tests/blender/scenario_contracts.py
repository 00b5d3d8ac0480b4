"""What users rely on and the life-cycle scenario does not reach, recorded for tests/test_addon_contracts.py.

usage: python scenario_contracts.py --zip ZIP --out DIR   (BLENDER_USER_RESOURCES: a temp dir)

* the Specular Vector group of every method on a plane whose pixels carry known (Normal, To Light,
  To Eye, N) inputs: <out>/vec_<method>.exr with AOVs spec, x, cos and the inputs nrm, lgt, eye, n;
* the add_group operator in a real Shader Editor area (every kind), reusing groups;
* the material properties' setters (phong_size, heatmap_gain, method, preview) read back from nodes;
* a light's colour and energy changed after assign: <out>/light_before.exr, light_after.exr;
* set_method / set_preview with nothing selected (reports captured from stdout, as Blender prints them);
* needs_rebuild for "same version, changed definition", and upgrade_groups on a ".001" copy;
* two light objects sharing one light datablock: material_lights names the one assigned.
"""

import contextlib
import importlib
import io
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402

SIZE = 32


def op_result(fn, **kw):
    """(result, reports printed by Blender) of an operator call."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            res = sorted(fn(**kw))
        except RuntimeError as e:
            res = ["ERROR: " + str(e).strip()]
    return res, [ln for ln in buf.getvalue().splitlines() if ln.strip()]


def vector_plane(nodes, method_id):
    """A plane whose pixel (i, j) feeds the Specular Vector group known vectors (module doc)."""
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    mat = bpy.data.materials.new("vector grid")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    uv = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(nt.nodes.new("ShaderNodeTexCoord").outputs["UV"], uv.inputs[0])

    def math(op, a, b=None):
        m = nt.nodes.new("ShaderNodeMath")
        m.operation = op
        for k, v in enumerate((a, b)):
            if isinstance(v, bpy.types.NodeSocket):
                nt.links.new(v, m.inputs[k])
            elif v is not None:
                m.inputs[k].default_value = v
        return m.outputs[0]

    def xyz(x, y, z):
        c = nt.nodes.new("ShaderNodeCombineXYZ")
        for k, v in enumerate((x, y, z)):
            if isinstance(v, bpy.types.NodeSocket):
                nt.links.new(v, c.inputs[k])
            else:
                c.inputs[k].default_value = v
        return c.outputs[0]

    # pixel indices from the UV at the pixel centre, then s, r in [0, 1]
    s = math("DIVIDE", math("FLOOR", math("MULTIPLY", uv.outputs["X"], float(SIZE))), float(SIZE - 1))
    r = math("DIVIDE", math("FLOOR", math("MULTIPLY", uv.outputs["Y"], float(SIZE))), float(SIZE - 1))
    # unnormalised inputs on purpose (the group normalises), back faces included (eye below the normal)
    nrm = xyz(math("SUBTRACT", math("MULTIPLY", s, 0.6), 0.3), 0.2, 1.5)
    lgt = xyz(math("SUBTRACT", math("MULTIPLY", s, 3.0), 1.5), math("SUBTRACT", math("MULTIPLY", r, 2.0), 1.0), 2.0)
    eye = xyz(0.3, math("SUBTRACT", 0.5, r), math("SUBTRACT", math("MULTIPLY", r, 3.0), 0.5))
    n = math("POWER", 2.0, math("ADD", math("MULTIPLY", r, 10.0), -1.0))
    grp = nt.nodes.new("ShaderNodeGroup")
    grp.node_tree = nodes.ensure_specular_vector_group(method_id)
    for sock, src in (("Normal", nrm), ("To Light", lgt), ("To Eye", eye), ("N", n)):
        nt.links.new(src, grp.inputs[sock])
    for name, sock, kind in (("spec", grp.outputs["Specular"], "Value"), ("x", grp.outputs["X"], "Value"),
                             ("cos", grp.outputs["Cos"], "Value"), ("n", n, "Value"),
                             ("nrm", nrm, "Color"), ("lgt", lgt, "Color"), ("eye", eye, "Color")):
        aov = nt.nodes.new("ShaderNodeOutputAOV")
        aov.aov_name = name
        nt.links.new(sock, aov.inputs[kind])
    em = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(grp.outputs["Specular"], em.inputs["Color"])
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    cam = common.ortho_camera(scene, scale=2.0)
    return plane, cam, grp


def census(nodes_mod):
    return sorted((g.name, g.get("phong_approx_version"), g.get("phong_approx_digest"), len(g.nodes))
                  for g in bpy.data.node_groups)


def main():
    a = common.zip_out_args()
    common.reset()
    pkg = common.install_addon(a.zip)
    materials = importlib.import_module(pkg.__name__ + ".blender.materials")
    nodes = importlib.import_module(pkg.__name__ + ".blender.nodes")
    models = importlib.import_module(pkg.__name__ + ".core.models")
    methods = list(models.METHODS)
    facts = {"blender": bpy.app.version_string, "methods": methods, "n_min": nodes.N_MIN,
             "group_version": nodes.GROUP_VERSION}
    scene = bpy.context.scene
    aovs = [(k, "VALUE") for k in ("spec", "x", "cos", "n")] + [(k, "COLOR") for k in ("nrm", "lgt", "eye")]
    common.setup_render(scene, SIZE, SIZE, aovs=aovs + [("specular", "COLOR")])

    # 1. the Specular Vector group, every method
    plane, cam, grp = vector_plane(nodes, methods[0])
    for mid in methods:
        grp.node_tree = nodes.ensure_specular_vector_group(mid)
        common.render_to(scene, os.path.join(a.out, f"vec_{mid}.exr"))
    bpy.data.objects.remove(plane)

    # 2. add_group in a real Shader Editor area
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=0.9)
    ball = bpy.context.active_object
    bpy.ops.object.shade_smooth()
    host = bpy.data.materials.new("host")
    host.use_nodes = True
    ball.data.materials.append(host)
    win = bpy.context.window_manager.windows[0]
    area = win.screen.areas[0]
    area.type = "NODE_EDITOR"
    area.ui_type = "ShaderNodeTree"
    space = area.spaces.active
    space.pin = True
    space.node_tree = host.node_tree
    region = next(r for r in area.regions if r.type == "WINDOW")
    added = []
    with bpy.context.temp_override(window=win, area=area, region=region):
        facts["add_group_poll"] = bpy.ops.phong_approx.add_group.poll()
        for kind, mid in (("PHONG", "lyon"), ("SPECULAR", "refit-2"), ("SPECULAR_VECTOR", "romanyuk"),
                          ("SPECULAR", "refit-2")):
            res, _rep = op_result(bpy.ops.phong_approx.add_group, kind=kind, method=mid)
            node = host.node_tree.nodes.active
            added.append({"kind": kind, "method": mid, "result": res, "type": node.bl_idname,
                          "tree": node.node_tree.name if node.bl_idname == "ShaderNodeGroup" else None,
                          "selected": [n.name for n in host.node_tree.nodes if n.select]})
    facts["add_group"] = added
    facts["add_group_groups"] = sorted(g.name for g in bpy.data.node_groups)
    facts["host_group_nodes"] = sorted(n.node_tree.name for n in host.node_tree.nodes if n.bl_idname == "ShaderNodeGroup")
    area.type = "PROPERTIES"

    # 3. a light shared by two objects; assign with the second one active
    ld = bpy.data.lights.new("Shared lamp", "POINT")
    ld.energy, ld.color = 1000.0, (1.0, 1.0, 1.0)
    lamps = []
    for name, loc in (("Lamp A", (-3.0, 1.0, 4.0)), ("Lamp B", (2.0, 1.0, 5.0))):
        ob = bpy.data.objects.new(name, ld)
        ob.location = loc
        scene.collection.objects.link(ob)
        lamps.append(ob)
    for ob in scene.objects:
        ob.select_set(ob is ball)
    lamps[1].select_set(True)
    bpy.context.view_layer.objects.active = lamps[1]
    facts["assign_shared"] = op_result(bpy.ops.phong_approx.assign_material, method="schlick")[0]
    mat = ball.active_material
    facts["shared_light_objects"] = [o.name if o else None for o in materials.material_lights(mat)]

    # 4. a light's colour and energy changed after assign: the drivers follow
    lamps[0].hide_render = True
    common.render_to(scene, os.path.join(a.out, "light_before.exr"))
    ld.color = (0.9, 0.5, 0.25)
    ld.energy = 2500.0
    common.render_to(scene, os.path.join(a.out, "light_after.exr"))
    facts["light_before"] = {"color": [1.0, 1.0, 1.0], "energy": 1000.0}
    facts["light_after"] = {"color": list(ld.color), "energy": ld.energy}
    facts["params"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in materials.material_params(mat).items()}

    # 5. the properties' setters write the nodes
    mat.phong_approx_phong_size = 123.5
    mat.phong_approx_heatmap_gain = 7.25
    mat.phong_approx_method = "refit-3"
    mat.phong_approx_preview = "exact"
    nt = mat.node_tree
    facts["setters"] = {
        "size_prop": mat.phong_approx_phong_size, "size_node": nt.nodes[materials.N_SIZE].outputs[0].default_value,
        "gain_prop": mat.phong_approx_heatmap_gain, "gain_node": nt.nodes[materials.N_GAIN].outputs[0].default_value,
        "method_prop": mat.phong_approx_method,
        "method_tree": nt.nodes[materials.LIGHT_NODE.format(0)].node_tree.name,
        "preview_prop": mat.phong_approx_preview, "preview_node": nt.nodes[materials.N_PREVIEW].outputs[0].default_value,
    }
    plain = bpy.data.materials.new("not ours")  # the setters leave other materials alone
    plain.phong_approx_phong_size = 50.0
    plain.phong_approx_heatmap_gain = 3.0
    facts["setters_foreign"] = {"size": plain.phong_approx_phong_size, "gain": plain.phong_approx_heatmap_gain,
                                "nodes": plain.node_tree is not None and len(plain.node_tree.nodes)}
    mat.phong_approx_preview = "approximation"

    # 6. set_method / set_preview with nothing selected: a warning, nothing changes
    for ob in scene.objects:
        ob.select_set(False)
    bpy.context.view_layer.objects.active = None
    facts["none_selected"] = {
        "set_method": op_result(bpy.ops.phong_approx.set_method, method="lyon"),
        "set_preview": op_result(bpy.ops.phong_approx.set_preview, mode="heatmap"),
        "method_after": materials.material_method(mat), "preview_after": materials.get_preview(mat),
    }

    # 7. needs_rebuild: same version, changed definition
    facts["needs_rebuild"] = {
        "same": nodes.needs_rebuild(nodes.GROUP_VERSION, "abc", "abc"),
        "same_version_other_digest": nodes.needs_rebuild(nodes.GROUP_VERSION, "abc", "abd"),
        "older": nodes.needs_rebuild(nodes.GROUP_VERSION - 1, "abc", "abc"),
        "newer": nodes.needs_rebuild(nodes.GROUP_VERSION + 1, "abc", "abd"),
        "missing": nodes.needs_rebuild(None, None, "abc"),
    }
    tree = nodes.ensure_specular_group("schlick")
    good = (len(tree.nodes), tree["phong_approx_digest"])
    tree["phong_approx_digest"] = "0" * 16  # same version, a different program
    for n in [n for n in tree.nodes if n.bl_idname == "ShaderNodeMath"]:
        tree.nodes.remove(n)
    ptr = tree.as_pointer()
    again = nodes.ensure_specular_group("schlick")
    facts["changed_definition"] = {"same_pointer": again.as_pointer() == ptr, "nodes": len(again.nodes),
                                   "digest": again["phong_approx_digest"], "good_nodes": good[0],
                                   "good_digest": good[1]}

    # 8. upgrade_groups on a ".001" copy
    base = nodes.ensure_specular_group("lyon")
    copy = base.copy()
    copy["phong_approx_version"] = 0
    copy.nodes.clear()
    before = census(nodes)
    reported = nodes.upgrade_groups()
    copy = bpy.data.node_groups[copy.name]
    facts["upgrade_copy"] = {"name": copy.name, "reported": reported,
                             "version": copy.get("phong_approx_version"), "nodes": len(copy.nodes),
                             "base_nodes": len(base.nodes), "digest": copy.get("phong_approx_digest"),
                             "base_digest": base.get("phong_approx_digest"), "census_before": before,
                             "census_after": census(nodes), "again": nodes.upgrade_groups()}
    common.write_json(os.path.join(a.out, "contracts.json"), facts)


if __name__ == "__main__":
    main()
