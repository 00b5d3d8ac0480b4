"""Write one .blend of a user-file class: `python make_fidelity_blends.py KIND OUT.blend [ARG]`; KIND in KINDS.

* ``nothing``: an armature and an empty, no camera, no light (nothing renderable);
* ``nothing-camera``: the same with a camera and a point light;
* ``ball``: a plain sphere under a point light (a file that is compared, beside the others);
* ``fluid-liquid`` and ``fluid-smoke`` (ARG: the cache folder, an absolute path): an unbaked Mantaflow
  domain (a box, liquid or gas) around a flow sphere, beside a ball on a floor. Written with
  ``bpy.data.libraries.write``: saving the file the usual way would evaluate (run) the simulation;
* ``gn-no-material``: a mesh whose material (data-linked) geometry nodes replace by a tube they build
  (Curve Circle → Curve to Mesh, no Set Material), an object whose only slot is empty (data-linked)
  under a geometry-nodes tube too, an object whose geometry nodes instance such tubes (instances, no
  material), and a plain ball with its material;
* ``adaptive``: a smooth cube and a bumpy grid under Subdivision modifiers (render level 1) with
  Cycles' adaptive subdivision on (it dices them finely at render time);
* ``unexported``: beside a ball, a point cloud object (an icosphere's vertices as points, geometry
  nodes), a hair curves object (strands over the ball), a volume object (a cube as a volume) and a
  floor with a hair particle system rendered as paths (the emitter shown).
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


def _tube_tree(name, radius, instanced=False):
    """Geometry nodes that ignore their input and build a torus-like tube (no material set); ``instanced``:
    small tubes instanced on three points instead (instances, not realized)."""
    ng = bpy.data.node_groups.new(name, "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    path = ng.nodes.new("GeometryNodeCurvePrimitiveCircle")
    path.inputs["Radius"].default_value = radius
    path.inputs["Resolution"].default_value = 48
    profile = ng.nodes.new("GeometryNodeCurvePrimitiveCircle")
    profile.inputs["Radius"].default_value = 0.25
    profile.inputs["Resolution"].default_value = 16
    to_mesh = ng.nodes.new("GeometryNodeCurveToMesh")
    smooth = ng.nodes.new("GeometryNodeSetShadeSmooth")
    out = ng.nodes.new("NodeGroupOutput")
    ng.links.new(path.outputs["Curve"], to_mesh.inputs["Curve"])
    ng.links.new(profile.outputs["Curve"], to_mesh.inputs["Profile Curve"])
    ng.links.new(to_mesh.outputs["Mesh"], smooth.inputs["Geometry"])
    if not instanced:
        ng.links.new(smooth.outputs["Geometry"], out.inputs["Geometry"])
        return ng
    line = ng.nodes.new("GeometryNodeMeshLine")
    line.inputs["Count"].default_value = 3
    line.inputs["Offset"].default_value = (0.0, 0.0, 0.55)
    inst = ng.nodes.new("GeometryNodeInstanceOnPoints")
    ng.links.new(line.outputs["Mesh"], inst.inputs["Points"])
    ng.links.new(smooth.outputs["Geometry"], inst.inputs["Instance"])
    ng.links.new(inst.outputs["Instances"], out.inputs["Geometry"])
    return ng


def gn_no_material():
    import bmesh

    _camera_and_light(location=(0.0, -6.0, 5.0))
    _sphere("Ball", (0.0, 1.2, 0.0), (0.8, 0.3, 0.2), radius=0.6)
    tube = mesh_object("Tube", lambda bm: bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.5),
                       (-1.2, -0.6, 0.0), material=principled("Green", (0.2, 0.7, 0.3), 0.3))
    tube.modifiers.new("Tube", "NODES").node_group = _tube_tree("Tube", 0.9)
    bare = mesh_object("Bare tube", lambda bm: bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.5),
                       (1.3, -0.6, 0.0))
    bare.data.materials.append(None)  # one slot, empty, linked to the data
    bare.modifiers.new("Tube", "NODES").node_group = _tube_tree("Bare tube", 0.7)
    rings = mesh_object("Rings", lambda bm: bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.5),
                        (0.0, -1.6, -0.4), material=principled("Blue", (0.2, 0.3, 0.8), 0.3))
    rings.modifiers.new("Rings", "NODES").node_group = _tube_tree("Rings", 0.35, instanced=True)


def adaptive():
    import bmesh

    _camera_and_light(location=(0.0, -6.0, 4.0))
    cube = mesh_object("Soft cube", lambda bm: bmesh.ops.create_cube(bm, size=1.6), (-1.1, 0.0, 0.2),
                       material=principled("Clay", (0.8, 0.5, 0.3), 0.3))

    def bumpy(bm):
        bmesh.ops.create_grid(bm, x_segments=5, y_segments=5, size=1.2)
        for k, v in enumerate(bm.verts):
            v.co.z = 0.3 * ((k * 7919) % 11 / 10.0 - 0.5)
    grid = mesh_object("Bumps", bumpy, (1.3, 0.3, -0.3), material=principled("Moss", (0.3, 0.6, 0.3), 0.4))
    for ob in (cube, grid):
        m = ob.modifiers.new("Subdivision", "SUBSURF")
        m.levels = m.render_levels = 1
        m.use_adaptive_subdivision = True
        m.adaptive_space = "PIXEL"
        m.adaptive_pixel_size = 1.0


def _nodes_object(name, kind, build, location):
    """An object of ``kind`` ("POINTCLOUD", "VOLUME") whose geometry ``build(ng, out_socket_link)`` makes."""
    data = {"POINTCLOUD": bpy.data.pointclouds, "VOLUME": bpy.data.volumes}[kind].new(name)
    ob = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    ng = bpy.data.node_groups.new(name, "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    out = ng.nodes.new("NodeGroupOutput")
    ng.links.new(build(ng), out.inputs["Geometry"])
    ob.modifiers.new(name, "NODES").node_group = ng
    return ob


def unexported():
    import bmesh

    _camera_and_light(location=(0.0, -7.0, 3.5))
    _sphere("Ball", (0.0, 0.0, 0.0), (0.8, 0.3, 0.2), radius=0.7)

    def points(ng):
        ico = ng.nodes.new("GeometryNodeMeshIcoSphere")
        ico.inputs["Radius"].default_value, ico.inputs["Subdivisions"].default_value = 0.8, 2
        pts = ng.nodes.new("GeometryNodeMeshToPoints")
        pts.inputs["Radius"].default_value = 0.08
        ng.links.new(ico.outputs["Mesh"], pts.inputs["Mesh"])
        return pts.outputs["Points"]

    def volume(ng):
        cube = ng.nodes.new("GeometryNodeMeshCube")
        cube.inputs["Size"].default_value = (1.0, 1.0, 1.0)
        vol = ng.nodes.new("GeometryNodeMeshToVolume")
        ng.links.new(cube.outputs["Mesh"], vol.inputs["Mesh"])
        return vol.outputs["Volume"]

    _nodes_object("Dots", "POINTCLOUD", points, (-2.0, 0.0, 0.3))
    _nodes_object("Fog", "VOLUME", volume, (2.0, 0.0, 0.3))
    hair = bpy.data.hair_curves.new("Fur")
    n, k = 60, 4
    hair.add_curves([k] * n)
    import math

    pos = []
    for i in range(n):
        a, z = 2 * math.pi * i / n, 0.4 * math.sin(3.0 * i)
        for j in range(k):
            r = 0.7 + 0.12 * j
            pos += [r * math.cos(a), r * math.sin(a) * 0.3, z + 0.05 * j]
    hair.position_data.foreach_set("vector", pos)
    fur = bpy.data.objects.new("Fur", hair)
    bpy.context.scene.collection.objects.link(fur)
    floor = mesh_object("Lawn", lambda bm: bmesh.ops.create_grid(bm, x_segments=4, y_segments=4, size=3.0),
                        (0.0, 0.8, -0.8), smooth=False, material=principled("Lawn", (0.3, 0.5, 0.2), 0.5))
    psm = floor.modifiers.new("Grass", "PARTICLE_SYSTEM")
    ps = psm.particle_system.settings
    ps.type, ps.count, ps.hair_length, ps.render_type = "HAIR", 300, 0.4, "PATH"
    floor.show_instancer_for_render = True  # the emitter shows too


WRITE_ONLY = {"fluid-liquid", "fluid-smoke"}  # saved without an evaluation (libraries.write)
KINDS = {"fluid-liquid": lambda cache: fluid("liquid", cache), "fluid-smoke": lambda cache: fluid("smoke", cache),
         "nothing": nothing, "nothing-camera": lambda: nothing(with_camera=True), "ball": ball,
         "gn-no-material": gn_no_material, "adaptive": adaptive,
         "unexported": unexported}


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
