"""Write a .blend with procedural Base Color: `python make_procedural_blend.py OUT_DIR`.

OUT_DIR/user/procedural.blend: an orthographic camera facing, under a sun,

* ``Checker``: a quad (side 1, UVs 0..1 on its map ``UVMap``) whose Principled Base Color is a
  Checker Texture on those UVs, scale 4 (colour 1 (0.9, 0.2, 0.1), colour 2 (0.1, 0.3, 0.8)): squares
  of a quarter of the UV square, their edges on texel edges of a power-of-two bake;
* ``Gradient``: a UV sphere (its own UV map) whose Base Color is a linear Gradient Texture on
  Generated coordinates through a Color Ramp, inside a node group (``Ramp group``);
* ``NoUV``: a quad without any UV map with a Noise Texture on Base Color (baked on UVs the bake makes);
* ``Shared``: a Wave Texture on two small quads of two meshes (not baked: one image per material).
"""

import sys
from pathlib import Path

import bpy
from blendkit import aim, mesh_object, node_material

C1, C2, SCALE = (0.9, 0.2, 0.1), (0.1, 0.3, 0.8), 4.0


def quad(bm):
    import bmesh

    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.5)


def sphere(bm):
    import bmesh

    bm.loops.layers.uv.new("UVMap")
    bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=0.5, calc_uvs=True)


def principled(name):
    mat, nt, out = node_material(name)
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = 0.5
    bsdf.inputs["Base Color"].default_value = (0.2, 0.9, 0.2, 1.0)  # the flat value: nothing like the network
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    return mat, nt, bsdf


def checker():
    mat, nt, bsdf = principled("Checker")
    tex = nt.nodes.new("ShaderNodeTexChecker")
    tex.inputs["Color1"].default_value = (*C1, 1.0)
    tex.inputs["Color2"].default_value = (*C2, 1.0)
    tex.inputs["Scale"].default_value = SCALE
    coord = nt.nodes.new("ShaderNodeTexCoord")
    nt.links.new(coord.outputs["UV"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def gradient():
    group = bpy.data.node_groups.new("Ramp group", "ShaderNodeTree")
    group.interface.new_socket("Color", in_out="OUTPUT", socket_type="NodeSocketColor")
    g_out = group.nodes.new("NodeGroupOutput")
    coord = group.nodes.new("ShaderNodeTexCoord")
    grad = group.nodes.new("ShaderNodeTexGradient")
    ramp = group.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.8, 0.7, 0.1, 1.0)
    ramp.color_ramp.elements[1].color = (0.1, 0.2, 0.9, 1.0)
    group.links.new(coord.outputs["Generated"], grad.inputs["Vector"])
    group.links.new(grad.outputs["Fac"], ramp.inputs["Fac"])
    group.links.new(ramp.outputs["Color"], g_out.inputs[0])
    mat, nt, bsdf = principled("Gradient")
    node = nt.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    nt.links.new(node.outputs[0], bsdf.inputs["Base Color"])
    return mat


def noise():
    mat, nt, bsdf = principled("NoUV")
    tex = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def shared():
    mat, nt, bsdf = principled("Shared")
    tex = nt.nodes.new("ShaderNodeTexWave")
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def small_quad(bm):
    import bmesh

    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.2)


def main(out_dir):
    user = Path(out_dir) / "user"
    user.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 300, 220
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.type, cam.data.ortho_scale = "ORTHO", 3.6
    scene.collection.objects.link(cam)
    cam.location = (0.0031, 0.0047, 5.0)  # off the texel grid by a fraction of a pixel
    aim(cam, (0.0031, 0.0047, 0.0))
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 2.0
    scene.collection.objects.link(sun)
    sun.location = (1.0, -1.0, 4.0)
    aim(sun, (0.0, 0.0, 0.0))
    q = mesh_object("Checker", quad, location=(-1.1, 0.0, 0.0), smooth=False, material=checker())
    uv = q.data.uv_layers.new(name="UVMap")
    for loop in q.data.loops:
        co = q.data.vertices[loop.vertex_index].co
        uv.data[loop.index].uv = (co.x + 0.5, co.y + 0.5)
    mesh_object("Gradient", sphere, location=(0.0, 0.0, 0.0), smooth=True, material=gradient())
    mesh_object("NoUV", quad, location=(1.1, 0.0, 0.0), smooth=False, material=noise())
    wave = shared()
    for k in (0, 1):
        mesh_object(f"Shared {k}", small_quad, location=(-0.5 + k, -0.9, 0.0), smooth=False, material=wave)
    bpy.ops.wm.save_as_mainfile(filepath=str(user / "procedural.blend"))


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1 if "--" in sys.argv else 1])
