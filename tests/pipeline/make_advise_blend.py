"""Write the advisor's test scene: `python make_advise_blend.py OUT.blend`.

Two smooth spheres under one point light, seen from the front: "Rough" (Principled roughness 0.5:
n = 7.5) and "Glossy" (roughness 0.2: n = 312), each with its highlight in view, and far behind
them a tiny sphere "Speck" (roughness 0.35) covering a few pixels only (too small to judge).
Nothing else: the rest of the frame is background.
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
    light.location = (0.0, -6.0, 1.5)
    for name, rough, colour, loc, radius in (("Rough", 0.5, (0.8, 0.3, 0.2), (-1.3, 0.0, 0.0), 1.0),
                                             ("Glossy", 0.2, (0.3, 0.5, 0.8), (1.3, 0.0, 0.0), 1.0),
                                             ("Speck", 0.35, (0.7, 0.7, 0.2), (0.0, 6.0, -1.5), 0.25)):
        bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=radius, location=loc)
        ob = bpy.context.object
        ob.name = name
        bpy.ops.object.shade_smooth()
        ob.data.materials.append(principled(name, colour, rough))
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
