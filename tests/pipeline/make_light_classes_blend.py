"""Write a .blend of one light class: `python make_light_classes_blend.py KIND OUT.blend`.

KIND:

* ``bright-sum``: a floor filling the frame and three spheres lit by one point light, plus four strong
  spot lights (14 kW each) aimed up, away from everything: the lights' peak colours sum to ~57
  while the image stays below ~1, so POV-Ray's bound scale is ~60 times the image's maximum.
* ``in-plane``: a tilted floor plane with a point light lying in its surface (inside the frame) and
  a key light above: N·L of the floor is rounding noise for the light in its plane.
* ``in-plane-off``: the same, the light lifted 0.5 above the floor (the control: nothing to warn of).
* ``many-points``: a floor and a sphere lit by 70 weak point lights on a ring (more sub-lights
  than Cycles' shader stack holds in one material).
"""

import math
import sys

import bpy
from blendkit import aim, mesh_object, principled


def light(scene, name, kind, energy, colour, loc, target=None, **kw):
    data = bpy.data.lights.new(name, kind)
    data.energy, data.color = energy, colour
    for k, v in kw.items():
        setattr(data, k, v)
    ob = bpy.data.objects.new(name, data)
    scene.collection.objects.link(ob)
    ob.location = loc
    if target is not None:
        aim(ob, target)
    return ob


def main(kind, out):
    import bmesh

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 320, 240
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -6.0, 5.0)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    floor = mesh_object("Floor", lambda bm: bmesh.ops.create_grid(bm, x_segments=8, y_segments=8, size=8.0),
                        smooth=False, material=principled("Floor", (0.6, 0.6, 0.6), 0.5))
    spheres = [(-1.6, 0.3, 0.8), (0.0, 0.6, 0.8), (1.6, 0.3, 0.8)]
    if kind == "bright-sum":
        light(scene, "Key", "POINT", 800.0, (1.0, 0.95, 0.9), (2.0, -3.0, 5.0))
        for k in range(4):  # stage lights for another shot: strong, and aimed at the empty sky
            light(scene, f"Stage {k}", "SPOT", 14000.0, (1.0, 1.0, 1.0), (-3.0 + 2.0 * k, 4.0, 6.0),
                  (-3.0 + 2.0 * k, 4.0, 20.0), spot_size=0.5, spot_blend=0.1)
    elif kind in ("in-plane", "in-plane-off"):
        from mathutils import Vector

        floor.rotation_euler = (0.31, -0.17, 0.43)  # tilted: its points' coordinates are not round
        bpy.context.view_layer.update()
        m = floor.matrix_world
        normal = (m.to_3x3() @ Vector((0.0, 0.0, 1.0))).normalized()
        # behind the floor's middle as the camera sees it: the floor's highlight of it faces the camera
        glow = m @ Vector((0.3, 3.0, 0.0)) + (0.0 if kind == "in-plane" else 0.5) * normal
        light(scene, "Key", "POINT", 600.0, (1.0, 1.0, 1.0), (-2.0, -3.0, 5.0))
        light(scene, "Glow", "POINT", 5000.0, (1.0, 0.6, 0.3), tuple(glow))
        floor.data.materials[0] = principled("Rough floor", (0.6, 0.6, 0.6), 0.9)  # n ≈ 1: a broad highlight
        spheres = [(-1.6, 0.8, 1.4)]
    elif kind == "many-points":
        for k in range(70):
            a = 2.0 * math.pi * k / 70
            light(scene, f"Ring {k:02d}", "POINT", 12.0, (1.0, 0.9 - 0.3 * (k % 2), 0.6 + 0.4 * (k % 3 == 0)),
                  (4.0 * math.cos(a), 4.0 * math.sin(a), 2.0 + 1.5 * math.sin(3 * a)))
        spheres = [(0.0, 0.3, 0.8)]
    else:
        raise SystemExit(f"unknown kind {kind!r}")
    for k, loc in enumerate(spheres):
        mesh_object(f"Sphere {k}", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=48, v_segments=24, radius=0.8),
                    location=loc, material=principled(f"Sphere {k}", (0.8, 0.35 + 0.2 * k, 0.3), 0.3 + 0.15 * k))
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args[0], args[1])
