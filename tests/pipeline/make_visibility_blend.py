"""Write a .blend of holdouts and ray-visibility flags (issue 18, item 8): `python make_visibility_blend.py OUT.blend`.

A floor and a back wall, and in front of them (seen by a perspective camera):

* "Hole": a sphere that is a holdout (``is_holdout``), partly in front of the wall and "Back ball";
* "Held box": a box in the collection "Held", a holdout in the view layer;
* "Ghost": a sphere not visible to camera rays (``visible_camera`` off), in front of "Back ball";
* "Only indirect": a sphere in the collection "Indirect", *Indirect Only* in the view layer;
* "No rays": a sphere with every other ray-visibility flag off (shadow, diffuse, glossy,
  transmission, volume scatter), lit as the others.
"""

import sys

import bpy
from blendkit import aim, mesh_object, principled


def _sphere(name, loc, colour, radius=0.6, collection=None):
    import bmesh

    return mesh_object(name, lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=radius),
                       loc, material=principled(name, colour, 0.35), collection=collection)


def _box(name, loc, colour, size, collection=None):
    import bmesh

    return mesh_object(name, lambda bm: bmesh.ops.create_cube(bm, size=1.0), loc, smooth=False,
                       material=principled(name, colour, 0.5), collection=collection).scale.__setitem__(
        slice(0, 3), size)


def main(out):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 160, 100
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -7.0, 2.0)
    aim(cam, (0.0, 0.0, 0.6))
    scene.camera = cam
    li = bpy.data.lights.new("Lamp", "POINT")
    li.energy = 900.0
    lamp = bpy.data.objects.new("Lamp", li)
    scene.collection.objects.link(lamp)
    lamp.location = (-3.0, -4.0, 4.0)
    _box("Floor", (0.0, 0.0, -0.05), (0.6, 0.6, 0.6), (8.0, 8.0, 0.1))
    _box("Wall", (0.0, 2.5, 1.5), (0.5, 0.6, 0.7), (8.0, 0.1, 3.0))
    _sphere("Back ball", (0.6, 1.2, 0.7), (0.8, 0.3, 0.2), 0.7)
    _sphere("Hole", (1.3, 0.0, 0.9), (0.2, 0.7, 0.3), 0.6).is_holdout = True
    held = bpy.data.collections.new("Held")
    scene.collection.children.link(held)
    _box("Held box", (-1.8, 0.5, 0.5), (0.3, 0.3, 0.8), (0.9, 0.9, 0.9), collection=held)
    bpy.context.view_layer.layer_collection.children["Held"].holdout = True
    _sphere("Ghost", (0.3, -1.0, 0.8), (0.8, 0.8, 0.2), 0.5).visible_camera = False
    indirect = bpy.data.collections.new("Indirect")
    scene.collection.children.link(indirect)
    _sphere("Only indirect", (-0.3, -2.0, 1.4), (0.9, 0.9, 0.9), 0.5, collection=indirect)
    bpy.context.view_layer.layer_collection.children["Indirect"].indirect_only = True
    no_rays = _sphere("No rays", (-0.6, -1.5, 0.5), (0.6, 0.2, 0.7), 0.45)
    for flag in ("visible_shadow", "visible_diffuse", "visible_glossy", "visible_transmission",
                 "visible_volume_scatter"):
        setattr(no_rays, flag, False)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(*args)
