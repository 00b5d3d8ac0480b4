"""Add-on preferences: default method, heatmap gain, POV-Ray path and time limit."""

from __future__ import annotations

import bpy

from ..core import models
from . import materials

# the add-on's root package: "bl_ext.<repo>.phong_approx" as an extension, "phong_approx" otherwise
ADDON_ID = __package__.rsplit(".", 1)[0]


def method_items(_self=None, _context=None):
    return [(mid, m.title, m.doc.split(". ")[0]) for mid, m in models.METHODS.items()]


# EnumProperty keeps no reference to items built at import; a module-level list stays alive
METHOD_ITEMS = method_items()


class PhongApproxPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    default_method: bpy.props.EnumProperty(
        name="Default Method", items=METHOD_ITEMS,
        default="refit-3" if "refit-3" in models.METHODS else next(iter(models.METHODS)),
        description="Method of the materials made by Assign Phong Approx Material",
    )
    heatmap_gain: bpy.props.FloatProperty(
        name="Heatmap Gain", default=materials.DEFAULT_GAIN, min=0.0, soft_max=1000.0,
        description="|approximation − exact| is multiplied by this before the error palette (pale yellow = 1)",
    )

    povray_path: bpy.props.StringProperty(
        name="POV-Ray Path", subtype="FILE_PATH", default="",
        description="The POV-Ray 3.7 executable for Compare with POV-Ray (empty: `povray` on PATH)",
    )
    povray_timeout: bpy.props.FloatProperty(
        name="POV-Ray Time Limit", default=120.0, min=1.0, soft_max=3600.0, unit="TIME_ABSOLUTE",
        description="Compare with POV-Ray stops POV-Ray after this many seconds",
    )

    def draw(self, _context):
        col = self.layout.column()
        col.prop(self, "default_method")
        col.prop(self, "heatmap_gain")
        col.prop(self, "povray_path")
        col.prop(self, "povray_timeout")


def get(context=None):
    """The preferences, or an object with the defaults when the add-on is not registered as such."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    if addon is not None and addon.preferences is not None:
        return addon.preferences

    class _Defaults:
        default_method = "refit-3" if "refit-3" in models.METHODS else next(iter(models.METHODS))
        heatmap_gain = materials.DEFAULT_GAIN
        povray_path = ""
        povray_timeout = 120.0

    return _Defaults()


classes = (PhongApproxPreferences,)


register, unregister = bpy.utils.register_classes_factory(classes)
