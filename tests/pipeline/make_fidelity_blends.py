"""Write one .blend of a user-file class: `python make_fidelity_blends.py KIND OUT.blend [ARG]`; KIND in KINDS.

* ``nothing``: an armature and an empty, no camera, no light (nothing renderable);
* ``nothing-camera``: the same with a camera and a point light;
* ``ball``: a plain sphere under a point light (a file that is compared, beside the others);
* ``fluid-liquid`` and ``fluid-smoke`` (ARG: the cache folder, an absolute path): an unbaked Mantaflow
  domain (a box, liquid or gas) around a flow sphere, beside a ball on a floor. Written with
  ``bpy.data.libraries.write``: saving the file the usual way would evaluate (run) the simulation.
"""

import os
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


def fluid(kind, cache):
    import bmesh

    _camera_and_light(location=(0.0, -9.0, 4.0))
    _sphere("Ball", (-2.2, 0.0, 0.0), (0.8, 0.3, 0.2))
    floor = mesh_object("Floor", lambda bm: bmesh.ops.create_grid(bm, x_segments=2, y_segments=2, size=4.0),
                        (0.0, 0.0, -0.8), smooth=False, material=principled("Floor", (0.6, 0.6, 0.6), 0.5))
    floor.name = "Floor"
    dom = mesh_object("Domain", lambda bm: bmesh.ops.create_cube(bm, size=2.4), (1.2, 0.0, 0.4), smooth=False,
                      material=principled("Water", (0.2, 0.4, 0.9), 0.1))
    m = dom.modifiers.new("Fluid", "FLUID")
    m.show_viewport = m.show_render = False  # nothing evaluates it while this script builds the file
    m.fluid_type = "DOMAIN"
    m.domain_settings.domain_type = "LIQUID" if kind == "liquid" else "GAS"
    m.domain_settings.resolution_max = 16
    m.domain_settings.cache_directory = cache
    flow = _sphere("Flow", (1.2, 0.0, 0.6), (0.9, 0.9, 0.2), radius=0.4)
    f = flow.modifiers.new("Fluid", "FLUID")
    f.show_viewport = f.show_render = False
    f.fluid_type = "FLOW"
    f.flow_settings.flow_type = "LIQUID" if kind == "liquid" else "SMOKE"
    f.flow_settings.flow_behavior = "INFLOW"
    for mod in (m, f):
        mod.show_viewport = mod.show_render = True


WRITE_ONLY = {"fluid-liquid", "fluid-smoke"}  # saved without an evaluation (libraries.write)
KINDS = {"fluid-liquid": lambda cache: fluid("liquid", cache), "fluid-smoke": lambda cache: fluid("smoke", cache),
         "nothing": nothing, "nothing-camera": lambda: nothing(with_camera=True), "ball": ball}


def main(kind, out, *args):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    s = bpy.context.scene
    s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = 160, 120, 100
    KINDS[kind](*args)
    if kind in WRITE_ONLY:
        bpy.data.libraries.write(out, {s}, fake_user=False, compress=False)
        sys.stdout.flush()
        os._exit(0)  # no exit handlers: a solver Blender made would abort while freed
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(*argv)
