"""Cycles' equirectangular panorama as POV-Ray 3.7's ``spherical`` camera. Pure numpy, no bpy.

Cycles (intern/cycles: blender/camera.cpp, scene/camera.cpp, kernel/camera/projection.h), for pixel
i from the left and j from the bottom of a W×H frame, at the pixel centre (the render contract's):

* the view plane is [0, 1]² offset by the camera's shift: u = (i+½)/W + shift_x, v = (j+½)/H + shift_y;
* longitude λ = lon_min + u·(lon_max − lon_min), latitude β = lat_min + v·(lat_max − lat_min);
* in the camera object's axes (+X right, +Y up, −Z the view direction; the object's scale removed)
  the ray is d = cos β · h(λ) + sin β · Y with h(λ) = sin λ · X − cos λ · Z (λ = 0: straight ahead).

POV-Ray (source/core/render/tracepixel.cpp, SPHERICAL_CAMERA; ``angle H V`` in degrees, both ≥ 0):
x0 = (i+½)/W − ½, y0 = ½ − (jt+½)/H (jt from the top); a = y0·V, b = x0·H in radians; the
direction is turned by −a about ``right`` (Compute_Axis_Rotation_Transform), then by b about ``up``.
Written through b2p (Blender (x, y, z) → POV-Ray <x, z, y>, which flips handedness and with it the
sense of both rotations) with ``up`` = the camera's +Y, ``direction`` = the ray of the frame centre
(λc, βc) and ``right`` = h(λc + π/2), the first turn moves the direction along its meridian to
latitude βc + a and the second about the pole to longitude λc + b: with H = lon range, V = lat range
(degrees) that is Cycles' ray for every pixel, ranges off-centre included. ``direction`` is not
perpendicular to ``up`` when βc ≠ 0, on purpose: POV-Ray turns about the axes as given (it
normalizes the axis of each turn, and the ray at the end).

Clipping: a panoramic camera's ray starts at clip_start along itself and ends at clip_end
(``camera_sample_to_ray``): a shell of spheres about the camera, not planes (:func:`clip_sdl`).
"""

from __future__ import annotations

import numpy as np

EQUIRECTANGULAR = "EQUIRECTANGULAR"
KEYS = ("latitude_min", "latitude_max", "longitude_min", "longitude_max")


def is_panorama(cam: dict) -> bool:
    return cam.get("type") == "PANO"


def ranges(cam: dict) -> tuple[float, float, float, float]:
    """(lon_min, lon_max, lat_min, lat_max) with the camera's shift applied (radians)."""
    lon0, lon1 = float(cam["longitude_min"]), float(cam["longitude_max"])
    lat0, lat1 = float(cam["latitude_min"]), float(cam["latitude_max"])
    dlon, dlat = lon1 - lon0, lat1 - lat0
    sx, sy = float(cam.get("shift_x", 0.0)), float(cam.get("shift_y", 0.0))
    return lon0 + sx * dlon, lon1 + sx * dlon, lat0 + sy * dlat, lat1 + sy * dlat


def check(cam: dict) -> str | None:
    """Why POV-Ray cannot show this panorama, or None: an equirectangular one by its spherical
    camera (this module), the others of :data:`.mesh_camera.TYPES` by its mesh camera."""
    from . import mesh_camera

    if cam.get("panorama_type") in mesh_camera.TYPES:
        return None
    if cam.get("panorama_type") != EQUIRECTANGULAR:
        return f"a {str(cam.get('panorama_type', '?')).lower().replace('_', ' ')} panorama"
    lon0, lon1, lat0, lat1 = ranges(cam)
    if not (lon1 > lon0 and lat1 > lat0):
        return "an equirectangular panorama with an empty or reversed latitude or longitude range " \
               "(POV-Ray's spherical camera takes no negative angle)"
    return None


def _h(m3, lam):
    """h(λ) of the module doc in world space (m3: the camera's rotation, columns X, Y, Z)."""
    return np.sin(lam) * m3[:, 0] - np.cos(lam) * m3[:, 2]


def spherical_vectors(cam: dict) -> dict:
    """location, direction, right, up (Blender world space) and the angles H, V (degrees) of the
    POV-Ray spherical camera that traces Cycles' rays (module doc)."""
    m = np.asarray(cam["matrix"], dtype=np.float64)
    m3 = m[:3, :3]
    lon0, lon1, lat0, lat1 = ranges(cam)
    lc, bc = (lon0 + lon1) / 2, (lat0 + lat1) / 2
    return {"location": m[:3, 3].copy(), "direction": np.cos(bc) * _h(m3, lc) + np.sin(bc) * m3[:, 1],
            "right": _h(m3, lc + np.pi / 2), "up": m3[:, 1].copy(),
            "h_angle": float(np.degrees(lon1 - lon0)), "v_angle": float(np.degrees(lat1 - lat0))}


def cycles_rays(cam: dict, width: int, height: int) -> np.ndarray:
    """Unit ray directions (H, W, 3), rows from the top, of Cycles' equirectangular camera (module doc)."""
    m3 = np.asarray(cam["matrix"], dtype=np.float64)[:3, :3]
    lon0, lon1, lat0, lat1 = ranges(cam)
    u = (np.arange(width) + 0.5) / width
    v = 1.0 - (np.arange(height) + 0.5) / height  # row 0 is the top: j from the bottom = H−1−row
    lam = (lon0 + u * (lon1 - lon0))[None, :, None]
    beta = (lat0 + v * (lat1 - lat0))[:, None, None]
    return np.cos(beta) * _h(m3, lam) + np.sin(beta) * m3[:, 1]


def _rotate(v, axis, angle):
    """POV-Ray's Compute_Axis_Rotation_Transform applied to row vectors (v·M), in POV-Ray coordinates."""
    k = axis / np.linalg.norm(axis)
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return v * c + np.cross(k, v) * s + k * (v @ k)[..., None] * (1 - c)


def povray_rays(sv: dict, width: int, height: int) -> np.ndarray:
    """Unit ray directions (H, W, 3), Blender world space, rows from the top, that POV-Ray's spherical
    camera traces for :func:`spherical_vectors` ``sv`` — its own formula, in its own coordinates."""
    swap = [0, 2, 1]  # b2p and back
    d, r, up = (np.asarray(sv[k], np.float64)[swap] for k in ("direction", "right", "up"))
    x0 = (np.arange(width) + 0.5) / width - 0.5
    y0 = 0.5 - (np.arange(height) + 0.5) / height
    X, Y = np.meshgrid(x0, y0)
    a, b = Y * np.radians(sv["v_angle"]), X * np.radians(sv["h_angle"])
    v1 = _rotate(np.broadcast_to(d, a.shape + (3,)), r, -a)
    ray = _rotate(v1, up, b)
    ray = ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    return ray[..., swap]


def clip_sdl(cam: dict, b2p, vec) -> str:
    """``clipped_by`` the shell clip_start ≤ distance ≤ clip_end about the camera (module doc)."""
    c = vec(b2p(np.asarray(cam["matrix"], dtype=np.float64)[:3, 3]))
    return (f"clipped_by {{ intersection {{ sphere {{ {c}, {float(cam['clip_end']):.17g} }} "
            f"sphere {{ {c}, {float(cam['clip_start']):.17g} inverse }} }} }}")


def crossing_clip(doc: dict, world_bounds, world_vertices) -> np.ndarray:
    """Per instance (I,) bool: it reaches nearer than clip_start or farther than clip_end from the
    camera. ``world_bounds(doc)``: the instances' world boxes; ``world_vertices(i)``: instance i's
    vertices in world space. Farther: exact (the farthest point of a mesh is a vertex), for the
    instances whose box reaches past clip_end; nearer: from the box (a box within clip_start of the
    camera is clipped, at worst a clip that cuts nothing)."""
    cam = doc["camera"]
    loc = np.asarray(cam["matrix"], dtype=np.float64)[:3, 3]
    lo, hi = world_bounds(doc)
    if not len(lo):
        return np.zeros(0, dtype=bool)
    near = np.linalg.norm(np.clip(loc, lo, hi) - loc, axis=1)
    far = np.linalg.norm(np.maximum(np.abs(lo - loc), np.abs(hi - loc)), axis=1)
    out = near < cam["clip_start"]
    for i in np.nonzero((far > cam["clip_end"]) & ~out)[0]:
        out[i] = np.linalg.norm(world_vertices(int(i)) - loc, axis=1).max() > cam["clip_end"]
    return out
