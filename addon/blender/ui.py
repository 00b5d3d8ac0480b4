"""Shader Editor UI: a "Phong Approx" category in the Add menu and a sidebar panel."""

from __future__ import annotations

import bpy

from ..core import models
from . import materials, operators

PANEL_CATEGORY = "Phong Approx"


def _group_menu(kind: str, label: str) -> type:
    """An Add-menu submenu listing one kind of group (operators.GROUP_KINDS) for every method."""
    idname = f"NODE_MT_phong_approx_add_{kind.lower()}"

    def draw(self, _context):
        for mid, m in models.METHODS.items():
            op = self.layout.operator("phong_approx.add_group", text=m.title)
            op.kind, op.method = kind, mid

    return type(idname, (bpy.types.Menu,), {"bl_idname": idname, "bl_label": label, "draw": draw})


GROUP_MENUS = tuple(_group_menu(kind, label) for kind, label, _desc in operators.GROUP_KINDS)


class NODE_MT_phong_approx_add(bpy.types.Menu):
    bl_idname = "NODE_MT_phong_approx_add"
    bl_label = "Phong Approx"

    def draw(self, _context):
        for menu in GROUP_MENUS:
            self.layout.menu(menu.bl_idname)


def draw_add_menu(self, context):
    space = context.space_data
    if space is not None and getattr(space, "tree_type", None) == "ShaderNodeTree":
        self.layout.separator()
        self.layout.menu(NODE_MT_phong_approx_add.bl_idname)


def add_menu_class():
    """The Shader Editor's Add menu. 4.2 and 5.0 both draw NODE_MT_shader_node_add_all inside
    NODE_MT_add (5.0 builds it from a template class and has no converter/script categories any
    more); fall back to NODE_MT_add if a version has no such menu."""
    return getattr(bpy.types, "NODE_MT_shader_node_add_all", None) or bpy.types.NODE_MT_add


class NODE_PT_phong_approx(bpy.types.Panel):
    bl_idname = "NODE_PT_phong_approx"
    bl_label = "Phong Approx"
    bl_space_type = "NODE_EDITOR"
    bl_region_type = "UI"
    bl_category = PANEL_CATEGORY

    @classmethod
    def poll(cls, context):
        space = context.space_data
        return space is not None and space.tree_type == "ShaderNodeTree" and context.object is not None

    def draw(self, context):
        layout = self.layout
        ob = context.object
        mat = ob.active_material
        if not materials.is_phong_material(mat):
            layout.label(text="Not a Phong Approx material")
            layout.operator("phong_approx.assign_material", icon="MATERIAL")
            return
        col = layout.column()
        col.prop(mat, "phong_approx_method")
        col.prop(mat, "phong_approx_phong_size")
        col.prop(mat, "phong_approx_preview")
        sub = col.column()
        sub.active = mat.phong_approx_preview == "heatmap"
        sub.prop(mat, "phong_approx_heatmap_gain")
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
        row.operator("phong_approx.assign_material", text="Re-link Light", icon="LIGHT")
        op = row.operator("phong_approx.set_method", text="Method to All")
        op.method, op.all_materials = materials.material_method(mat), True


classes = (
    *GROUP_MENUS,
    NODE_MT_phong_approx_add,
    NODE_PT_phong_approx,
)

_menu = []  # the menu class draw_add_menu was appended to


def register():
    for c in classes:
        bpy.utils.register_class(c)
    menu = add_menu_class()
    menu.append(draw_add_menu)
    _menu.append(menu)


def unregister():
    while _menu:
        _menu.pop().remove(draw_add_menu)
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
