"""Image textures on Base Color, on Blender's side (bpy): which set-ups are compared, and their texels.

:func:`find` follows a colour socket (a Principled BSDF's Base Color, a Diffuse BSDF's Color) back
to a supported set-up: an Image Texture node's Color, directly or through a Mix (colour; the
legacy MixRGB too) whose blend is MIX or MULTIPLY, whose factor is constant and whose other input
is a constant colour; its Vector input unlinked (the active render UV map) or from a UV Map node or
a Texture Coordinate node's UV. It returns a :class:`Found` (``status`` "texture", "missing" or
"flat" with why) or None when the socket is not linked. :func:`convert` turns a found texture into
the converted 16-bit linear PNG (:mod:`phong_approx.core.textures`). :func:`uv_corners` reads a
mesh's UV map per triangle corner. :func:`add_texture_node` gives a comparison material the
Image Texture node that reads the converted file (Closest, Repeat, Non-Color).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..core import textures
from ..core.untrusted import display_name


@dataclass
class Found:
    status: str  # "texture", "missing" (its file is not there) or "flat" (not a supported set-up)
    image: object = None
    uv_map: str = ""  # "" = the mesh's active render UV map
    mix: dict | None = None
    why: str = ""
    extra: dict = field(default_factory=dict)


def _from(link):
    return link.from_node, link.from_socket


def _sock(node, *names):
    for n in names:
        for s in node.inputs:
            if s.identifier == n or s.name == n:
                if s.enabled if hasattr(s, "enabled") else True:
                    return s
    return None


def _mix_parts(node):
    """(factor socket, A socket, B socket, blend) of a Mix (colour) or legacy MixRGB node, or None."""
    if node.type == "MIX_RGB":
        return node.inputs["Fac"], node.inputs["Color1"], node.inputs["Color2"], node.blend_type
    if node.type == "MIX" and getattr(node, "data_type", "") == "RGBA" and node.factor_mode == "UNIFORM":
        return _sock(node, "Factor_Float"), _sock(node, "A_Color"), _sock(node, "B_Color"), node.blend_type
    return None


def find(socket) -> Found | None:
    """The set-up feeding ``socket`` (module doc), or None when nothing is linked to it."""
    if socket is None or not socket.is_linked:
        return None
    node, out = _from(socket.links[0])
    mix = None
    if node.type in ("MIX_RGB", "MIX"):
        parts = _mix_parts(node)
        if parts is None:
            return Found("flat", why=f"a {node.type} node that is not a colour mix")
        fac, a, b, blend = parts
        if blend not in ("MIX", "MULTIPLY") or fac.is_linked or (a.is_linked == b.is_linked):
            return Found("flat", why="a Mix node other than MIX/MULTIPLY of one texture with a constant colour")
        tex_sock = a if a.is_linked else b
        const = b if a.is_linked else a
        mix = {"blend": blend, "factor": float(min(max(fac.default_value, 0.0), 1.0)),
               "color": [float(c) for c in const.default_value[:3]], "texture_is": "A" if a.is_linked else "B"}
        node, out = _from(tex_sock.links[0])
    if node.type != "TEX_IMAGE" or out.name != "Color":
        return Found("flat", why="a texture or node other than an image's colour")
    img = node.image
    if img is None:
        return Found("flat", why="an Image Texture node without an image")
    if img.source not in ("FILE", "GENERATED"):
        return Found("flat", why=f"image {display_name(img.name)} is a {img.source.lower()} (single images only)")
    if getattr(node, "projection", "FLAT") != "FLAT":
        return Found("flat", why=f"image {display_name(img.name)} has {node.projection.lower()} projection")
    uv = ""
    vec = node.inputs["Vector"]
    if vec.is_linked:
        vnode, vout = _from(vec.links[0])
        if vnode.type == "UVMAP" and not vnode.from_instancer:
            uv = vnode.uv_map
        elif not (vnode.type == "TEX_COORD" and vout.name == "UV" and not vnode.from_instancer):
            return Found("flat", why=f"image {display_name(img.name)} on coordinates other than a UV map")
    space = img.colorspace_settings.name
    if space not in textures.SRGB_SPACES + textures.LINEAR_SPACES:
        return Found("flat", why=f"image {display_name(img.name)} in colour space {display_name(space)}")
    if img.source == "FILE" and img.packed_file is None and not img.packed_files:
        import bpy

        from . import external_paths

        path = img.filepath_raw
        if not path or not os.path.isfile(bpy.path.abspath(path, library=img.library)):
            blocked = external_paths.BLOCKED.get(("images", img.name))
            where = f"{display_name(blocked)}, outside the file's folder" if blocked else \
                display_name(path) if path else "no path"
            return Found("missing", image=img, why=f"image {display_name(img.name)} not found ({where})")
    return Found("texture", image=img, uv_map=uv, mix=mix)


def convert(found: Found, max_texels: int = textures.MAX_TEXELS) -> tuple[bytes, list] | tuple[str, str]:
    """(PNG bytes, per-channel max) of the found texture (:func:`phong_approx.core.textures.convert`),
    or (kind, message) why not: "missing" (Blender cannot read it), "flat" (over ``max_texels``)."""
    img = found.image
    w, h = (int(v) for v in img.size)
    name = display_name(img.name)
    if w * h == 0:
        try:
            img.reload()
        except RuntimeError:
            pass
        w, h = (int(v) for v in img.size)
    if w * h == 0:
        return "missing", f"image {name} not found (Blender cannot read it)"
    if w * h > max_texels:
        return "flat", (f"image {name} is {w} × {h} texels, over the texture limit of {max_texels:,} texels: "
                        "its material's Base Color socket value is used")
    px = np.empty(w * h * img.channels, dtype=np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, img.channels)
    if img.channels < 3:
        px = np.repeat(px[..., :1], 3, axis=2)
    # a float buffer is already scene linear (Blender converted it on load); bytes are as stored
    srgb = img.colorspace_settings.name in textures.SRGB_SPACES and not img.is_float
    rgb16 = textures.convert(px, srgb, found.mix)
    return textures.png16(rgb16), textures.texel_max(rgb16)


def uv_corners(mesh, uv_name: str, tri_loops) -> np.ndarray:
    """(T, 3, 2) float32 UVs of the triangles' corners (``tri_loops`` (T, 3)) from UV map ``uv_name``
    ("" = the active render one); zeros when the mesh lacks it (Cycles then reads (0, 0) too)."""
    layers = mesh.uv_layers
    layer = layers.get(uv_name) if uv_name else next((u for u in layers if u.active_render), None)
    t = np.asarray(tri_loops).reshape(-1, 3)
    if layer is None:
        return np.zeros((len(t), 3, 2), np.float32)
    n = len(mesh.loops)
    uv = np.empty(n * 2, dtype=np.float32)
    if hasattr(layer, "uv"):
        layer.uv.foreach_get("vector", uv)
    else:
        layer.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2)[t]


def add_texture_node(nt, path: str, uv_map: str, loc=(-1200, 300)):
    """An Image Texture node reading the converted file ``path`` (Closest, Repeat, Non-Color) on
    ``uv_map`` (a UV Map node; "" = the active render map); returns its Color output."""
    import bpy

    img = bpy.data.images.load(path, check_existing=False)
    img.colorspace_settings.name = "Non-Color"
    img.alpha_mode = "NONE"
    if hasattr(img, "use_half_precision"):  # 16 bits read as half floats would round them
        img.use_half_precision = False
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.name = tex.label = "PA Texture"
    tex.image, tex.interpolation, tex.extension, tex.projection = img, "Closest", "REPEAT", "FLAT"
    tex.location = loc
    uv = nt.nodes.new("ShaderNodeUVMap")
    uv.name = uv.label = "PA UV"
    uv.uv_map = uv_map
    uv.location = (loc[0] - 250, loc[1])
    nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
    return tex.outputs["Color"]


def material_texture(material, socket, files: dict, max_texels: int = textures.MAX_TEXELS):
    """(texture record or None, warnings, kind) for ``material`` whose pigment ``socket`` gives
    (``scene_data.colour_socket``): a supported texture is converted
    once (its PNG added to ``files`` under a name :func:`phong_approx.core.textures.file_name` makes)
    and kind is "texture"; "missing" (its own warning), "flat" (the caller's flattened warning) or
    None (nothing linked)."""
    found = find(socket)
    if found is None or found.status == "flat":
        return None, [], None if found is None else "flat"
    mname = display_name(material.name)
    if found.status == "missing":
        return None, [f"{found.why}: material {mname} uses its Base Color socket's value"], "missing"
    got = convert(found, max_texels)
    if isinstance(got[0], str):
        kind, msg = got
        return None, [f"material {mname}: {msg}" if kind == "flat" else f"{msg}: material {mname} uses its "
                      "Base Color socket's value"], kind
    png, top = got
    name = textures.file_name(len(files))
    files[name] = png
    return {"file": name, "uv_map": found.uv_map, "max": top, "image": found.image.name}, [], "texture"
