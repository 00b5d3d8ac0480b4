"""Image textures on Base Color, both renderers reading ONE converted file. Pure Python (numpy, zlib).

The extraction converts each supported image once (:func:`convert`): its texels to linear RGB
(sRGB decoded with the sRGB transfer function, a Non-Color / linear image kept as it is), the
constant Mix or Multiply of its material baked in (:func:`bake_mix`, Blender's MixRGB formulas),
clamped to [0, 1] and quantized to 16 bits, written as a PNG (:func:`png16`) named by us
(:func:`file_name`: ``tex_000.png``, never a name from the .blend). POV-Ray reads it with
``uv_mapping`` + ``image_map { png … gamma 1.0 }`` without interpolation (:func:`pigment_sdl`); the
Blender comparison material reads the same file with an Image Texture node (Closest, Repeat,
Non-Color). Both pick the texel under the UV, so both shade with the same pigment (eq. 1's C).
"""

from __future__ import annotations

import re
import struct
import zlib

import numpy as np

from .palette import srgb_to_linear  # Blender's "sRGB" colour space decoded

MAX_TEXELS = 4096 * 4096  # per image (width × height), by default: a larger image is a message
NAME_RE = re.compile(r"tex_[0-9]{3,6}\.png")
LINEAR_SPACES = ("Non-Color", "Raw", "Linear", "Linear Rec.709", "Linear CIE-XYZ E", "Generic Data")
SRGB_SPACES = ("sRGB",)


def file_name(k: int) -> str:
    return f"tex_{int(k):03d}.png"


def is_texture_name(name) -> bool:
    """True for a name :func:`file_name` makes (what the SDL and the job folders may hold)."""
    return isinstance(name, str) and NAME_RE.fullmatch(name) is not None


def bake_mix(tex, mix: dict | None) -> np.ndarray:
    """The Mix node's result per texel: ``mix`` = {"blend": "MIX" | "MULTIPLY", "factor": f,
    "color": constant RGB, "texture_is": "A" | "B"} (Blender's MixRGB: MIX a(1−f) + b·f, MULTIPLY
    a(1−f) + a·b·f), or the texture itself (None)."""
    tex = np.asarray(tex)
    if not mix:
        return tex
    c = np.asarray(mix["color"], dtype=tex.dtype if tex.dtype.kind == "f" else np.float64)[:3]
    a, b = (tex, c) if mix["texture_is"] == "A" else (c, tex)
    f = float(mix["factor"])
    if mix["blend"] == "MIX":
        return a * (1.0 - f) + b * f
    if mix["blend"] == "MULTIPLY":
        return a * (1.0 - f) + a * b * f
    raise ValueError(f"blend {mix['blend']!r}: only MIX and MULTIPLY are baked")


def convert(pixels, srgb: bool, mix: dict | None = None) -> np.ndarray:
    """(H, W, 3) uint16, rows top first (a PNG's order), of Blender-ordered ``pixels`` (H, W, ≥3
    floats, bottom row first): decoded when ``srgb``, mixed, clamped to [0, 1], quantized. In
    float32 (24 bits, for a 16-bit result): a 4096² image is 200 MB of it, not 400."""
    p = np.clip(np.asarray(pixels, dtype=np.float32)[::-1, :, :3], 0.0, 1.0)
    if srgb:
        q = p * np.float32(255.0)
        k = np.rint(q)
        if float(np.abs(q - k).max(initial=0.0)) < 1e-3:  # an 8-bit image (k/255): a table of 256
            lin = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)[k.astype(np.uint8)]
        else:
            lin = srgb_to_linear(p).astype(np.float32)
        del q, k
    else:
        lin = p
    out = bake_mix(lin, mix) if mix else lin
    return np.rint(np.clip(out, 0.0, 1.0) * np.float32(65535.0)).astype(np.uint16)


def png16(rgb16) -> bytes:
    """A 16-bit RGB PNG of (H, W, 3) uint16 (no gamma chunk: the readers are told gamma 1.0)."""
    a = np.asarray(rgb16, dtype=">u2")
    h, w = a.shape[:2]
    rows = np.zeros((h, 1 + w * 6), dtype=np.uint8)  # each row: filter type 0, then its big-endian samples
    rows[:, 1:] = a.reshape(h, w * 3).view(np.uint8).reshape(h, w * 6)
    raw = rows.tobytes()

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 1)) + chunk(b"IEND", b""))


def texel_max(rgb16) -> list[float]:
    """Per channel, the largest value of the converted texture (the export's pass bound)."""
    a = np.asarray(rgb16).reshape(-1, 3)
    return [float(v) / 65535.0 for v in a.max(axis=0)] if len(a) else [0.0, 0.0, 0.0]


def pigment_sdl(texture: dict) -> str:
    """POV-Ray's pigment for a converted texture: the mesh2's UVs, the file's texels as they are
    (gamma 1.0), no interpolation (the nearest texel, as Blender's Closest), repeated."""
    name = texture.get("file")
    if not is_texture_name(name):
        raise ValueError(f"texture file {name!r}: not a name the extraction makes")
    return f'pigment {{ uv_mapping image_map {{ png "{name}" gamma 1.0 map_type 0 }} }}'


def texture_job(meta: dict, files: dict, folder) -> dict:
    """Material name → {"path", "uv_map"} of its converted Base Color image (``files``: the scene
    data's, name → bytes), each written once into ``folder``: what the Blender side's comparison
    material reads (``render_contract.prepare_*``), the file POV-Ray reads."""
    from pathlib import Path

    out = {}
    for m in meta.get("materials", []):
        t = m.get("texture")
        if not t or m.get("name") is None or not is_texture_name(t.get("file")) or t["file"] not in files:
            continue
        path = Path(folder) / t["file"]
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(files[t["file"]])
        out[m["name"]] = {"path": str(path), "uv_map": str(t.get("uv_map") or "")}
    return out
