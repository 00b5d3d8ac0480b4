"""`python tampered_groups_check.py OUT_DIR BLEND_DIR`: a file shipping the pipeline's own groups and
world under their names, tampered; prints one JSON line.

The tampered copy of the spheres scene holds the comparison's groups exactly as the pipeline builds
them (names, digests, versions), except that the specular set group (the methods' merged program)
and "Phong Approx Specular: exact" scale exact's highlight by 1.5, and a world "Phong Approx black" that emits white. It is rendered with `exact` and
`schlick` three ways: the clean file, the tampered file, and (the positive control) the tampered
file with ``render_contract.rename_aside_own_names`` switched off (the behaviour before the guard).
Reports, per method and pass, the largest difference to the clean render, and the brightest value
of the Combined pass's top row (background: what Compare with POV-Ray shows) in each case.
"""

import json
import sys
from pathlib import Path

import bpy
import numpy as np
from phong_approx.blender import comparison, nodes, render_contract
from phong_pipeline.compare import metrics
from phong_pipeline.workers import blender as render_blender
from phong_pipeline.workers import scenes

out, blend_dir = Path(sys.argv[1]), Path(sys.argv[2])
METHODS = ["exact", "schlick"]
clean = scenes.ensure_scene_blend("spheres", blend_dir)

bpy.ops.wm.open_mainfile(filepath=str(clean), load_ui=False)
comparison.ensure_compare_group(METHODS, 1)
comparison.ensure_light_terms_group()
# the group the comparison runs (the merged program) and the artist material's own group
for spec, socket in ((nodes.ensure_specular_set_group(METHODS), nodes.set_output("exact")),
                     (bpy.data.node_groups[nodes.specular_group_name("exact")], "Specular")):
    gout = next(n for n in spec.nodes if n.type == "GROUP_OUTPUT")
    link = next(lk for lk in spec.links if lk.to_node == gout and lk.to_socket.name == socket)
    scale = spec.nodes.new("ShaderNodeMath")
    scale.operation = "MULTIPLY"
    scale.inputs[1].default_value = 1.5
    spec.links.new(link.from_socket, scale.inputs[0])
    spec.links.new(scale.outputs[0], gout.inputs[socket])
for g in bpy.data.node_groups:
    g.use_fake_user = True
world = bpy.data.worlds.new(render_contract.BLACK_WORLD)
world.use_nodes = True
wt = world.node_tree
wt.nodes.clear()
em, wout = wt.nodes.new("ShaderNodeEmission"), wt.nodes.new("ShaderNodeOutputWorld")
em.inputs["Strength"].default_value = 1.0
wt.links.new(em.outputs[0], wout.inputs["Surface"])
world.use_fake_user = True
tampered = out / "tampered.blend"
bpy.ops.wm.save_as_mainfile(filepath=str(tampered), check_existing=False, copy=True)


def render(tag, blend):
    job = {"blend": str(blend), "methods": METHODS, "width": 40, "height": 24, "out_dir": str(out / tag)}
    res = render_blender.render_batch([job])
    assert all(r["ok"] for r in res), [r["message"] for r in res]


def compare(tag):
    worst = {}
    for m in METHODS:
        for p in ("beauty", "specular"):
            a = metrics.read_image(out / tag / m / f"{p}.exr").astype(np.float64)
            b = metrics.read_image(out / "clean" / m / f"{p}.exr").astype(np.float64)
            worst[f"{m}/{p}"] = float(np.abs(a - b).max())
    return worst


def combined_background(tag, blend):
    """The largest value of the Combined pass (what Compare with POV-Ray shows) on the background."""
    scene, _w, _m = render_contract.open_and_prepare(str(blend), ["exact"])
    render_contract.apply_render_settings(scene, 40, 24)
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.filepath = str(out / f"{tag}_combined.exr")
    bpy.ops.render.render(write_still=True)
    img = metrics.read_image(out / f"{tag}_combined.exr").astype(np.float64)[..., :3]
    return float(img[0].max())  # the top row: sky above the spheres


render("clean", clean)
render("tampered", tampered)
bg = {"clean": combined_background("clean", clean), "tampered": combined_background("tampered", tampered)}
guard = render_contract.rename_aside_own_names
render_contract.rename_aside_own_names = lambda: []
render("control", tampered)
bg["control"] = combined_background("control", tampered)
render_contract.rename_aside_own_names = guard
bpy.ops.wm.open_mainfile(filepath=str(tampered), load_ui=False)
moved = guard()
print(json.dumps({"tampered": compare("tampered"), "control": compare("control"), "moved": sorted(moved),
                  "combined_background": bg}))
