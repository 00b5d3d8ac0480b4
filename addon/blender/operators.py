"""Operators: assign a Phong Approx material, switch method, switch preview, add a group node."""

from __future__ import annotations

import bpy

from ..core import lights
from . import mapping, materials, nodes, prefs

SUPPORTED_LIGHTS = tuple(lights.TYPES)


def pick_light(context):
    """The active object if it is a light of a supported type (core.lights), else the scene's first such light."""
    ob = context.active_object
    if ob is not None and ob.type == "LIGHT" and ob.data.type in SUPPORTED_LIGHTS:
        return ob
    for ob in context.scene.objects:
        if ob.type == "LIGHT" and ob.data.type in SUPPORTED_LIGHTS:
            return ob
    return None


def material_name_for(ob) -> str:
    src = ob.active_material
    if src is not None and materials.is_phong_material(src):
        return src.name
    base = f"Phong Approx {src.name}" if src is not None else "Phong Approx"
    name, k = base, 1
    while (m := bpy.data.materials.get(name)) is not None and not materials.is_phong_material(m):
        name, k = f"{base} {k}", k + 1  # never rebuild a foreign material that has our name
    return name


def _any_phong_material(cls, context):
    return any(materials.is_phong_material(m) for m in bpy.data.materials)


def _target_materials(op, context) -> list:
    """The Phong Approx materials an operator with an ``all_materials`` option acts on (reports none)."""
    mats = ([m for m in bpy.data.materials if materials.is_phong_material(m)] if op.all_materials
            else _materials_of(context.selected_objects))
    if not mats:
        op.report({"WARNING"}, "No Phong Approx material on the selected objects (nothing changed)")
    return mats


def _materials_of(objects):
    seen = []
    for ob in objects:
        for slot in getattr(ob, "material_slots", ()):
            m = slot.material
            if materials.is_phong_material(m) and m not in seen:
                seen.append(m)
    return seen


class PHONG_APPROX_OT_assign_material(bpy.types.Operator):
    """Give the selected meshes a Phong Approx material linked to the active (or first) light"""

    bl_idname = "phong_approx.assign_material"
    bl_label = "Assign Phong Approx Material"
    bl_options = {"REGISTER", "UNDO"}

    method: bpy.props.EnumProperty(
        name="Method", items=[("DEFAULT", "Default", "The add-on preferences' default method")] + prefs.METHOD_ITEMS,
        default="DEFAULT",
    )

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode")
            return False
        if not context.selected_objects:
            cls.poll_message_set("Select one or more mesh objects")
            return False
        return True

    def execute(self, context):
        light = pick_light(context)
        if light is None:
            self.report({"ERROR"}, "No point, sun, spot or area light in the scene: add one (nothing was changed)")
            return {"CANCELLED"}
        meshes = [ob for ob in context.selected_objects if ob.type == "MESH"]
        skipped = [ob.name for ob in context.selected_objects if ob.type != "MESH"]
        if not meshes:
            self.report({"ERROR"}, f"No mesh selected (skipped: {', '.join(skipped)})")
            return {"CANCELLED"}
        method = prefs.get(context).default_method if self.method == "DEFAULT" else self.method
        gain = prefs.get(context).heatmap_gain
        done = {}
        for ob in meshes:
            name = material_name_for(ob)
            if name in done:
                mat = done[name]
            else:
                src = ob.active_material
                if src is not None and materials.is_phong_material(src):
                    params = materials.material_params(src)
                    params.pop("method")
                    preview = materials.get_preview(src)
                    gain_now = materials.get_heatmap_gain(src)
                else:
                    params = materials.principled_to_params(materials.find_principled(src))
                    preview, gain_now = "approximation", gain
                mat = materials.build_material(name, method, params["pigment"],
                                               params["ambient"], params["diffuse"], params["phong"],
                                               params["phong_size"], [light],
                                               warn=lambda m: self.report({"WARNING"}, m))
                materials.set_preview(mat, preview)
                materials.set_heatmap_gain(mat, gain_now)
                done[name] = mat
            if ob.material_slots and ob.active_material_index < len(ob.material_slots):
                ob.material_slots[ob.active_material_index].material = mat
            else:
                ob.data.materials.append(mat)
        msg = f"Phong Approx ({method}, light {light.name!r}) on {len(meshes)} object(s)"
        if skipped:
            msg += f"; skipped non-mesh: {', '.join(skipped)}"
            self.report({"WARNING"}, msg)
        else:
            self.report({"INFO"}, msg)
        return {"FINISHED"}


class _OnMaterials:
    """Operators that change the selected objects' Phong Approx materials, or all with an option.

    Subclasses give ``what`` (for the report) and ``apply(material)``; the property annotations of
    a mixin are registered with each operator class.
    """

    bl_options = {"REGISTER", "UNDO"}

    all_materials: bpy.props.BoolProperty(
        name="All Materials", default=False, description="Every Phong Approx material of the file"
    )

    poll = classmethod(_any_phong_material)

    def execute(self, context):
        mats = _target_materials(self, context)
        if not mats:
            return {"CANCELLED"}
        for m in mats:
            self.apply(m)
        self.report({"INFO"}, f"{self.what()} on {len(mats)} material(s)")
        return {"FINISHED"}


class PHONG_APPROX_OT_set_method(_OnMaterials, bpy.types.Operator):
    """Switch the method of the selected objects' Phong Approx materials (links stay)"""

    bl_idname = "phong_approx.set_method"
    bl_label = "Set Phong Approx Method"

    method: bpy.props.EnumProperty(name="Method", items=prefs.METHOD_ITEMS)

    def apply(self, mat):
        materials.set_method(mat, self.method)

    def what(self):
        return f"Method {self.method!r}"


class PHONG_APPROX_OT_set_preview(_OnMaterials, bpy.types.Operator):
    """Preview the approximation, the exact highlight or the error heatmap"""

    bl_idname = "phong_approx.set_preview"
    bl_label = "Set Phong Approx Preview"

    mode: bpy.props.EnumProperty(name="Preview", items=[
        (m, m.title(), "") for m in mapping.PREVIEW_MODES
    ])

    def apply(self, mat):
        materials.set_preview(mat, self.mode)

    def what(self):
        return f"Preview {self.mode!r}"


GROUP_KINDS = [
    ("PHONG", "Phong (full shader)", "POV-Ray's finish for one light"),
    ("SPECULAR", "Specular (Cos, N)", "The specular factor from cos γ and n"),
    ("SPECULAR_VECTOR", "Specular (vectors)", "The specular factor from normal, to-light and to-eye"),
]
_ENSURE = {
    "PHONG": nodes.ensure_phong_group,
    "SPECULAR": nodes.ensure_specular_group,
    "SPECULAR_VECTOR": nodes.ensure_specular_vector_group,
}


class PHONG_APPROX_OT_add_group(bpy.types.Operator):
    """Add a Phong Approx node group (reused if already in the file)"""

    bl_idname = "phong_approx.add_group"
    bl_label = "Add Phong Approx Group"
    bl_options = {"REGISTER", "UNDO"}

    kind: bpy.props.EnumProperty(name="Kind", items=GROUP_KINDS)
    method: bpy.props.EnumProperty(name="Method", items=prefs.METHOD_ITEMS)

    @classmethod
    def poll(cls, context):
        space = context.space_data
        return (space is not None and space.type == "NODE_EDITOR" and space.tree_type == "ShaderNodeTree"
                and space.edit_tree is not None)

    def execute(self, context):
        space = context.space_data
        tree = space.edit_tree
        group = _ENSURE[self.kind](self.method)
        if group == tree:
            self.report({"ERROR"}, "Cannot add a group inside itself")
            return {"CANCELLED"}
        for n in tree.nodes:
            n.select = False
        node = tree.nodes.new("ShaderNodeGroup")
        node.node_tree = group
        node.location = space.cursor_location
        node.select = True
        tree.nodes.active = node
        return {"FINISHED"}


classes = (
    PHONG_APPROX_OT_assign_material,
    PHONG_APPROX_OT_set_method,
    PHONG_APPROX_OT_set_preview,
    PHONG_APPROX_OT_add_group,
)


register, unregister = bpy.utils.register_classes_factory(classes)
