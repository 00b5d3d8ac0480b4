"""Render the per-method proof: a camera-facing plane whose pixel (i, j) carries a known
(cos γ, n) pair, fed to each method's specular group; writes <out>/<method>.exr (AOVs spec, x,
cos, n) and <out>/grid.json. The comparison with models.evaluate is done by the test (float64).
Then the same pairs fed to ONE specular set group of every method (the merged program of the
pipeline's comparison render): <out>/merged.exr with AOVs set_<method> (each method's output) and
set_x, for the test to compare with each method's own group's render.

usage: python render_specular_grid.py --out DIR [--zip ZIP] [--size 64]
Pixel column i → s = i/(W−1), cos = 1 − 1.25·s² (1 down to −0.25, dense near 1 where large n
matter); row j → r = j/(H−1), n = 2^(11·r − 1) (0.5 to 1024).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402

COS_SPAN = 1.25
N_LOG2_SPAN, N_LOG2_MIN = 11.0, -1.0


def build_scene(nodes, size, method_id):
    scene = bpy.context.scene
    common.setup_render(scene, size, size, aovs=[("spec", "VALUE"), ("x", "VALUE"), ("cos", "VALUE"), ("n", "VALUE")])
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(0.0, 0.0, 0.0))
    plane = bpy.context.active_object
    common.ortho_camera(scene, scale=2.0)
    mat = bpy.data.materials.new("grid")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    tc = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(tc.outputs["UV"], sep.inputs[0])

    def math(op, a, b=None):
        m = nt.nodes.new("ShaderNodeMath")
        m.operation = op
        for k, v in enumerate((a, b)):
            if v is None:
                continue
            if isinstance(v, bpy.types.NodeSocket):
                nt.links.new(v, m.inputs[k])
            else:
                m.inputs[k].default_value = v
        return m.outputs[0]

    # integer pixel index from the UV at the pixel centre (0.5 px margin: robust to the filter)
    i = math("FLOOR", math("MULTIPLY", sep.outputs["X"], float(size)))
    j = math("FLOOR", math("MULTIPLY", sep.outputs["Y"], float(size)))
    s = math("DIVIDE", i, float(size - 1))
    cos = math("SUBTRACT", 1.0, math("MULTIPLY", math("MULTIPLY", s, s), COS_SPAN))
    r = math("DIVIDE", j, float(size - 1))
    n = math("POWER", 2.0, math("ADD", math("MULTIPLY", r, N_LOG2_SPAN), N_LOG2_MIN))
    grp = nt.nodes.new("ShaderNodeGroup")
    grp.name = "spec"
    grp.node_tree = nodes.ensure_specular_group(method_id)
    nt.links.new(cos, grp.inputs["Cos"])
    nt.links.new(n, grp.inputs["N"])
    for name, sock in (("spec", grp.outputs["Specular"]), ("x", grp.outputs["X"]), ("cos", cos), ("n", n)):
        aov = nt.nodes.new("ShaderNodeOutputAOV")
        aov.aov_name = name
        nt.links.new(sock, aov.inputs["Value"])
    em = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(grp.outputs["Specular"], em.inputs["Color"])
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    return scene, grp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--zip")
    ap.add_argument("--size", type=int, default=64)
    a = ap.parse_args(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else None)
    os.makedirs(a.out, exist_ok=True)
    common.reset()
    if a.zip:
        pkg = common.install_addon(a.zip)
    else:
        import phong_approx as pkg
    import importlib

    nodes = importlib.import_module(pkg.__name__ + ".blender.nodes")
    models = importlib.import_module(pkg.__name__ + ".core.models")
    methods = list(models.METHODS)
    scene, grp = build_scene(nodes, a.size, methods[0])
    for mid in methods:
        grp.node_tree = nodes.ensure_specular_group(mid)
        common.render_to(scene, os.path.join(a.out, f"{mid}.exr"))
    # the merged program: one set group, each method's output its own AOV
    common.setup_render(scene, a.size, a.size, aovs=[("set_x", "VALUE")] + [(f"set_{m}", "VALUE") for m in methods])
    nt = grp.id_data
    grp.node_tree = nodes.ensure_specular_set_group(methods)
    for name, sock in [("set_x", grp.outputs["X"])] + [(f"set_{m}", grp.outputs[nodes.set_output(m)])
                                                       for m in methods]:
        aov = nt.nodes.new("ShaderNodeOutputAOV")
        aov.aov_name = name
        nt.links.new(sock, aov.inputs["Value"])
    common.render_to(scene, os.path.join(a.out, "merged.exr"))
    common.write_json(os.path.join(a.out, "grid.json"), {
        "methods": methods, "size": a.size, "cos_span": COS_SPAN,
        "n_log2_span": N_LOG2_SPAN, "n_log2_min": N_LOG2_MIN,
        "blender": bpy.app.version_string, "n_min": nodes.N_MIN,
    })


if __name__ == "__main__":
    main()
