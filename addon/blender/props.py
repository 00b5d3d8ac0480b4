"""Material-level properties shown in the UI. They store nothing themselves: the getters and
setters read and write the material's nodes (method groups, "PA Preview", "PA Heatmap Gain",
"PA Phong Size"), so a file keeps its settings, and renders the same, without the add-on."""

from __future__ import annotations

import bpy

from ..core import models
from . import mapping, materials, prefs

METHOD_IDS = list(models.METHODS)
PREVIEW_ITEMS = [
    ("approximation", "Approximation", "The selected method (what the pipeline renders)"),
    ("exact", "Exact", "The exact cos^n highlight"),
    ("heatmap", "Error Heatmap", "|approximation − exact| × gain through the error palette (pale yellow = 1)"),
]


def _get_method(self):
    if not materials.is_phong_material(self):
        return 0
    mid = materials.material_method(self)
    return METHOD_IDS.index(mid) if mid in METHOD_IDS else 0


def _set_method(self, value):
    if materials.is_phong_material(self):
        materials.set_method(self, METHOD_IDS[value])


def _get_preview(self):
    if not materials.is_phong_material(self):
        return 0
    return mapping.PREVIEW_MODES.index(materials.get_preview(self))


def _set_preview(self, value):
    if materials.is_phong_material(self):
        materials.set_preview(self, mapping.PREVIEW_MODES[value])


def _get_gain(self):
    return materials.get_heatmap_gain(self) if materials.is_phong_material(self) else materials.DEFAULT_GAIN


def _set_gain(self, value):
    if materials.is_phong_material(self):
        materials.set_heatmap_gain(self, value)


def _get_size(self):
    return materials.material_params(self)["phong_size"] if materials.is_phong_material(self) else 0.0


def _set_size(self, value):
    if materials.is_phong_material(self):
        materials.set_params(self, phong_size=value)


PROPS = {
    "phong_approx_method": lambda: bpy.props.EnumProperty(
        name="Method", items=prefs.METHOD_ITEMS, get=_get_method, set=_set_method,
        description="Specular model of this Phong Approx material",
    ),
    "phong_approx_preview": lambda: bpy.props.EnumProperty(
        name="Preview", items=PREVIEW_ITEMS, get=_get_preview, set=_set_preview,
        description="Show the approximation, the exact highlight, or the error heatmap",
    ),
    "phong_approx_heatmap_gain": lambda: bpy.props.FloatProperty(
        name="Heatmap Gain", get=_get_gain, set=_set_gain, min=0.0, soft_max=1000.0,
        description="Gain applied to |approximation − exact| before the false-colour ramp",
    ),
    "phong_approx_phong_size": lambda: bpy.props.FloatProperty(
        name="n (Phong Size)", get=_get_size, set=_set_size, min=0.0, soft_min=1.0, soft_max=2000.0,
        description="POV-Ray's phong_size: the exponent of the highlight",
    ),
}

classes = ()


def register():
    for name, make in PROPS.items():
        setattr(bpy.types.Material, name, make())


def unregister():
    for name in PROPS:
        if hasattr(bpy.types.Material, name):
            delattr(bpy.types.Material, name)
