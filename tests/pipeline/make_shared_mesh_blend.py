"""Write a .blend whose objects share one mesh: `python make_shared_mesh_blend.py OUT.blend`.

Three linked duplicates (Alt+D) of a sphere mesh whose one material slot is linked to the mesh
(DATA), as in asset files that scatter copies of a small part (the burger's 72 sesame seeds): the
first object converted already shows the converted material to the next ones. The Principled
material (roughness 0.9: n = 1) differs from the default Principled (n = 7.5), so converting a
converted material again, from the default finish, changes the highlight. A camera and a sun.
"""

import sys

import bpy
from mathutils import Vector

ROUGHNESS = 0.9
NAMES = ("Seed A", "Seed B", "Seed C")


def aim(ob, target):
    ob.rotation_mode = "QUATERNION"
    ob.rotation_quaternion = (Vector(target) - ob.location).to_track_quat("-Z", "Y")


def main(out):
    for ob in list(bpy.data.objects):  # the startup scene's cube, camera and light
        bpy.data.objects.remove(ob)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -7.0, 1.5)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    scene.collection.objects.link(sun)
    sun.data.energy = 1.0
    sun.location = (2.0, -4.0, 5.0)
    aim(sun, (0.0, 0.0, 0.0))
    mat = bpy.data.materials.new("Seed")
    mat.use_nodes = True
    node = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    node.inputs["Base Color"].default_value = (0.8, 0.6, 0.3, 1.0)
    node.inputs["Roughness"].default_value = ROUGHNESS
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=0.8)
    first = bpy.context.object
    bpy.ops.object.shade_smooth()
    first.data.materials.append(mat)  # a DATA slot: shared by every object of the mesh
    first.name = NAMES[0]
    for k, name in enumerate(NAMES):
        ob = first if k == 0 else bpy.data.objects.new(name, first.data)
        if k:
            scene.collection.objects.link(ob)
        ob.location = (-1.9 + 1.9 * k, 0.0, 0.0)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
