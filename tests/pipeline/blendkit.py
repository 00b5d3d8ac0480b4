"""Small helpers shared by the scripts that build test .blend files (run in a bpy child, imported
as ``blendkit`` from this folder): a Principled material, aiming an object at a point, and a mesh
object built with bmesh."""

from __future__ import annotations


def principled(name, colour, roughness=0.4):
    """A new Principled BSDF material with this base colour (RGB) and roughness."""
    import bpy

    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    node = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    node.inputs["Base Color"].default_value = (*colour, 1.0)
    node.inputs["Roughness"].default_value = roughness
    return mat


def aim(ob, target):
    """Point a camera or light (its −Z, up +Y) at ``target``."""
    from mathutils import Vector

    ob.rotation_mode = "QUATERNION"
    ob.rotation_quaternion = (Vector(target) - ob.location).to_track_quat("-Z", "Y")


def mesh_object(name, make, location=(0.0, 0.0, 0.0), smooth=True, material=None, collection=None,
                mesh_name=None):
    """An object of a new mesh that ``make(bm)`` fills (bmesh), shaded smooth or flat, with
    ``material`` in its one slot, linked to ``collection`` (default: the scene's)."""
    import bmesh  # after bpy
    import bpy

    me = bpy.data.meshes.new(mesh_name or name)
    bm = bmesh.new()
    make(bm)
    bm.to_mesh(me)
    bm.free()
    for p in me.polygons:
        p.use_smooth = smooth
    if material is not None:
        me.materials.append(material)
    ob = bpy.data.objects.new(name, me)
    (collection or bpy.context.scene.collection).objects.link(ob)
    ob.location = location
    return ob


def node_material(name):
    """(a new material with no nodes but its Material Output, its node tree, that output)."""
    import bpy

    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    return mat, nt, nt.nodes.new("ShaderNodeOutputMaterial")
