"""Write the breakdown's test scene: `python make_two_spheres_blend.py OUT.blend`.

Two smooth spheres under one point light, a rough one ("Rough", Principled roughness 0.5: n = 7.5)
and a glossy one ("Glossy", roughness 0.2: n = 312), in front of a flat backdrop facing the camera
("Backdrop") whose left half (x < 0) has the material "Left" and right half "Right": per-face
materials. The camera looks along +y from x = 0, level, so the backdrop's split x = 0 is the frame's
middle column line, and the object ids are by sorted name: Backdrop 1, Glossy 2, Rough 3.
"""

import sys

import bpy
from blendkit import aim, principled


def main(out):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -8.0, 0.0)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    light = bpy.data.objects.new("Key", bpy.data.lights.new("Key", "POINT"))
    light.data.energy = 800.0
    scene.collection.objects.link(light)
    light.location = (-2.0, -5.0, 3.0)
    for name, rough, colour, x in (("Rough", 0.5, (0.8, 0.3, 0.2), -1.3), ("Glossy", 0.2, (0.3, 0.5, 0.8), 1.3)):
        bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=1.0, location=(x, 0.0, 0.0))
        ob = bpy.context.object
        ob.name = name
        bpy.ops.object.shade_smooth()
        ob.data.materials.append(principled(name, colour, rough))
    me = bpy.data.meshes.new("Backdrop")
    me.from_pydata([(-6, 3, -4), (0, 3, -4), (6, 3, -4), (-6, 3, 4), (0, 3, 4), (6, 3, 4)], [],
                   [(0, 1, 4, 3), (1, 2, 5, 4)])
    me.materials.append(principled("Left", (0.6, 0.6, 0.55), 0.9))
    me.materials.append(principled("Right", (0.45, 0.5, 0.6), 0.9))
    me.polygons[0].material_index, me.polygons[1].material_index = 0, 1
    ob = bpy.data.objects.new("Backdrop", me)
    scene.collection.objects.link(ob)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
