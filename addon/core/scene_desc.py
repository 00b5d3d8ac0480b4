"""The scene description as plain data, without bpy: its types, save/load, frame size, clip check.

The description itself is gathered from Blender by :mod:`phong_approx.blender.scene_data` (see its
module doc for the keys) and written as POV-Ray SDL by :mod:`phong_approx.core.export_pov`; the
comparison pipeline and the extension's operators share both.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .untrusted import display_name

FORMAT_VERSION = 1


class SceneDataError(Exception):
    """A scene that cannot be read or described (the message names the file/object)."""


def clip_warnings(data: dict) -> list[str]:
    """Objects crossing the camera's clip range: Blender clips them, POV-Ray has no clipping."""
    cam = data["camera"]
    m = np.asarray(cam["matrix"], dtype=np.float64)
    fwd, loc = -m[:3, 2], m[:3, 3]
    out = []
    for o in data["objects"]:
        depth = (np.asarray(o["vertices"]) - loc) @ fwd
        if depth.size and (depth.min() < cam["clip_start"] or depth.max() > cam["clip_end"]):
            out.append(f"object {display_name(o['name'])} crosses camera {display_name(cam['name'])}'s clip range "
                       f"[{cam['clip_start']:g}, {cam['clip_end']:g}]: Blender clips it, POV-Ray does not, "
                       "so the renders differ there")
    return out


# --- persistence -----------------------------------------------------------------------------

ARRAY_KEYS = ("vertices", "normals", "faces", "normal_indices", "material", "smooth")


def save(data: dict, out_dir) -> Path:
    """Write ``scene.json`` (everything but big arrays) and ``arrays.npz`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {k: v for k, v in data.items() if k != "objects"}
    meta["objects"] = []
    arrays = {}
    for i, o in enumerate(data["objects"]):
        meta["objects"].append({k: v for k, v in o.items() if k not in ARRAY_KEYS})
        for k in ARRAY_KEYS:
            arrays[f"o{i}_{k}"] = np.asarray(o[k])
    np.savez_compressed(out / "arrays.npz", **arrays)
    (out / "scene.json").write_text(json.dumps(meta, indent=1))
    return out


def load(in_dir) -> dict:
    d = Path(in_dir)
    try:
        meta = json.loads((d / "scene.json").read_text())
        arrays = np.load(d / "arrays.npz")
    except (OSError, ValueError) as e:
        raise SceneDataError(f"{d}: cannot read scene data: {e}") from None
    for i, o in enumerate(meta["objects"]):
        for k in ARRAY_KEYS:
            o[k] = arrays[f"o{i}_{k}"]
    return meta


# --- frame size ------------------------------------------------------------------------------

MAX_SIDE = 16384  # pixels, each side of a frame
MAX_PIXELS = 1 << 26  # pixels in all (64 Mpx: the pipeline's 26-part float EXR is then ~7 GB)


class FrameTooLarge(SceneDataError):
    """A frame beyond :data:`MAX_SIDE` a side or the pixel limit: the message names both and the fix."""


def check_frame(w: int, h: int, what: str, fix: str, max_pixels: int = MAX_PIXELS) -> tuple[int, int]:
    """(w, h), or :class:`FrameTooLarge` naming ``what`` made the frame and ``fix`` (the option or
    setting that changes it): a file framed 4 × 65536 would otherwise render 320 × 5,242,880 pixels."""
    if w > MAX_SIDE or h > MAX_SIDE or w * h > max_pixels:
        raise FrameTooLarge(f"{what} gives a frame of {w} × {h} pixels, beyond the limit of {MAX_SIDE} pixels a side "
                            f"and {max_pixels:,} pixels in all; {fix}")
    return w, h


def frame_size(data: dict, width: int | None = None, fix: str | None = None,
               max_pixels: int = MAX_PIXELS) -> tuple[int, int]:
    """(W, H) for a render ``width`` pixels wide keeping the scene's frame shape (resolution × %),
    held to :func:`check_frame` (``fix``: what the message tells the user to change)."""
    r = data["render"]
    w0 = r["resolution_x"] * r["resolution_percentage"] / 100.0
    h0 = r["resolution_y"] * r["resolution_percentage"] / 100.0
    shape = (f"the scene's frame shape ({r['resolution_x']} × {r['resolution_y']} at "
             f"{r['resolution_percentage']} %)")
    if width is None:
        w, h = max(1, round(w0)), max(1, round(h0))
        return check_frame(w, h, shape, fix or "lower the scene's resolution or its percentage", max_pixels)
    w, h = int(width), max(1, int(math.floor(width * h0 / w0 + 0.5)))
    return check_frame(w, h, f"{shape} at {width} pixels wide", fix or "give both sides", max_pixels)
