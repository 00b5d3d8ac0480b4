"""Write the smallest useful "user" .blend: `python make_tiny_blend.py OUT.blend`.

One smooth sphere with a Principled material, one point light and a camera: a file that renders in
a fraction of a second at a small size, for tests of batches (many files) rather than of shading.
"""

import sys

import bpy
from blendkit import aim, mesh_object, principled


def main(out):
    import bmesh  # after bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -5.0, 1.5)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    data = bpy.data.lights.new("Point", "POINT")
    data.energy = 500.0
    light = bpy.data.objects.new("Point", data)
    scene.collection.objects.link(light)
    light.location = (-2.0, -3.0, 3.0)
    mesh_object("Sphere", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=24, v_segments=12, radius=1.0),
                material=principled("Red", (0.8, 0.2, 0.1), 0.3))
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
