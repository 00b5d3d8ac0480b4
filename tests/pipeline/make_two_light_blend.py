"""Write a two-light "user" .blend with several phong sizes: `python make_two_light_blend.py OUT.blend`.

A coloured point light and a coloured sun; Principled BSDF materials of four roughnesses (n = 312,
61, 7.5 and 1 by the Principled → finish mapping), an object without a material, and one Phong Approx
material built by the add-on with its lights in the reverse of the scene's order (the renders must
keep that order: it is the order of its sums).
"""

import sys

import bpy
from blendkit import aim, principled


def main(out):
    from phong_approx.blender import materials

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -9.0, 2.5)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    lights = []
    for name, kind, energy, colour, loc in (("Point", "POINT", 650.0, (1.0, 0.7, 0.5), (-3.0, -5.0, 3.5)),
                                             ("Sun", "SUN", 0.5, (0.5, 0.7, 1.0), (3.0, -4.0, 5.0))):
        data = bpy.data.lights.new(name, kind)
        data.energy, data.color = energy, colour
        ob = bpy.data.objects.new(name, data)
        scene.collection.objects.link(ob)
        ob.location = loc
        aim(ob, (0.0, 0.0, 0.0))
        lights.append(ob)
    spheres = []
    for k, (rough, colour) in enumerate(((0.2, (0.8, 0.3, 0.2)), (0.3, (0.3, 0.7, 0.3)),
                                         (0.5, (0.3, 0.4, 0.8)), (0.9, (0.7, 0.7, 0.7)))):
        bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=0.9, location=(-3.3 + 2.2 * k, 0, 0))
        ob = bpy.context.object
        bpy.ops.object.shade_smooth()
        ob.data.materials.append(principled(f"Rough {rough}", colour, rough))
        spheres.append(ob)
    bpy.ops.mesh.primitive_cube_add(size=1.2, location=(-1.0, 1.8, -0.6))  # no material: default Principled
    bpy.ops.mesh.primitive_torus_add(location=(1.5, 1.6, -0.4), major_radius=0.8, minor_radius=0.3)
    torus = bpy.context.object
    bpy.ops.object.shade_smooth()
    pa = materials.build_material("PA reversed lights", "exact", (0.9, 0.8, 0.3), 0.1, 0.5, 0.6, 150.0,
                                  list(reversed(lights)))
    torus.data.materials.append(pa)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
