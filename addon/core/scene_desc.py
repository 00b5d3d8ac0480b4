"""The scene description as plain data, without bpy: its types, save/load, frame size, clip range.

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


def crosses_clip(cam: dict, vertices) -> bool:
    """True when an object's vertices reach past the camera's clip range (its depth along the view
    axis below clip_start or above clip_end): Cycles clips it there, the exporter too."""
    m = np.asarray(cam["matrix"], dtype=np.float64)
    depth = (np.asarray(vertices, dtype=np.float64).reshape(-1, 3) - m[:3, 3]) @ -m[:3, 2]
    return bool(depth.size and (depth.min() < cam["clip_start"] or depth.max() > cam["clip_end"]))


def clip_warnings(data: dict) -> list[str]:
    """Objects crossing the camera's clip range (both renderers clip them: for the record)."""
    cam = data["camera"]
    return [f"object {display_name(o['name'])} crosses camera {display_name(cam['name'])}'s clip range "
            f"[{cam['clip_start']:g}, {cam['clip_end']:g}]: clipped there in both renderers"
            for o in data["objects"] if crosses_clip(cam, o["vertices"])]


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

def frame_size(data: dict, width: int | None = None) -> tuple[int, int]:
    """(W, H) for a render ``width`` pixels wide keeping the scene's frame shape (resolution × %)."""
    r = data["render"]
    w0 = r["resolution_x"] * r["resolution_percentage"] / 100.0
    h0 = r["resolution_y"] * r["resolution_percentage"] / 100.0
    if width is None:
        return max(1, round(w0)), max(1, round(h0))
    return int(width), max(1, int(math.floor(width * h0 / w0 + 0.5)))
