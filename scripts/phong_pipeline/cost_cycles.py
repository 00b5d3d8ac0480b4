"""The Cycles part of `phong-approx cost`, run in a child Python that imports bpy.

usage: python -m phong_pipeline.cost_cycles --methods ID ... --size PX --lights L --repeats R

A camera-filling plane whose material evaluates the add-on's specular group (``Phong Approx
Specular: <id>``, one node per op of the method's program) once per "light": L cosines made from the
UV (two math nodes each, so Cycles cannot fold them into constants), n from the UV too (1 to 1000),
the L results summed into an Emission. The *baseline* material is the same without the groups (it
sums the cosines). Cycles CPU, 1 sample, no bounces. Every variant is rendered once to warm up,
then the repeats go round-robin over the variants so that drift on a shared machine hits all
alike. Prints JSON: ``{"blender", "size", "lights", "repeats", "times": {variant: [s, ...]}}``
with the variants ``"baseline"`` and each method id.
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


def _material(name: str, lights: int, group_tree):
    """The shading-heavy material; ``group_tree`` None gives the baseline. Returns (material, groups)."""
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
        if group_tree is not None:
            g = nt.nodes.new("ShaderNodeGroup")
            g.node_tree = group_tree
            nt.links.new(cos, g.inputs["Cos"])
            nt.links.new(n, g.inputs["N"])
            groups.append(g)
            val = g.outputs["Specular"]
        else:
            val = _math(nt, "MULTIPLY", cos, n)  # the inputs used as the groups use them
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
    base, _ = _material("baseline", lights, None)
    mat, groups = _material("method", lights, nodes.ensure_specular_group(methods[0]))
    plane.data.materials.append(base)

    def render(variant: str) -> float:
        if variant == "baseline":
            plane.material_slots[0].material = base
        else:
            plane.material_slots[0].material = mat
            tree = nodes.ensure_specular_group(variant)
            for g in groups:
                g.node_tree = tree
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=False)
        return time.perf_counter() - t0

    variants = ["baseline", *methods]
    for v in variants:
        render(v)  # warm-up: kernels and the variant's shader
    times = {v: [] for v in variants}
    for _ in range(repeats):
        for v in variants:
            times[v].append(render(v))
    return {"blender": bpy.app.version_string, "size": size, "lights": lights, "repeats": repeats, "times": times}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="phong_pipeline.cost_cycles")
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
