"""Write a "user" .blend like one a person would make: run as `python make_user_blend.py OUT.blend`.

It exercises everything the exporter must honour: a shifted camera with a vertical sensor fit in a
16:9 frame, modifiers (Subdivision Surface, Bevel), a mirrored (negative-scale) object, flat and smooth
shading with sharp edges, Principled BSDF materials (converted by the pipeline), an object without a
material, coloured point and sun lights, a spot light (unsupported: warned about and skipped), a
grid with custom normals, and an embedded script registered to run on load (it must NOT run: it would
write the file named by the text "MARKER" below).
"""

import math
import sys

import bpy
from blendkit import aim, mesh_object, principled
from mathutils import Vector


def main(out):
    import bmesh  # after bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 1920, 1080, 50

    cam = bpy.data.cameras.new("Shifted camera")
    cam.sensor_fit = "VERTICAL"
    cam.sensor_height = 18.0
    cam.lens = 30.0
    cam.shift_x, cam.shift_y = 0.12, -0.07
    cam_ob = bpy.data.objects.new("Camera", cam)
    scene.collection.objects.link(cam_ob)
    cam_ob.location = (0.8, -8.0, 3.2)
    aim(cam_ob, (0.3, 0.0, 0.2))
    scene.camera = cam_ob

    def light(name, kind, energy, colour, location):
        data = bpy.data.lights.new(name, kind)
        data.energy, data.color = energy, colour
        ob = bpy.data.objects.new(name, data)
        scene.collection.objects.link(ob)
        ob.location = location
        aim(ob, (0.0, 0.0, 0.0))
        return ob

    light("Orange point", "POINT", 700.0, (1.0, 0.6, 0.4), (-3.0, -6.0, 4.0))
    light("Blue sun", "SUN", 0.4, (0.5, 0.7, 1.0), (2.0, -4.0, 5.0))
    light("Spot", "SPOT", 500.0, (1.0, 1.0, 1.0), (0.0, -3.0, 3.0))

    # smooth sphere, Principled
    sph = mesh_object("Smooth sphere", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=48, v_segments=24,
                                                                             radius=1.0), (-2.2, 0.0, 0.0), True)
    sph.data.materials.append(principled("Red", (0.8, 0.15, 0.1), 0.3))

    # mirrored Suzanne (negative scale) with a Subdivision Surface modifier: viewport 0, render 2
    mon = mesh_object("Mirrored Suzanne", lambda bm: bmesh.ops.create_monkey(bm), (0.4, 0.0, 0.3), True)
    mon.scale = (-1.0, 1.0, 1.0)
    mon.rotation_euler = (0.0, 0.0, 0.4)
    sub = mon.modifiers.new("Subdivision", "SUBSURF")
    sub.levels, sub.render_levels = 0, 2
    blue = principled("Blue", (0.15, 0.3, 0.8), 0.4)
    noise = blue.node_tree.nodes.new("ShaderNodeTexNoise")  # a node-built roughness: warned, its socket's value used
    blue.node_tree.links.new(noise.outputs["Fac"], blue.node_tree.nodes["Principled BSDF"].inputs["Roughness"])
    mon.data.materials.append(blue)

    # flat-shaded cube with a Bevel modifier
    cube = mesh_object("Flat cube", lambda bm: bmesh.ops.create_cube(bm, size=1.4), (2.6, 0.5, -0.2), False)
    cube.rotation_euler = (0.2, 0.1, 0.7)
    bev = cube.modifiers.new("Bevel", "BEVEL")
    bev.width, bev.segments = 0.1, 2
    cube.data.materials.append(principled("Green", (0.2, 0.6, 0.25), 0.5))

    # smooth cylinder with sharp cap edges (split corner normals), and no material at all
    cyl = mesh_object("Sharp-edged cylinder", lambda bm: bmesh.ops.create_cone(
        bm, cap_ends=True, segments=32, radius1=0.6, radius2=0.6, depth=1.4), (1.2, 2.2, -0.3), True)
    for e in cyl.data.edges:
        v0, v1 = (cyl.data.vertices[i].co for i in e.vertices)
        e.use_edge_sharp = abs(v0.z - v1.z) < 1e-6  # the cap rims
    cyl.rotation_euler = (math.radians(10), 0.0, 0.0)

    # custom normals: a smooth grid whose normals all lean the same way (a "foliage" trick)
    grid = mesh_object("Custom-normal grid", lambda bm: bmesh.ops.create_grid(bm, x_segments=6, y_segments=6,
                                                                             size=1.2), (-1.0, 2.5, -1.0), True)
    lean = Vector((0.3, -0.2, 1.0)).normalized()
    grid.data.normals_split_custom_set([tuple(lean)] * len(grid.data.loops))
    grid.data.materials.append(principled("Grey", (0.5, 0.5, 0.5), 0.35))

    # an embedded script set to run when the file is opened (Register): opening must not run it
    text = bpy.data.texts.new("on_load.py")
    marker = out + ".script-ran"
    text.write(f"open({marker!r}, 'w').write('ran')\n")
    text.use_module = True

    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
