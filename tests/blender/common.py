"""Shared helpers for the Blender-side test scripts (run as subprocesses: `python script.py ...`).

They use only bpy, so they run under every test interpreter (.venv with bpy 5.0, .venv-bpy42).
"""

from __future__ import annotations

import json
import os
import sys

import bpy


def log(*a):
    print("[blender]", *a, file=sys.stderr, flush=True)


def reset():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def install_addon(zip_path: str):
    """Install and enable the built zip in the user_default repository (BLENDER_USER_RESOURCES
    must point at a temp dir); returns the add-on's package module."""
    import importlib

    if not os.environ.get("BLENDER_USER_RESOURCES"):
        raise SystemExit("BLENDER_USER_RESOURCES must be set to a temp dir before installing the add-on")
    res = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True
    )
    if res != {"FINISHED"}:
        raise SystemExit(f"package_install_files({zip_path}) returned {res}")
    return importlib.import_module("bl_ext.user_default.phong_approx")


def engine_eevee() -> str:
    items = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    return "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in items else "BLENDER_EEVEE"


def setup_render(scene, width: int, height: int, aovs=(), engine="CYCLES"):
    """The registered comparison settings (team CONTEXT): Cycles CPU, 1 sample, pixel centres."""
    scene.render.engine = engine
    if engine == "CYCLES":
        c = scene.cycles
        c.device = "CPU"
        c.samples = 1
        c.use_denoising = False
        c.filter_width = 0.01
        c.max_bounces = 0
        c.use_adaptive_sampling = False
    scene.render.resolution_x = width
    scene.render.resolution_y = height
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    vs = scene.view_settings
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    if scene.world is None:
        scene.world = bpy.data.worlds.new("black")
    scene.world.color = (0.0, 0.0, 0.0)
    if scene.world.node_tree is not None:
        for n in scene.world.node_tree.nodes:
            if n.type == "BACKGROUND":
                n.inputs["Strength"].default_value = 0.0
    im = scene.render.image_settings
    if hasattr(im, "media_type"):  # 5.0
        im.media_type = "MULTI_LAYER_IMAGE"
    im.file_format = "OPEN_EXR_MULTILAYER"
    im.color_depth = "32"
    im.exr_codec = "ZIP"
    vl = scene.view_layers[0]
    have = {a.name for a in vl.aovs}
    for name, kind in aovs:
        if name not in have:
            a = vl.aovs.add()
            a.name = name
            a.type = kind


def render_to(scene, path: str):
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    if not os.path.exists(path):
        raise SystemExit(f"render did not write {path}")


def ortho_camera(scene, location=(0.0, 0.0, 5.0), scale=2.0):
    cam_data = bpy.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = scale
    cam = bpy.data.objects.new("cam", cam_data)
    cam.location = location
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def write_json(path, obj):
    with open(path, "w") as f:
        json.dump(obj, f, indent=1)


class Layout:
    """Records what a panel or menu draws: the add-on's draw functions run for real on this recorder
    (background bpy draws no UI, so no UILayout exists). Each call is checked against Blender's
    RNA as a real layout would check it: the operator exists, the property is one of the data's,
    the icon is one of Blender's.

    ``items``: ["operator", idname, text], ["menu_enum", idname, prop], ["prop", type, name],
    ["label", text], ["menu", idname], ["ramp", node name]; ``ops``: each operator button's
    properties as the draw function set them, {"idname", "text", "props"}."""

    ICONS = set(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())

    def __init__(self):
        self.items, self.ops = [], []
        self.layout = self  # drawn as a panel's or menu's `self`

    def _icon(self, icon):
        if icon and icon not in self.ICONS:
            raise ValueError(f"icon {icon!r} is not one of Blender's")

    @staticmethod
    def _op(idname):
        mod, name = idname.split(".")
        op = getattr(getattr(bpy.ops, mod), name)
        op.get_rna_type()  # KeyError/RuntimeError for an operator that does not exist
        return op

    def operator(self, idname, text="", icon="", **_kw):
        self._icon(icon)
        rna = self._op(idname).get_rna_type().properties
        self.items.append(["operator", idname, text])
        rec = {"idname": idname, "text": text, "props": {}}
        self.ops.append(rec)

        class Props:
            def __setattr__(self, k, v):
                if k not in rna:
                    raise AttributeError(f"{idname} has no property {k!r}")
                rec["props"][k] = v

        return Props()

    def operator_menu_enum(self, idname, prop, text="", icon=""):
        self._icon(icon)
        if prop not in self._op(idname).get_rna_type().properties:
            raise AttributeError(f"{idname} has no property {prop!r}")
        self.items.append(["menu_enum", idname, prop])

    def prop(self, data, name, text="", icon="", **_kw):
        self._icon(icon)
        if name not in data.bl_rna.properties:
            raise AttributeError(f"{data!r} has no property {name!r}")
        self.items.append(["prop", type(data).__name__, name])

    def template_color_ramp(self, data, name, **_kw):
        if name not in data.bl_rna.properties:
            raise AttributeError(f"{data!r} has no property {name!r}")
        self.items.append(["ramp", data.name])

    def label(self, text="", icon=""):
        self._icon(icon)
        self.items.append(["label", text])

    def menu(self, idname, text="", icon=""):
        self._icon(icon)
        if not hasattr(bpy.types, idname):
            raise AttributeError(f"no menu {idname!r}")
        self.items.append(["menu", idname])

    def box(self):
        return self

    row = column = split = lambda self, **_kw: self

    def separator(self, **_kw):
        pass


def zip_out_args():
    """The scenarios' usual arguments: --zip ZIP (the built extension) and --out DIR (made)."""
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--zip", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    return a
