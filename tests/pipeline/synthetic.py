"""Plain scene data (no bpy) for exporter and POV-Ray stage tests: one quad under a camera.

:func:`quad_objects` gives it as one world-space object (``objects``: easy to spoil in a test),
:func:`doc` turns that into a scene document (:mod:`phong_approx.core.scene_desc`), and
:func:`quad_scene` is both steps."""

from __future__ import annotations

import math

import numpy as np
from phong_approx.core import scene_desc


def camera(location=(0.0, 0.0, 5.0), lens=120.0, sensor_fit="AUTO", shift=(0.0, 0.0), kind="PERSP",
           ortho_scale=3.0, tilt_deg=0.0, aspect=(1.0, 1.0)):
    """A camera looking down −Z (optionally tilted about X), Blender conventions."""
    a = math.radians(tilt_deg)
    rot = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = location
    return {"name": "Camera", "type": kind, "matrix": m.tolist(), "lens": lens, "sensor_width": 36.0,
            "sensor_height": 24.0, "sensor_fit": sensor_fit, "shift_x": shift[0], "shift_y": shift[1],
            "ortho_scale": ortho_scale, "clip_start": 0.1, "clip_end": 100.0,
            "pixel_aspect_x": aspect[0], "pixel_aspect_y": aspect[1]}


def quad_scene(**kw) -> dict:
    """The quad as a scene document (see :func:`quad_objects` for the arguments)."""
    return doc(quad_objects(**kw))


def doc(draft: dict) -> dict:
    """A scene document from a draft with world-space ``objects`` (scene_desc.from_objects)."""
    return scene_desc.from_objects(draft, draft["objects"])


def quad_objects(material=None, lights=None, cam=None, size=2.0, normal=(0.0, 0.0, 1.0)):
    """A flat quad of half-size ``size`` in the z = 0 plane, two triangles, all corners shaded with
    ``normal`` (+Z: a plain flat quad; anything else: custom normals on a smooth quad)."""
    s = size
    verts = np.array([[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
    mat = {"name": "Quad", "source": "phong_approx", "pigment": [0.6, 0.4, 0.2], "ambient": 0.1,
           "diffuse": 0.5, "phong": 0.4, "phong_size": 20.0, "method": "exact"}
    mat.update(material or {})
    return {
        "version": 1, "source": "synthetic", "scene": "quad",
        "render": {"resolution_x": 9, "resolution_y": 9, "resolution_percentage": 100,
                   "pixel_aspect_x": 1.0, "pixel_aspect_y": 1.0},
        "camera": cam or camera(),
        "lights": lights if lights is not None else
        [{"name": "Key", "type": "POINT", "location": [0.6, 0.4, 3.0], "color": [0.9, 0.8, 0.7]}],
        "materials": [mat],
        "objects": [{"name": "Quad", "object_id": 1, "vertices": verts,
                     "normals": np.array([normal]) / np.linalg.norm(normal), "faces": faces,
                     "normal_indices": np.zeros((2, 3), dtype=np.int32),
                     "material": np.zeros(2, dtype=np.int32),
                     "smooth": np.full(2, tuple(normal) != (0.0, 0.0, 1.0))}],
        "warnings": [],
    }


def analytic(data, origins, dirs, pass_name="beauty"):
    """POV-Ray's shading of the quad (contract formula, with its N·L > 0 gate) along the given rays."""
    m = data["materials"][0]
    t = -origins[..., 2] / dirs[..., 2]
    p = origins + t[..., None] * dirs
    first = data["objects"][0] if "objects" in data else scene_desc.objects(data)[0]
    n = np.asarray(first["normals"][0], dtype=np.float64)
    nd = dirs @ n
    n_f = np.where(nd[..., None] > 0, -n, n)  # facing the viewer
    r = dirs - 2 * np.sum(dirs * n_f, -1, keepdims=True) * n_f
    pig = np.array(m["pigment"])
    out = np.zeros(origins.shape)
    if pass_name == "beauty":
        out += m["ambient"] * pig
    for li in data["lights"]:
        if li["type"] == "POINT":
            lv = np.asarray(li["location"]) - p
        else:
            lv = np.broadcast_to(np.asarray(li["direction"]), p.shape)
        lv = lv / np.linalg.norm(lv, axis=-1, keepdims=True)
        nl = np.sum(n_f * lv, -1)
        rl = np.maximum(np.sum(r * lv, -1), 0.0)
        lit = (nl > 0)[..., None]
        term = m["phong"] * (rl ** m["phong_size"])[..., None]
        if pass_name == "beauty":
            term = term + m["diffuse"] * pig * np.maximum(nl, 0)[..., None]
        out += np.where(lit, np.asarray(li["color"]) * term, 0.0)
    inside = (np.abs(p[..., 0]) < 2.0) & (np.abs(p[..., 1]) < 2.0)
    return out, inside
