"""Write a large "user" .blend: `python make_big_blend.py OUT.blend [SEGMENTS]`.

One smooth UV sphere of SEGMENTS × SEGMENTS/2 segments (default 640: ~410,000 triangles), a point
light and a camera: a file whose extraction and POV-Ray export take seconds where a small file's take
a fraction of one, for the tests of a batch's scheduling (a large file among small ones).
"""

import sys

import bpy
from blendkit import aim, mesh_object, principled


def main(out, segments=640):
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
    mesh_object("Big", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=segments // 2,
                                                             radius=1.0),
                material=principled("Blue", (0.1, 0.2, 0.8), 0.3))
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args[0], int(args[1]) if len(args) > 1 else 640)
