"""Write a .blend lit by spot and area lights only: `python make_area_spot_blend.py OUT.blend`.

A floor and three spheres under a spot light (cone 50°, blend 0.3: its edge and blend cross the
floor), a rectangular area light (2 × 1, tilted) and a disk area light (seen edge-on by part of the
floor: its cosine emission and its back side both show). No point or sun light, so the automatic
key light must not be added.
"""

import sys

import bpy
from blendkit import aim, mesh_object, principled


def main(out):
    import bmesh

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 320, 200
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -8.0, 4.5)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam

    def light(name, kind, energy, colour, loc, target, **kw):
        data = bpy.data.lights.new(name, kind)
        data.energy, data.color = energy, colour
        for k, v in kw.items():
            setattr(data, k, v)
        ob = bpy.data.objects.new(name, data)
        scene.collection.objects.link(ob)
        ob.location = loc
        aim(ob, target)
        return ob

    light("Spot", "SPOT", 900.0, (1.0, 0.85, 0.6), (1.0, -1.0, 4.0), (0.5, 0.5, 0.0),
          spot_size=0.87, spot_blend=0.3)
    light("Panel", "AREA", 700.0, (0.6, 0.8, 1.0), (-3.0, -2.0, 2.5), (0.0, 0.0, 0.0),
          shape="RECTANGLE", size=2.0, size_y=1.0)
    light("Disk", "AREA", 500.0, (1.0, 0.5, 0.7), (3.5, 1.0, 0.6), (0.0, 1.5, 0.6), shape="DISK", size=1.5)
    floor = mesh_object("Floor", lambda bm: bmesh.ops.create_grid(bm, x_segments=40, y_segments=40, size=5.0),
                        smooth=False, material=principled("Floor", (0.7, 0.7, 0.7), 0.5))
    floor.location.z = -1.0
    for k, (rough, colour) in enumerate(((0.25, (0.8, 0.3, 0.2)), (0.4, (0.3, 0.7, 0.3)), (0.6, (0.3, 0.4, 0.8)))):
        mesh_object(f"Sphere {k}", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=48, v_segments=24, radius=0.9),
                    location=(-2.2 + 2.2 * k, 0.5, 0.0), material=principled(f"Rough {rough}", colour, rough))
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
