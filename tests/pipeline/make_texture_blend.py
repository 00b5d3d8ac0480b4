"""Write .blend files with image textures on Base Color: `python make_texture_blend.py OUT_DIR`.

OUT_DIR/user/textured.blend: a camera facing five quads (seen whole, UVs 0..1, so every texel of a
7 × 5 image shows as a block of pixels), each with its own material:

* ``Packed``: a 7 × 5 image of 35 distinct colours, packed into the .blend, sRGB, straight to
  Base Color;
* ``Beside``: the same texels saved as ``//tex/beside.png`` next to the .blend (OUT_DIR/user/tex),
  Non-Color, through a UV Map node naming the mesh's second UV map (whose UVs are mirrored);
* ``Multiply``: the packed image through a Mix (colour) MULTIPLY, factor 0.75, with a constant colour,
  on UVs from 0.3 to 1.7 (the image repeats);
* ``Missing``: an image whose file is an absolute path on another machine;
* ``Noise``: a Noise Texture (procedural: baked to an image, ``colour_bake``);
* ``Hostile``: a Diffuse BSDF (mapped) whose Color is an image named ``"; #system("touch pwned") //``, packed.

Also OUT_DIR/checker.png (the 7 × 5 texels, 8-bit sRGB) for the tests' own decoding.
"""

import sys
from pathlib import Path

import bpy
import numpy as np
from blendkit import aim, mesh_object, node_material

W, H = 7, 5
HOSTILE = '"; #system("touch pwned") //'


def checker() -> np.ndarray:
    """(H, W, 4) float RGBA, Blender's order (bottom row first): 35 distinct colours."""
    y, x = np.mgrid[0:H, 0:W]
    r = (x + 1) / (W + 1)
    g = (y + 1) / (H + 1)
    b = ((x * 3 + y * 5) % 7 + 1) / 8.0
    return np.dstack([r, g, b, np.ones_like(r)]).astype(np.float32)


def image(name, colorspace="sRGB", save_to=None, rel=None, pack=True):
    """The checker as an image: packed, or saved to ``save_to`` and referenced as ``rel``."""
    img = bpy.data.images.new(name, W, H, alpha=False)
    img.pixels.foreach_set(checker().reshape(-1))
    if save_to is not None:
        img.filepath_raw = str(save_to)
        img.file_format = "PNG"
        img.save()
        img.source = "FILE"
        img.filepath = rel
        img.reload()
    elif pack:
        img.pack()
    img.colorspace_settings.name = colorspace
    return img


def textured(name, img, uv_map=None, mix=None, diffuse=False):
    mat, nt, out = node_material(name)
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse" if diffuse else "ShaderNodeBsdfPrincipled")
    if not diffuse:
        bsdf.inputs["Roughness"].default_value = 0.5
    socket = bsdf.inputs["Color" if diffuse else "Base Color"]
    socket.default_value = (0.2, 0.9, 0.2, 1.0)  # the flat value: nothing like the texels
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    if img == "noise":
        tex = nt.nodes.new("ShaderNodeTexNoise")
        nt.links.new(tex.outputs["Color"], socket)
        return mat
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    col = tex.outputs["Color"]
    if uv_map:
        uv = nt.nodes.new("ShaderNodeUVMap")
        uv.uv_map = uv_map
        nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
    if mix:
        m = nt.nodes.new("ShaderNodeMix")
        m.data_type, m.blend_type = "RGBA", mix
        m.inputs["Factor"].default_value = 0.75
        m.inputs[7].default_value = (0.9, 0.5, 0.3, 1.0)  # B (colour) constant
        nt.links.new(col, m.inputs[6])  # A (colour): the texture
        col = m.outputs[2]
    nt.links.new(col, socket)
    return mat


def quad(bm):
    import bmesh

    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.5)


def main(out_dir):
    out = Path(out_dir)
    user = out / "user"
    (user / "tex").mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no textured.blend1
    bpy.ops.wm.save_as_mainfile(filepath=str(user / "textured.blend"))  # so that // means user/
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 300, 200
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.type, cam.data.ortho_scale = "ORTHO", 3.6
    scene.collection.objects.link(cam)
    # off the texel grid by a fraction of a pixel: no pixel centre lies on a texel edge (a tie there
    # is float rounding, either renderer's)
    cam.location = (0.0031, 0.0047, 5.0)
    aim(cam, (0.0031, 0.0047, 0.0))
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 2.0
    scene.collection.objects.link(sun)
    sun.location = (1.0, -1.0, 4.0)
    aim(sun, (0.0, 0.0, 0.0))

    packed = image("packed-checker")
    beside = image("beside", "Non-Color", save_to=user / "tex" / "beside.png", rel="//tex/beside.png")
    missing = image("missing", pack=False)
    missing.source = "FILE"
    missing.filepath = "/nonexistent/machine/textures/missing.png"
    hostile = image(HOSTILE)
    mats = [textured("Packed", packed), textured("Beside", beside, uv_map="Mirrored"),
            textured("Multiply", packed, mix="MULTIPLY"), textured("Missing", missing),
            textured("Noise", "noise"), textured("Hostile", hostile, diffuse=True)]
    for k, mat in enumerate(mats):
        ob = mesh_object(mat.name, quad, location=(-1.1 + 1.1 * (k % 3), 0.6 - 1.2 * (k // 3), 0.0),
                         smooth=False, material=mat)
        me = ob.data
        me.uv_layers.new(name="UVMap")
        flipped = me.uv_layers.new(name="Mirrored")
        for loop in me.loops:
            co = me.vertices[loop.vertex_index].co
            # the Multiply quad's UVs run from 0.3 to 1.7: the image repeats across u = 1 and v = 1
            k_uv = (1.4, 0.3) if mat.name == "Multiply" else (1.0, 0.0)
            me.uv_layers["UVMap"].data[loop.index].uv = (k_uv[0] * (co.x + 0.5) + k_uv[1],
                                                         k_uv[0] * (co.y + 0.5) + k_uv[1])
            flipped.data[loop.index].uv = (0.5 - co.x, co.y + 0.5)
        me.uv_layers["UVMap"].active_render = True
    bpy.ops.wm.save_as_mainfile(filepath=str(user / "textured.blend"))
    img = bpy.data.images.new("checker-out", W, H, alpha=False)
    img.pixels.foreach_set(checker().reshape(-1))
    img.filepath_raw = str(out / "checker.png")
    img.file_format = "PNG"
    img.save()


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1 if "--" in sys.argv else 1])
