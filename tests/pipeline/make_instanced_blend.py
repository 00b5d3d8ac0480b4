"""Instanced test files (run in a bpy child): `python make_instanced_blend.py KIND OUT.blend [N]`.

* ``scatter`` N: a synthetic vegetation file — geometry nodes "Instance on Points" of one small
  mesh (an icosphere, 20 triangles) on a grid of N points, each instance turned and scaled at
  random, as scattering add-ons and the public forest files make them; a camera over the field
  and a point light. The 100,000-instance file of the issue is ``scatter 100000``.
* ``cones`` / ``painted-cones``: geometry-nodes cones (a primitive of the tree) on an object without
  material, the cones without any material / with one (Set Material).
* ``mixed``: every way Blender makes instances, beside non-instanced duplicates, each with its own
  material binding: collection instances (a mesh-linked and an object-linked material slot),
  linked duplicates of one mesh with different object-linked materials, geometry nodes instances,
  particle instances of an object and of a collection (emitter not rendered), and an Array
  modifier (realised by Blender: one mesh).
"""

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _base(res=(160, 100)):
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = res
    scene.render.resolution_percentage = 100
    return scene


def _camera_and_light(scene, cam_loc, target, light_loc, energy=1000.0):
    import bpy
    from blendkit import aim

    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = cam_loc
    aim(cam, target)
    scene.camera = cam
    light = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    light.data.energy = energy
    light.location = light_loc
    scene.collection.objects.link(light)


def _ico(bm, radius, subdivisions=1):
    import bmesh  # bpy is imported already (_base)

    bmesh.ops.create_icosphere(bm, subdivisions=subdivisions, radius=radius)


def _instance_on_points(ob, instanced, nx, ny, size, seed=0, scale=(0.6, 1.4)):
    """Geometry nodes on ``ob``: a grid of nx × ny points, ``instanced`` (an object, or a material or
    None: a cone primitive with that material) on each, random turn and scale."""
    import bpy

    ng = bpy.data.node_groups.new(f"Scatter {ob.name}", "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    n, link = ng.nodes, ng.links.new
    out = n.new("NodeGroupOutput")
    grid = n.new("GeometryNodeMeshGrid")
    grid.inputs["Vertices X"].default_value, grid.inputs["Vertices Y"].default_value = nx, ny
    grid.inputs["Size X"].default_value, grid.inputs["Size Y"].default_value = size
    iop = n.new("GeometryNodeInstanceOnPoints")
    link(grid.outputs["Mesh"], iop.inputs["Points"])
    if isinstance(instanced, bpy.types.Object):
        info = n.new("GeometryNodeObjectInfo")
        info.inputs["Object"].default_value = instanced
        link(info.outputs["Geometry"], iop.inputs["Instance"])
    else:  # a cone primitive of the tree, with this material (None: none at all)
        cone, paint = n.new("GeometryNodeMeshCone"), n.new("GeometryNodeSetMaterial")
        paint.inputs["Material"].default_value = instanced
        link(cone.outputs["Mesh"], paint.inputs["Geometry"])
        link(paint.outputs["Geometry"], iop.inputs["Instance"])

    def random(kind, lo_hi, k):  # a Random Value node; its Min/Max inputs differ per data type
        r = n.new("FunctionNodeRandomValue")
        r.data_type = kind
        lo, hi = [i for i in r.inputs if i.enabled and i.name in ("Min", "Max")]
        lo.default_value, hi.default_value = lo_hi
        r.inputs["Seed"].default_value = seed + k
        return next(o for o in r.outputs if o.enabled)

    turn = random("FLOAT_VECTOR", ((0.0, 0.0, 0.0), (math.pi, math.pi, math.pi)), 0)
    rot = n.new("GeometryNodeRotateInstances")
    link(iop.outputs["Instances"], rot.inputs["Instances"])
    link(turn, rot.inputs["Rotation"])
    big = random("FLOAT", scale, 1)
    sc = n.new("GeometryNodeScaleInstances")
    link(rot.outputs["Instances"], sc.inputs["Instances"])
    link(big, sc.inputs["Scale"])
    link(sc.outputs["Instances"], out.inputs[0])
    mod = ob.modifiers.new("Scatter", "NODES")
    mod.node_group = ng


def scatter(path, n):
    import bpy
    from blendkit import mesh_object, principled

    scene = _base()
    nx = min((d for d in range(1, n + 1) if n % d == 0), key=lambda d: abs(d - math.sqrt(1.6 * n)))
    ny = n // nx
    size = (0.25 * nx, 0.25 * ny)
    leaf = mesh_object("Leaf", lambda bm: _ico(bm, 0.09), material=principled("Leaf green", (0.2, 0.6, 0.15), 0.35))
    leaf.hide_render = True  # only its instances show
    field = mesh_object("Field", lambda bm: None)
    _instance_on_points(field, leaf, nx, ny, size)
    far = max(size)
    _camera_and_light(scene, (0.0, -0.62 * far, 0.5 * far), (0.0, 0.0, 0.0), (-0.2 * far, -0.3 * far, 0.4 * far),
                      energy=1000.0)  # the contract has no falloff: colour 1 at any distance
    scene.camera.data.clip_end = 10 * far
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def mixed(path):
    scene = _base()
    import bmesh  # after bpy (_base)
    import bpy
    from blendkit import mesh_object, principled

    red, green, yellow = (principled("Red", (0.8, 0.15, 0.1), 0.3), principled("Green", (0.2, 0.7, 0.2), 0.4),
                          principled("Yellow", (0.8, 0.7, 0.1), 0.5))
    grey, blue, orange, purple = (principled("Grey", (0.5, 0.5, 0.5), 0.45), principled("Blue", (0.1, 0.2, 0.8), 0.3),
                                  principled("Orange", (0.9, 0.4, 0.05), 0.35),
                                  principled("Purple", (0.5, 0.1, 0.6), 0.4))
    # collection instances: the collection is not in the scene, two empties show it
    props = bpy.data.collections.new("Props")
    mesh_object("Ball", lambda bm: _ico(bm, 0.45, 2), (0.0, 0.0, 0.0), True, red, props)
    block = mesh_object("Block", lambda bm: bmesh.ops.create_cube(bm, size=0.5), (0.0, 0.0, 0.75), False, yellow,
                        props)
    block.material_slots[0].link = "OBJECT"  # the object's own material, not the mesh's
    block.material_slots[0].material = green
    for name, loc, scale in (("Props A", (-2.6, 0.0, 0.0), (1.0, 1.0, 1.0)),
                             ("Props B", (-1.4, 0.9, -0.2), (1.3, 0.8, 1.1))):  # B: non-uniform scale
        e = bpy.data.objects.new(name, None)
        e.instance_type, e.instance_collection, e.location, e.scale = "COLLECTION", props, loc, scale
        scene.collection.objects.link(e)
    # linked duplicates (not instances in the file): one mesh, two objects, two bindings
    twin = mesh_object("Twin A", lambda bm: bmesh.ops.create_cube(bm, size=0.6), (0.0, -0.5, 0.0), False, grey)
    twin_b = bpy.data.objects.new("Twin B", twin.data)
    scene.collection.objects.link(twin_b)
    twin_b.location, twin_b.rotation_euler = (0.9, -0.5, 0.1), (0.3, 0.2, 0.5)
    twin_b.material_slots[0].link = "OBJECT"
    twin_b.material_slots[0].material = blue
    # geometry nodes instances of a hidden object
    pebble = mesh_object("Pebble", lambda bm: _ico(bm, 0.12, 2), material=orange)
    pebble.hide_render = True
    bed = mesh_object("Bed", lambda bm: None, (1.9, 0.6, -0.4))
    _instance_on_points(bed, pebble, 3, 3, (1.2, 1.2), seed=3)
    # particles: objects and a collection, emitter not rendered
    seed_ob = mesh_object("Seed", lambda bm: bmesh.ops.create_cube(bm, size=0.5), material=purple)
    seed_ob.hide_render = True
    emitter = mesh_object("Emitter", lambda bm: bmesh.ops.create_grid(bm, x_segments=2, y_segments=2, size=0.7),
                          (0.4, 0.6, 1.0), False, grey)
    emitter.rotation_euler = (1.2, 0.0, 0.0)  # facing the camera
    for k, (kind, count) in enumerate((("OBJECT", 7), ("COLLECTION", 3))):
        emitter.modifiers.new(f"Particles {k}", "PARTICLE_SYSTEM")
        ps = emitter.particle_systems[k].settings
        ps.type, ps.count, ps.hair_length, ps.use_advanced_hair = "HAIR", count, 0.2, True
        ps.render_type = kind
        ps.instance_object, ps.instance_collection = seed_ob, props
        ps.particle_size = 1.0 if kind == "OBJECT" else 0.4
        ps.use_rotations, ps.rotation_mode = True, "NOR"
        emitter.particle_systems[k].seed = 11 + k
    emitter.show_instancer_for_render = False  # "Render Emitter" off
    # an Array modifier: Blender realises it (one mesh, not instances)
    rail = mesh_object("Rail", lambda bm: bmesh.ops.create_cube(bm, size=0.2), (-0.6, -1.3, -0.5), False, yellow)
    arr = rail.modifiers.new("Array", "ARRAY")
    arr.count, arr.relative_offset_displace = 5, (1.6, 0.0, 0.0)
    _camera_and_light(scene, (0.0, -7.5, 3.2), (0.0, 0.2, -0.1), (-2.0, -5.0, 4.0), energy=900.0)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def cones(path, painted):
    """Geometry nodes cones on a material-less object: with a material (``painted``) or none at all."""
    import bpy
    from blendkit import mesh_object, principled

    scene = _base()
    field = mesh_object("Field", lambda bm: None)
    _instance_on_points(field, principled("Cone red", (0.8, 0.2, 0.1), 0.3) if painted else None, 4, 3,
                        (3.0, 2.0), scale=(0.5, 0.7))
    _camera_and_light(scene, (0.0, -6.0, 4.0), (0.0, 0.0, 0.0), (-2.0, -4.0, 4.0))
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


if __name__ == "__main__":
    kind, out = sys.argv[1], sys.argv[2]
    if kind == "scatter":
        scatter(out, int(sys.argv[3]))
    elif kind in ("cones", "painted-cones"):
        cones(out, kind == "painted-cones")
    else:
        mixed(out)
