"""Shader Editor UI: a "Phong Approx" category in the Add menu and a sidebar panel (the material's
settings as Material Properties shows them: ``panels``)."""

from __future__ import annotations

import bpy

from ..core import models
from . import operators, panels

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
        panels.draw_panel(self.layout, context.object.active_material)


classes = (
    *GROUP_MENUS,
    NODE_MT_phong_approx_add,
    NODE_PT_phong_approx,
)

_menu = []  # the menu class draw_add_menu was appended to


_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    menu = add_menu_class()
    menu.append(draw_add_menu)
    _menu.append(menu)


def unregister():
    while _menu:
        _menu.pop().remove(draw_add_menu)
    _unregister_classes()
