"""Write a .blend with a panoramic camera (issue 18, item 3): `python make_pano_blend.py KIND OUT.blend`.

* ``equirect``: an equirectangular camera at (0.3, -0.2, 0.1), turned (its view along world +X
  tilted down a little), with a range off-centre in both directions (latitude −50°..75°, longitude
  −140°..165°, shift_x 0.04) on a 2:1 frame; objects all round it: ahead, left, right, above (near
  the top of the range), below, and one behind it that the range's edge cuts through; clip_end 3.8
  cuts them all, "Behind left" away (a panorama clips by the distance along each ray);
* ``equirect-full``: the same scene, the full sphere (−90°..90°, −180°..180°), no shift, clip_end 100;
* ``fisheye``: the same scene seen by a 360° fisheye (equisolid) camera named "Fish eye";
  ``equidistant``, ``polynomial`` (Blender's default coefficients), ``mirrorball``, ``cubeface``,
  ``cylindrical``: by Cycles' other panoramas (POV-Ray's mesh camera, core.mesh_camera);
* ``custom``: by a custom (OSL) camera named "Custom", which the export cannot match.
"""

import math
import sys

import bpy
from blendkit import mesh_object, principled

OBJECTS = [  # name, direction from the camera (azimuth°, elevation°) in the camera's frame, distance, colour
    ("Ahead", (0, 5), 5.0, (0.8, 0.3, 0.2)),
    ("Left", (70, -10), 4.0, (0.2, 0.7, 0.3)),
    ("Right", (-80, 15), 4.5, (0.3, 0.3, 0.8)),
    ("Above", (30, 68), 4.0, (0.8, 0.7, 0.2)),
    ("Below", (-30, -40), 3.5, (0.6, 0.2, 0.7)),
    ("Behind", (178, 0), 5.0, (0.2, 0.6, 0.7)),
    ("Behind left", (150, 20), 6.0, (0.9, 0.5, 0.4)),
]


OTHERS = {"fisheye": "FISHEYE_EQUISOLID", "equidistant": "FISHEYE_EQUIDISTANT", "polynomial": "FISHEYE_LENS_POLYNOMIAL",
          "mirrorball": "MIRRORBALL", "cubeface": "EQUIANGULAR_CUBEMAP_FACE", "cylindrical": "CENTRAL_CYLINDRICAL"}


def _sphere(name, loc, colour, radius):
    import bmesh

    return mesh_object(name, lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=radius),
                       loc, material=principled(name, colour, 0.35))


def main(kind, out):
    from mathutils import Euler, Matrix, Vector

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 200, 100
    cam_data = bpy.data.cameras.new({"fisheye": "Fish eye", "custom": "Custom"}.get(kind, "Pano"))
    cam = bpy.data.objects.new(cam_data.name, cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location = (0.3, -0.2, 0.1)
    # looking along world +X (Blender's camera looks down its −Z), tilted down 10° and rolled 5°
    cam.rotation_euler = Euler((math.radians(80), math.radians(5), math.radians(-90)), "XYZ")
    cam_data.type = "PANO"
    # the far end of the clip range cuts them all, "Behind left" away (a sphere about the camera)
    cam_data.clip_start, cam_data.clip_end = 0.05, 100.0 if kind == "equirect-full" else 3.8
    if kind in OTHERS:
        cam_data.panorama_type = OTHERS[kind]
        if kind == "fisheye":
            cam_data.fisheye_fov = 2 * math.pi
        elif kind == "equidistant":
            cam_data.fisheye_fov = math.radians(250)
    elif kind == "custom":
        cam_data.type = "CUSTOM"
    else:
        cam_data.panorama_type = "EQUIRECTANGULAR"
        if kind == "equirect":
            cam_data.latitude_min, cam_data.latitude_max = math.radians(-50), math.radians(75)
            cam_data.longitude_min, cam_data.longitude_max = math.radians(-140), math.radians(165)
            cam_data.shift_x = 0.04
    bpy.context.view_layer.update()
    m = Matrix(cam.matrix_world)
    fwd, right, up = -m.col[2].xyz, m.col[0].xyz, m.col[1].xyz
    for name, (az, el), dist, colour in OBJECTS:
        a, e = math.radians(az), math.radians(el)
        # azimuth positive to the left (from the view direction towards −right)
        d = math.cos(e) * (math.cos(a) * fwd - math.sin(a) * right) + math.sin(e) * up
        _sphere(name, Vector(cam.location) + dist * d, colour, 0.3 * dist)
    for loc in ((2.0, 3.0, 4.0), (-3.0, -2.0, 2.0)):
        li = bpy.data.lights.new(f"Lamp {loc[0]:g}", "POINT")
        li.energy = 900.0
        ob = bpy.data.objects.new(li.name, li)
        scene.collection.objects.link(ob)
        ob.location = loc
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(*args)
