"""Write one .blend of a mesh-normals class: `python make_normals_blends.py KIND OUT.blend`.

Each is a mesh whose normals Cycles does not take from Blender's corner normals as they are:

* ``corner-flat``: flat-shaded meshes whose normals domain is the corner (Cycles smooth-shades them
  with the corner normals): a UV sphere with custom normals (the radial direction), a cube with a
  Bevel modifier that hardens its normals, a cylinder with a Weighted Normal modifier;
* ``bow-tie``: non-manifold meshes in the corner domain (one rim edge marked sharp): an hourglass
  (two cones whose tips are one vertex, two fans of faces there) and three fins sharing one edge
  (an edge of three faces), all smooth-shaded;
* ``twisted``: a grid of non-planar quads (displaced corners), flat-shaded, in a mesh whose normals
  domain is the corner (one edge of a smooth border face marked sharp);
* ``twisted-face`` / ``twisted-mixed``: the same grid all flat (the face domain), or with every other
  face smooth and no sharp edge (Cycles: the vertex normals).
"""

import math
import sys

import bpy
from blendkit import aim, mesh_object, principled


def _camera_and_light(scene, light_at=(-3.0, -4.0, 4.0)):
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -7.0, 3.0)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    data = bpy.data.lights.new("Lamp", "POINT")
    data.energy = 800.0
    ob = bpy.data.objects.new("Lamp", data)
    scene.collection.objects.link(ob)
    ob.location = light_at


def corner_flat(scene):
    import bmesh

    _camera_and_light(scene)
    ball = mesh_object("Custom ball", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=8,
                                                                          radius=0.8),
                       (-1.6, 0.0, 0.2), smooth=False, material=principled("Ball", (0.8, 0.3, 0.2), 0.35))
    ball.data.normals_split_custom_set_from_vertices([v.co.normalized() for v in ball.data.vertices])
    box = mesh_object("Hardened box", lambda bm: bmesh.ops.create_cube(bm, size=1.2), (0.1, 0.3, 0.0),
                      smooth=False, material=principled("Box", (0.2, 0.5, 0.8), 0.35))
    box.rotation_euler = (0.4, 0.2, 0.6)
    bevel = box.modifiers.new("Bevel", "BEVEL")
    bevel.width, bevel.segments, bevel.harden_normals = 0.25, 3, True
    can = mesh_object("Weighted can", lambda bm: bmesh.ops.create_cone(bm, cap_ends=True, segments=12, radius1=0.6,
                                                                        radius2=0.6, depth=1.2),
                      (1.7, 0.0, 0.0), smooth=False, material=principled("Can", (0.3, 0.7, 0.3), 0.35))
    can.rotation_euler = (0.5, 0.0, 0.3)
    can.modifiers.new("Weighted", "WEIGHTED_NORMAL").keep_sharp = False


def bow_tie(scene):
    _camera_and_light(scene, light_at=(-2.0, -5.0, 1.0))
    me = bpy.data.meshes.new("Hourglass")
    verts, faces, n = [(0.0, 0.0, 0.0)], [], 12
    for s in (1.0, -1.0):
        base = len(verts)
        verts += [(0.7 * math.cos(2 * math.pi * k / n), 0.7 * math.sin(2 * math.pi * k / n), s) for k in range(n)]
        faces += [(0, base + k, base + (k + 1) % n) if s < 0 else (0, base + (k + 1) % n, base + k)
                  for k in range(n)]
    me.from_pydata(verts, [], faces)
    _smooth_with_a_sharp_rim_edge(me, 1, 2)
    me.materials.append(principled("Glass", (0.8, 0.5, 0.2), 0.3))
    ob = bpy.data.objects.new("Hourglass", me)
    scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler = (-1.2, 0.0, 0.0), (0.35, 0.0, 0.4)

    me = bpy.data.meshes.new("Fins")
    verts = [(0.0, 0.0, -0.8), (0.0, 0.0, 0.8)]  # the edge the three fins share
    faces = []
    for k in range(3):
        a = 2 * math.pi * k / 3 + 0.3
        mid = len(verts)  # each fin: two quads, bent at its middle line
        verts += [(0.5 * math.cos(a), 0.5 * math.sin(a), z) for z in (-0.8, 0.8)]
        verts += [(math.cos(a + 0.5), math.sin(a + 0.5), z) for z in (-0.8, 0.8)]
        faces += [(0, mid, mid + 1, 1), (mid, mid + 2, mid + 3, mid + 1)]
    me.from_pydata(verts, [], faces)
    _smooth_with_a_sharp_rim_edge(me, 4, 5)
    me.materials.append(principled("Fin", (0.2, 0.6, 0.8), 0.3))
    ob = bpy.data.objects.new("Fins", me)
    scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler = (1.2, 0.0, 0.0), (0.3, 0.0, 0.9)


def _smooth_with_a_sharp_rim_edge(me, a, b):
    """Smooth faces, the edge (a, b) marked sharp: the mesh's normals domain is the corner."""
    me.update()
    me.shade_smooth()
    edge = next(e for e in me.edges if set(e.vertices) == {a, b})
    edge.use_edge_sharp = True


def twisted(scene, mode="corner"):
    import bmesh

    _camera_and_light(scene, light_at=(0.5, 4.0, 3.0))  # behind: highlights on the facets

    def grid(bm):
        bmesh.ops.create_grid(bm, x_segments=8, y_segments=8, size=2.5)
        for v in bm.verts:  # every quad non-planar: a checkerboard of heights
            i, j = round(v.co.x / (2.5 / 4)), round(v.co.y / (2.5 / 4))
            v.co.z = 0.3 * ((i + j) % 2) + 0.1 * ((i * 7 + j * 3) % 5) / 5

    ob = mesh_object("Twisted", grid, (0.0, 0.0, -0.5), smooth=False, material=principled("Seat", (0.6, 0.6, 0.55),
                                                                                           0.3))
    ob.rotation_euler.z = 0.3
    me = ob.data
    if mode == "corner":  # one border face smooth, one of its edges sharp: the corner domain
        me.polygons[0].use_smooth = True
        edge = next(e for e in me.edges if set(e.vertices) <= set(me.polygons[0].vertices))
        edge.use_edge_sharp = True
    elif mode == "mixed":
        for p in me.polygons:
            p.use_smooth = p.index % 2 == 0


KINDS = {"corner-flat": corner_flat, "bow-tie": bow_tie, "twisted": twisted,
         "twisted-face": lambda scene: twisted(scene, "face"), "twisted-mixed": lambda scene: twisted(scene, "mixed")}


def main(kind, out):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    KINDS[kind](bpy.context.scene)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(*args)
