"""The Cycles part of `phong-approx cost`, run in a child Python that imports bpy.

usage: python -m phong_pipeline.bench.cost_cycles --methods ID ... --size PX --lights L --repeats R

A camera-filling plane whose material evaluates the add-on's specular group (``Phong Approx
Specular: <id>``, one node per op of the method's program) once per "light": L cosines made from the
UV (two math nodes each, so Cycles cannot fold them into constants), n from the UV too (1 to 1000),
the L results summed into an Emission. The *baseline* material is the same without the groups (it
evaluates a one-node group instead). Cycles CPU, 1 sample, no bounces. Every variant is rendered once to warm up,
then the repeats go round-robin over the variants so that drift on a shared machine hits all
alike. Each render's CPU time (all of Blender's threads, ``time.process_time``) is recorded beside
its wall time: on a machine shared with other work, CPU time is what the render itself consumed.
Prints JSON: ``{"blender", "size", "lights", "repeats", "cpu": {variant: [s, ...]}, "wall": {...}}``
with the variants ``"baseline"`` (a one-node group: Cos·N) and each method id.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _math(nt, op, a, b=None, c=None):
    import bpy

    m = nt.nodes.new("ShaderNodeMath")
    m.operation = op
    for k, v in enumerate((a, b, c)):
        if v is None:
            continue
        if isinstance(v, bpy.types.NodeSocket):
            nt.links.new(v, m.inputs[k])
        else:
            m.inputs[k].default_value = v
    return m.outputs[0]


def _baseline_group():
    """The harness's stand-in for a method: Cos, N -> Specular = Cos * N (one node)."""
    import bpy

    tree = bpy.data.node_groups.new("cost baseline", "ShaderNodeTree")
    tree.interface.new_socket("Cos", in_out="INPUT", socket_type="NodeSocketFloat")
    tree.interface.new_socket("N", in_out="INPUT", socket_type="NodeSocketFloat")
    tree.interface.new_socket("Specular", in_out="OUTPUT", socket_type="NodeSocketFloat")
    gi, go = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    tree.links.new(_math(tree, "MULTIPLY", gi.outputs["Cos"], gi.outputs["N"]), go.inputs["Specular"])
    return tree


def _material(name: str, lights: int, group_tree):
    """The shading-heavy material, one group node per light. Returns (material, group nodes)."""
    import bpy

    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    tc = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(tc.outputs["UV"], sep.inputs[0])
    u, v = sep.outputs["X"], sep.outputs["Y"]
    n = _math(nt, "POWER", 2.0, _math(nt, "MULTIPLY", v, 9.9658))  # n = 2^(v·log2 1000): 1 … 1000
    acc, groups = None, []
    for k in range(lights):
        a, b = 0.05 + 0.5 * k / max(lights - 1, 1), 0.55 - 0.5 * k / max(lights - 1, 1)
        cos = _math(nt, "MULTIPLY_ADD", u, -a, _math(nt, "MULTIPLY_ADD", v, -b, 1.0))  # 1 − a·u − b·v
        g = nt.nodes.new("ShaderNodeGroup")
        g.node_tree = group_tree
        nt.links.new(cos, g.inputs["Cos"])
        nt.links.new(n, g.inputs["N"])
        groups.append(g)
        val = g.outputs["Specular"]
        acc = val if acc is None else _math(nt, "ADD", acc, val)
    em = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(acc, em.inputs["Strength"])
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    return mat, groups


def _scene(size: int):
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = 1
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.max_bounces = 0
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.world = bpy.data.worlds.new("black")
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(0.0, 0.0, 0.0))
    plane = bpy.context.active_object
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.0
    cam.location = (0.0, 0.0, 5.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    return scene, plane


def measure(methods, size: int, lights: int, repeats: int) -> dict:
    import bpy
    from phong_approx.blender import nodes

    scene, plane = _scene(size)
    trees = {"baseline": _baseline_group()}
    trees.update({m: nodes.ensure_specular_group(m) for m in methods})
    mat, groups = _material("cost", lights, trees["baseline"])
    plane.data.materials.append(mat)

    def render(variant: str) -> tuple[float, float]:
        for g in groups:  # every variant is a swap of the same group nodes' tree: the same sync work
            g.node_tree = trees[variant]
        w0, c0 = time.perf_counter(), time.process_time()
        bpy.ops.render.render(write_still=False)
        return time.process_time() - c0, time.perf_counter() - w0

    variants = list(trees)
    for v in variants:
        render(v)  # warm-up: kernels and the variant's shader
    cpu = {v: [] for v in variants}
    wall = {v: [] for v in variants}
    for _ in range(repeats):
        for v in variants:
            c, w = render(v)
            cpu[v].append(c)
            wall[v].append(w)
    return {"blender": bpy.app.version_string, "size": size, "lights": lights, "repeats": repeats,
            "cpu": cpu, "wall": wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="phong_pipeline.bench.cost_cycles")
    ap.add_argument("--methods", nargs="+", required=True)
    ap.add_argument("--size", type=int, required=True)
    ap.add_argument("--lights", type=int, required=True)
    ap.add_argument("--repeats", type=int, required=True)
    a = ap.parse_args(argv)
    res = measure(a.methods, a.size, a.lights, a.repeats)
    sys.stdout.write("\nCOST_CYCLES_JSON " + json.dumps(res) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
