"""Write one .blend of a user-file class: `python make_fidelity_blends.py KIND OUT.blend [ARG]`; KIND in KINDS.

* ``nothing``: an armature and an empty, no camera, no light (nothing renderable);
* ``nothing-camera``: the same with a camera and a point light;
* ``ball``: a plain sphere under a point light (a file that is compared, beside the others);
"""

import sys

import bpy
from blendkit import aim, mesh_object, principled


def _camera_and_light(location=(0.0, -7.0, 3.0), target=(0.0, 0.0, 0.0)):
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = location
    aim(cam, target)
    scene.camera = cam
    data = bpy.data.lights.new("Lamp", "POINT")
    data.energy = 800.0
    ob = bpy.data.objects.new("Lamp", data)
    scene.collection.objects.link(ob)
    ob.location = (-3.0, -4.0, 4.0)
    return cam


def _sphere(name, loc, colour, radius=0.8):
    import bmesh

    return mesh_object(name, lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=radius),
                       loc, material=principled(name, colour, 0.35))


def nothing(with_camera=False):
    scene = bpy.context.scene
    arm = bpy.data.objects.new("Rig", bpy.data.armatures.new("Rig"))
    scene.collection.objects.link(arm)
    empty = bpy.data.objects.new("Handle", None)
    scene.collection.objects.link(empty)
    empty.location = (1.0, 0.0, 0.5)
    if with_camera:
        _camera_and_light()


def ball():
    _camera_and_light()
    _sphere("Ball", (0.0, 0.0, 0.0), (0.8, 0.3, 0.2))


KINDS = {"nothing": nothing, "nothing-camera": lambda: nothing(with_camera=True), "ball": ball}


def main(kind, out, *args):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    s = bpy.context.scene
    s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = 160, 120, 100
    KINDS[kind](*args)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(*argv)
