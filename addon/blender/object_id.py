"""The object-ID pass of the Blender stage: which object each pixel's camera ray hits, in Cycles.

:func:`add_pass` ``(materials, view_layer)`` (bpy), called by the Blender stage after the scene's
materials are converted: every mesh-like object's ``pass_index`` becomes its id of
:func:`object_ids` (the same ids the extraction records and POV-Ray's
"id" pass paints), each material gets an AOV Output "objid" fed by Object Info's Object Index, and
the view layer gets the VALUE AOV "objid". Rendered with the contract's settings (1 sample at the
pixel centre, no filter) a pixel holds exactly the id of the object hit, 0 where the ray misses;
the stage writes it as ``objid.exr`` (one channel "ID"). :mod:`phong_approx.core.coverage` compares
it with POV-Ray's. Kept apart from the shading AOVs so it changes nothing they compute.

The same materials also get the VALUE AOV "matid": a constant, the id of the user's material the
converted one stands for (:func:`phong_approx.core.contract.material_id` of its name, recorded on
it by the conversion as :data:`SOURCE_KEY`), so a per-face material is known per pixel
(``matid.exr``, for :mod:`phong_approx.core.breakdown`).
"""

from __future__ import annotations

AOV_NAME = "objid"
MATID_AOV = "matid"
NODE_PREFIX = "PA objid"
MATID_PREFIX = "PA matid"
SOURCE_KEY = "pa_source_material"  # custom property: the name of the user's material (absent: the default)
OBJECT_ID_MAX = 32767  # Object.pass_index's range; 0 is "no object" (background)


def object_ids() -> dict:
    """{object name_full: id ≥ 1} for every mesh-like object of the open file, by sorted name.

    The same file gives the same ids in every process: extraction records them per object, the
    Blender stage writes them into ``pass_index`` (read by the "objid" AOV), POV-Ray's "id" pass
    paints them. Instances share their source object's id. Ids past OBJECT_ID_MAX are clamped.
    """
    import bpy

    from .visible import MESH_TYPES

    names = sorted({o.name_full for o in bpy.data.objects if o.type in MESH_TYPES})
    return {n: min(i + 1, OBJECT_ID_MAX) for i, n in enumerate(names)}


def assign_object_ids() -> dict:
    """Set ``pass_index`` of every mesh-like object of the open file to its id; returns the ids."""
    import bpy

    ids = object_ids()
    for ob in bpy.data.objects:
        i = ids.get(ob.name_full)
        if i is not None and ob.library is None and ob.pass_index != i:
            ob.pass_index = i
    return ids


def add_material_output(mat) -> None:
    """An AOV Output "objid" = Object Info's Object Index in ``mat`` (once)."""
    nt = mat.node_tree
    if nt is None or nt.nodes.get(NODE_PREFIX + " output") is not None:
        return
    info = nt.nodes.new("ShaderNodeObjectInfo")
    info.name = info.label = NODE_PREFIX + " info"
    out = nt.nodes.new("ShaderNodeOutputAOV")
    out.name = out.label = NODE_PREFIX + " output"
    out.aov_name = AOV_NAME
    info.location, out.location = (600.0, -700.0), (800.0, -700.0)
    nt.links.new(info.outputs["Object Index"], out.inputs["Value"])


def add_material_id_output(mat) -> None:
    """An AOV Output "matid" = the id of the material ``mat`` stands for, a constant (once)."""
    from ..core.contract import material_id

    nt = mat.node_tree
    if nt is None or nt.nodes.get(MATID_PREFIX + " output") is not None:
        return
    val = nt.nodes.new("ShaderNodeValue")
    val.name = val.label = MATID_PREFIX + " value"
    val.outputs[0].default_value = float(material_id(mat.get(SOURCE_KEY, mat.name) or None))
    out = nt.nodes.new("ShaderNodeOutputAOV")
    out.name = out.label = MATID_PREFIX + " output"
    out.aov_name = MATID_AOV
    val.location, out.location = (600.0, -900.0), (800.0, -900.0)
    nt.links.new(val.outputs[0], out.inputs["Value"])


def add_pass(materials, view_layer) -> dict:
    """The whole pass (module doc): ids on objects, outputs in ``materials``, the view layer's AOV."""
    ids = assign_object_ids()
    for mat in materials:
        add_material_output(mat)
        add_material_id_output(mat)
    for name in (AOV_NAME, MATID_AOV):
        aov = next((a for a in view_layer.aovs if a.name == name), None)
        if aov is None:
            aov = view_layer.aovs.add()
            aov.name = name
        aov.type = "VALUE"
    return ids
