"""The full Phong group against POV-Ray's formula, and finite outputs for degenerate inputs.

usage: python scenario_shading.py --zip ZIP --out DIR [--eevee]
Scene: a smooth sphere and a back-facing plane (its normal points away from the camera), an
orthographic camera, a point light and a sun, one material built by build_material. Renders
<out>/shade_<method>.exr (Combined + AOVs P, N, specular, x) for every method, and with
--eevee the same scene in EEVEE (<out>/shade_eevee.exr). Then degenerate inputs for every
method (<out>/edge_<method>.exr): light at the shaded point, n = −3 and n = 0, zero-length sun
vector, light from behind (cos γ ≤ 0). <out>/shade.json holds the light and camera data the
test's numpy reference needs.
"""

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402

SIZE = 48
PARAMS = {"pigment": (0.7, 0.35, 0.2), "ambient": 0.1, "diffuse": 0.6, "phong": 0.9, "phong_size": 25.0}
POINT = {"location": (1.5, 1.5, 4.0), "color": (1.0, 0.9, 0.8), "energy": 1500.0}
SUN = {"rotation_euler": (0.5, 0.3, 0.0), "color": (0.6, 0.7, 1.0), "energy": 0.4}


def add_aov_taps(mat):
    """AOVs P (position) and N (normal) from Geometry, for the test's reference computation."""
    nt = mat.node_tree
    geo = nt.nodes.new("ShaderNodeNewGeometry")
    for name, sock in (("P", geo.outputs["Position"]), ("N", geo.outputs["Normal"])):
        aov = nt.nodes.new("ShaderNodeOutputAOV")
        aov.aov_name = name
        nt.links.new(sock, aov.inputs["Color"])


def edge_material(nodes, method_id):
    """Group inputs no material would give: light at the point, n ≤ 0, zero sun vector, behind."""
    mat = bpy.data.materials.get("edge") or bpy.data.materials.new("edge")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    geo = nt.nodes.new("ShaderNodeNewGeometry")
    tc = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(tc.outputs["UV"], sep.inputs[0])
    # four quadrants of the UV square: (u < .5, v < .5) …
    qu = nt.nodes.new("ShaderNodeMath")
    qu.operation = "GREATER_THAN"
    nt.links.new(sep.outputs["X"], qu.inputs[0])
    qu.inputs[1].default_value = 0.5
    qv = nt.nodes.new("ShaderNodeMath")
    qv.operation = "GREATER_THAN"
    nt.links.new(sep.outputs["Y"], qv.inputs[0])
    qv.inputs[1].default_value = 0.5
    groups = []
    for ltype, size, vec in (
        (0.0, -3.0, None),               # point light at the shaded point, n < 0
        (1.0, 0.0, (0.0, 0.0, 0.0)),     # zero-length sun vector, n = 0
        (1.0, 40.0, (0.0, 0.0, -1.0)),   # sun from behind the surface: cos γ ≤ 0, N·L ≤ 0
        (0.0, 1e6, (0.3, -0.2, 0.05)),   # point light just above the surface, huge n
    ):
        g = nt.nodes.new("ShaderNodeGroup")
        g.node_tree = nodes.ensure_phong_group(method_id)
        g.inputs["Light Type"].default_value = ltype
        g.inputs["Phong Size"].default_value = size
        if vec is None:
            nt.links.new(geo.outputs["Position"], g.inputs["Light Vector"])
        else:
            g.inputs["Light Vector"].default_value = vec
        groups.append(g)

    def mix(f, a, b):
        m = nt.nodes.new("ShaderNodeMix")
        m.data_type = "RGBA"
        nt.links.new(f, m.inputs["Factor"])
        nt.links.new(a, next(s for s in m.inputs if s.identifier == "A_Color"))
        nt.links.new(b, next(s for s in m.inputs if s.identifier == "B_Color"))
        return next(s for s in m.outputs if s.identifier == "Result_Color")

    col = mix(qv.outputs[0], mix(qu.outputs[0], groups[0].outputs["Color"], groups[1].outputs["Color"]),
              mix(qu.outputs[0], groups[2].outputs["Color"], groups[3].outputs["Color"]))
    xs = [g.outputs["X"] for g in groups]
    em = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(col, em.inputs["Color"])
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    # the X of every quadrant as colour AOVs (R = X) and the specular colour of each
    for k, (x, g) in enumerate(zip(xs, groups, strict=True)):
        aov = nt.nodes.new("ShaderNodeOutputAOV")
        aov.aov_name = f"x{k}"
        nt.links.new(x, aov.inputs["Value"])
        aov = nt.nodes.new("ShaderNodeOutputAOV")
        aov.aov_name = f"s{k}"
        nt.links.new(g.outputs["Specular"], aov.inputs["Color"])
    return mat


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--zip", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--eevee", action="store_true")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    common.reset()
    pkg = common.install_addon(a.zip)
    import importlib

    materials = importlib.import_module(pkg.__name__ + ".blender.materials")
    nodes = importlib.import_module(pkg.__name__ + ".blender.nodes")
    scene = bpy.context.scene
    aovs = [("specular", "COLOR"), ("x", "VALUE"), ("P", "COLOR"), ("N", "COLOR")]
    aovs += [(f"x{k}", "VALUE") for k in range(4)] + [(f"s{k}", "COLOR") for k in range(4)]
    common.setup_render(scene, SIZE, SIZE, aovs=aovs)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=1.0, location=(-1.1, 0.0, 0.0))
    sphere = bpy.context.active_object
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_plane_add(size=1.8, location=(1.3, 0.0, 0.0), rotation=(math.pi, 0.0, 0.0))
    plane = bpy.context.active_object
    common.ortho_camera(scene, scale=4.8)
    pd = bpy.data.lights.new("Point", "POINT")
    pd.color, pd.energy = POINT["color"], POINT["energy"]
    po = bpy.data.objects.new("Point", pd)
    po.location = POINT["location"]
    sd = bpy.data.lights.new("Sun", "SUN")
    sd.color, sd.energy = SUN["color"], SUN["energy"]
    so = bpy.data.objects.new("Sun", sd)
    so.rotation_euler = SUN["rotation_euler"]
    ao = bpy.data.objects.new("Empty", None)  # not a light: skipped with a warning
    for ob in (po, so, ao):
        scene.collection.objects.link(ob)
    warnings = []
    mat = materials.build_material("shade", "schlick", PARAMS["pigment"], PARAMS["ambient"], PARAMS["diffuse"],
                                   PARAMS["phong"], PARAMS["phong_size"], [po, ao, so], warn=warnings.append)
    add_aov_taps(mat)
    sphere.data.materials.append(mat)
    plane.data.materials.append(mat)
    shaded = list(importlib.import_module(pkg.__name__ + ".core.models").METHODS)
    for mid in shaded:
        materials.set_method(mat, mid)
        common.render_to(scene, os.path.join(a.out, f"shade_{mid}.exr"))
    materials.set_method(mat, "exact")  # EEVEE is compared with Cycles' exact render
    if a.eevee:
        scene.render.engine = common.engine_eevee()
        scene.eevee.taa_render_samples = 1
        scene.render.filter_size = 0.0
        common.render_to(scene, os.path.join(a.out, "shade_eevee.exr"))
        scene.render.engine = "CYCLES"
    methods = list(importlib.import_module(pkg.__name__ + ".core.models").METHODS)
    for mid in methods:
        edge = edge_material(nodes, mid)
        for ob in (sphere, plane):
            ob.data.materials[0] = edge
        common.render_to(scene, os.path.join(a.out, f"edge_{mid}.exr"))
    common.write_json(os.path.join(a.out, "shade.json"), {
        "params": PARAMS, "point": POINT, "sun": SUN, "shaded": shaded, "methods": methods,
        "warnings": warnings, "camera_dir": [0.0, 0.0, -1.0], "eevee": a.eevee,
        "light_names": [o.name for o in materials.material_lights(mat)],
    })


if __name__ == "__main__":
    main()
