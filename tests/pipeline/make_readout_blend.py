"""Write the readout's test scene: `python make_readout_blend.py OUT.blend`.

A smooth sphere "Ball" (material "Red") at the origin standing over a flat square "Floor" (material
"Wood", 10 × 10 at z = −1) under one point light, seen from (0, −7, 1.2) aimed at the origin with the
default 50 mm lens: the frame's centre shows the ball, its bottom centre the floor (23° below the
horizon, 5 units away), its top corners nothing (above the horizon). Object and material names
differ, so a readout naming one for the other is seen.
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
    cam.location = (0.0, -7.0, 1.2)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    light = bpy.data.objects.new("Key", bpy.data.lights.new("Key", "POINT"))
    light.data.energy = 700.0
    scene.collection.objects.link(light)
    light.location = (-2.0, -4.0, 4.0)
    mesh_object("Ball", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=48, v_segments=24, radius=1.0),
                material=principled("Red", (0.8, 0.2, 0.15), 0.4))
    mesh_object("Floor", lambda bm: bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=5.0),
                location=(0.0, 0.0, -1.0), smooth=False, material=principled("Wood", (0.5, 0.35, 0.2), 0.8))
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
