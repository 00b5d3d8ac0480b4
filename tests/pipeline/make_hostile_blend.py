"""`python make_hostile_blend.py KIND OUT.blend`: a small hostile .blend (a sphere, a camera, a light).

* ``tall``: framed 4 × 65536 pixels (at 320 px wide that is 320 × 5,242,880 pixels);
* ``markup``: object, material, light and camera names that are rich console markup (``[/b]``,
  ``[bold red]``, ``[link=…]``);
* ``external FONT IMAGE``: a text object whose font is FONT (an absolute path, outside the file's
  folder), an image texture at IMAGE (absolute) and one at ``//../up.png`` (climbing out).
"""

import sys

import bpy
from blendkit import aim, principled

MARKUP = "[/b][bold red]x[/bold red][link=file:///etc/passwd]y[/link]"


def main(kind, out):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 64, 48, 100
    if kind == "tall":
        scene.render.resolution_x, scene.render.resolution_y = 4, 65536
    name = MARKUP if kind == "markup" else kind
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8)
    ob = bpy.context.object
    ob.name = name
    ob.data.materials.append(principled(name, (0.8, 0.3, 0.2)))
    light = bpy.data.objects.new(name + " light", bpy.data.lights.new(name, "POINT"))
    light.location = (3.0, -3.0, 4.0)
    scene.collection.objects.link(light)
    cam = bpy.data.objects.new(name + " camera", bpy.data.cameras.new(name))
    cam.location = (0.0, -6.0, 1.0)
    aim(cam, (0.0, 0.0, 0.0))
    scene.collection.objects.link(cam)
    scene.camera = cam
    if kind == "external":
        font, image = sys.argv[3], sys.argv[4]
        curve = bpy.data.curves.new("Label", "FONT")
        curve.body = "Phong"
        curve.font = bpy.data.fonts.load(font)
        text = bpy.data.objects.new("Label", curve)
        text.location = (-1.0, -1.5, 0.0)
        scene.collection.objects.link(text)
        for name, path in (("secret", image), ("up", "//../up.png")):
            img = bpy.data.images.new(name, 4, 4)
            img.source, img.filepath = "FILE", path
            img.use_fake_user = True
        # the outside image is the label's base colour: rendering the file reads it, when allowed
        mat = bpy.data.materials.new("Label paint")
        mat.use_nodes = True
        tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
        tex.image = bpy.data.images["secret"]
        bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
        mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
        curve.materials.append(mat)
    bpy.ops.wm.save_as_mainfile(filepath=out, relative_remap=False)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
