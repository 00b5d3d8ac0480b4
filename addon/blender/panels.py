"""Where artists look: a Phong Approx panel in Material Properties and a Phong Approx submenu in the
3D Viewport's Object menu (a menu entry is what F3's menu search finds).

The material's settings are drawn by :func:`draw_material` for this panel and for the Shader Editor's
sidebar tab (``ui``): method, n, preview, heatmap gain with its legend (the material's own ramp and
the error at its top, ``core.palette``), the linked lights and the finish.
"""

from __future__ import annotations

import bpy

from ..core import palette
from . import materials

ASSIGN = "phong_approx.assign_material"


def draw_assign(layout) -> None:
    """Assign with the preferences' default method, or pick the method from a list."""
    row = layout.row(align=True)
    row.operator(ASSIGN, icon="MATERIAL")
    layout.operator_menu_enum(ASSIGN, "method", text="Assign with Method")


def draw_material(layout, mat) -> None:
    """A Phong Approx material's settings (``mat`` must be one); the "not ours" case is the caller's."""
    col = layout.column()
    col.prop(mat, "phong_approx_method")
    col.prop(mat, "phong_approx_phong_size")
    col.prop(mat, "phong_approx_preview")
    sub = col.column()
    sub.active = mat.phong_approx_preview == "heatmap"
    sub.prop(mat, "phong_approx_heatmap_gain")
    ramp = mat.node_tree.nodes.get(materials.N_RAMP)
    if ramp is not None:  # the legend: the ramp the heatmap goes through, and the error at its top
        sub.template_color_ramp(ramp, "color_ramp")
    sub.label(text=palette.legend(materials.get_heatmap_gain(mat)), icon="COLOR")
    box = layout.box()
    lights = materials.material_lights(mat)
    if not lights:
        box.label(text="No light linked (ambient only)", icon="ERROR")
    for light in lights:
        box.label(text=light.name if light is not None else "(missing light)", icon="LIGHT")
    nt = mat.node_tree
    for nname, label in ((materials.N_PIGMENT, "Pigment"), (materials.N_AMBIENT, "Ambient"),
                         (materials.N_DIFFUSE, "Diffuse"), (materials.N_PHONG, "Phong")):
        node = nt.nodes.get(nname)
        if node is not None:
            layout.prop(node.outputs[0], "default_value", text=label)
    row = layout.row(align=True)
    row.operator(ASSIGN, text="Re-link Light", icon="LIGHT")
    op = row.operator("phong_approx.set_method", text="Method to All")
    op.method, op.all_materials = materials.material_method(mat), True


def draw_panel(layout, mat) -> None:
    """The Phong Approx panel's body for ``mat`` (any material, or None): its settings, or Assign."""
    if not materials.is_phong_material(mat):
        layout.label(text="Not a Phong Approx material")
        draw_assign(layout)
        return
    draw_material(layout, mat)


def context_material(context):
    """The material Material Properties shows (its pinned or active slot), else the active object's."""
    mat = getattr(context, "material", None)
    if mat is None and context.object is not None:
        mat = context.object.active_material
    return mat


class MATERIAL_PT_phong_approx(bpy.types.Panel):
    bl_idname = "MATERIAL_PT_phong_approx"
    bl_label = "Phong Approx"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "material"

    @classmethod
    def poll(cls, context):
        return context.object is not None

    def draw(self, context):
        draw_panel(self.layout, context_material(context))


class VIEW3D_MT_phong_approx(bpy.types.Menu):
    bl_idname = "VIEW3D_MT_phong_approx"
    bl_label = "Phong Approx"

    def draw(self, _context):
        layout = self.layout
        layout.operator(ASSIGN, icon="MATERIAL")
        layout.operator_menu_enum(ASSIGN, "method", text="Assign with Method")
        layout.separator()
        layout.operator_menu_enum("phong_approx.set_method", "method", text="Set Method")
        layout.operator_menu_enum("phong_approx.set_preview", "mode", text="Set Preview")
        layout.operator("phong_approx.choose_methods", icon="CHECKMARK")
        layout.separator()
        layout.operator("phong_approx.compare_povray", icon="RENDER_STILL").method = ""


def menu_object(self, _context):
    """Object → Phong Approx (F3's menu search finds each entry)."""
    self.layout.separator()
    self.layout.menu(VIEW3D_MT_phong_approx.bl_idname, icon="SHADING_RENDERED")


classes = (MATERIAL_PT_phong_approx, VIEW3D_MT_phong_approx)


_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.VIEW3D_MT_object.append(menu_object)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(menu_object)
    _unregister_classes()
