"""Cycles' other panoramas (fisheyes, mirror ball, cube-map face, central cylindrical) as POV-Ray
3.7's ``mesh_camera``: one camera ray per pixel, Cycles' own. Pure numpy, no bpy.

POV-Ray 3.7 has no projection like these (its ``fisheye`` is neither Cycles' equisolid nor its
sensor fit), but its experimental ``mesh_camera`` traces, for each pixel, a ray from a point of a
mesh along that triangle's normal. :func:`cycles_rays` computes Cycles' ray of every pixel centre
(intern/cycles kernel/camera/projection.h ``panorama_to_direction``; the view plane [0, 1]² offset
by the shift as for the equirectangular one, :mod:`.panorama`; the sensor fit of
blender/camera.cpp for the equisolid and polynomial fisheyes; the panorama camera matrix's axes:
Cycles' +X is the view direction −Z, its +Y the camera's −X, its +Z the camera's +Y, or for the
mirror ball +X, +Z, +Y), and :func:`sdl` writes a mesh with one triangle per pixel whose normal is
that ray:

* distribution 3 (by UV): POV-Ray 3.7.0 looks pixel (i, j from the top) up at u = i/W (the last
  column (W − 1.5)/W), v = 1 − j/H (the first row 1 − 0.5/H) — its pixel-centre offsets and clamps
  (``TracePixel::CreateCameraRay``); distribution 0 (face = pixel index) would give the first two
  rows the same face. Each pixel's triangle holds its (u, v) well inside in UV (UVs stay in [0, 1]:
  outside, POV-Ray 3.7.0 crashes), on its edge for the first column (u = 0);
* the triangle lies in the plane through the camera perpendicular to the ray, mapped so that its
  (u, v) point is the camera itself (the ray's origin is that point, barycentrically), and wound so
  that ``direction <0, 0, -1>`` (shoot against POV-Ray's face normal) sends it along the ray;
* a pixel where Cycles traces nothing (outside a fisheye's circle, a mirror ball's disc) gets a ray
  from beyond clip_end pointing away: with every object inside the clip shell it meets nothing
  (Cycles leaves such pixels empty).

The triangles are written about the origin and the mesh translated to the camera (POV-Ray stores
mesh vertices in single precision; the translation is applied in double). Measured against its
own perspective camera, such a mesh camera gives the same image bit for bit.
"""

from __future__ import annotations

import numpy as np

TYPES = ("FISHEYE_EQUIDISTANT", "FISHEYE_EQUISOLID", "FISHEYE_LENS_POLYNOMIAL", "MIRRORBALL",
         "EQUIANGULAR_CUBEMAP_FACE", "CENTRAL_CYLINDRICAL")
# the camera settings these read (Camera.*, Blender 4.x / 5.x)
PARAMS = ("fisheye_fov", "fisheye_lens", *(f"fisheye_polynomial_k{i}" for i in range(5)),
          "central_cylindrical_range_u_min", "central_cylindrical_range_u_max",
          "central_cylindrical_range_v_min", "central_cylindrical_range_v_max", "central_cylindrical_radius")


def is_mesh_camera(cam: dict) -> bool:
    return cam.get("type") == "PANO" and cam.get("panorama_type") in TYPES


def _sensor(cam: dict, width: int, height: int) -> tuple[float, float]:
    """Cycles' sensor width and height (mm) of a fisheye (blender/camera.cpp)."""
    xr = width * float(cam.get("pixel_aspect_x", 1.0))
    yr = height * float(cam.get("pixel_aspect_y", 1.0))
    fit = cam.get("sensor_fit", "AUTO")
    horizontal = xr > yr if fit == "AUTO" else fit == "HORIZONTAL"
    size = float(cam["sensor_height"] if fit == "VERTICAL" else cam["sensor_width"])
    return (size, size * yr / xr) if horizontal else (size * xr / yr, size)


def _fisheye(theta, u, v, r):
    """Cycles' ``fisheye_to_direction``: (H, W, 3) in its panorama axes."""
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.arccos(np.clip(np.where(r != 0, u / np.where(r != 0, r, 1), 0.0), -1, 1))
    phi = np.where(v < 0, -phi, phi)
    return np.stack([np.cos(theta), -np.cos(phi) * np.sin(theta), np.sin(phi) * np.sin(theta)], axis=-1)


def panorama_directions(cam: dict, u, v, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Cycles' ``panorama_to_direction`` at view-plane points (u, v): (directions in its panorama
    axes, valid), arrays of u's shape (+3)."""
    t = cam["panorama_type"]
    fov = float(cam.get("fisheye_fov", np.pi))
    if t == "FISHEYE_EQUIDISTANT":
        uu, vv = (u - 0.5) * 2, (v - 0.5) * 2
        r = np.hypot(uu, vv)
        return _fisheye(r * fov * 0.5, uu, vv, r), r <= 1.0
    if t in ("FISHEYE_EQUISOLID", "FISHEYE_LENS_POLYNOMIAL"):
        sw, sh = _sensor(cam, width, height)
        uu, vv = (u - 0.5) * sw, (v - 0.5) * sh
        r = np.hypot(uu, vv)
        if t == "FISHEYE_EQUISOLID":
            lens = float(cam["fisheye_lens"])
            ok = r <= 2 * lens * np.sin(fov * 0.25)
            theta = 2 * np.arcsin(np.clip(r / (2 * lens), -1, 1))
        else:
            k = [float(cam[f"fisheye_polynomial_k{i}"]) for i in range(5)]
            theta = -(k[0] + k[1] * r + k[2] * r**2 + k[3] * r**3 + k[4] * r**4)
            ok = np.abs(theta) <= 0.5 * fov
        return _fisheye(theta, uu, vv, r), ok
    if t == "MIRRORBALL":
        x, z = 2 * u - 1, 2 * v - 1
        ok = x * x + z * z <= 1.0
        y = -np.sqrt(np.maximum(1 - x * x - z * z, 0.0))
        n = np.stack([x, y, z], axis=-1)
        i = np.array([0.0, -1.0, 0.0])
        return 2 * (n @ i)[..., None] * n - i, ok
    if t == "EQUIANGULAR_CUBEMAP_FACE":
        a, b = np.tan((0.5 - u) * np.pi / 2), np.tan((v - 0.5) * np.pi / 2)
        d = np.stack([np.ones_like(a), a, b], axis=-1)
        return d, np.ones(u.shape, bool)
    if t == "CENTRAL_CYLINDRICAL":
        rad = float(cam["central_cylindrical_radius"])
        u0, u1 = -cam["central_cylindrical_range_u_min"], -cam["central_cylindrical_range_u_max"]  # scene/camera.cpp
        th = u0 + u * (u1 - u0)
        z0, z1 = cam["central_cylindrical_range_v_min"] / rad, cam["central_cylindrical_range_v_max"] / rad
        z = z0 + v * (z1 - z0)
        return np.stack([np.cos(th), np.sin(th), z], axis=-1), np.ones(u.shape, bool)
    raise ValueError(f"no mesh camera for a {t} panorama")


def cycles_rays(cam: dict, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(unit ray directions (H, W, 3) in Blender world space, rows from the top; valid (H, W)):
    Cycles' pixel-centre rays (module doc); zero where it traces nothing."""
    m3 = np.asarray(cam["matrix"], dtype=np.float64)[:3, :3]
    u = (np.arange(width) + 0.5) / width + float(cam.get("shift_x", 0.0))
    v = 1.0 - (np.arange(height) + 0.5) / height + float(cam.get("shift_y", 0.0))  # row 0 is the top
    U, V = np.meshgrid(u, v)
    d, ok = panorama_directions(cam, U, V, width, height)
    if cam["panorama_type"] == "MIRRORBALL":  # Cycles' axes (x, y, z) → the camera's (X, Z, Y)
        local = d @ np.stack([m3[:, 0], m3[:, 2], m3[:, 1]])
    else:  # (x, y, z) → (−Z, −X, Y)
        local = d @ np.stack([-m3[:, 2], -m3[:, 0], m3[:, 1]])
    n = np.linalg.norm(local, axis=-1, keepdims=True)
    ok = ok & (n[..., 0] > 0) & np.all(np.isfinite(local), axis=-1)
    return np.where(ok[..., None], local / np.where(n > 0, n, 1), 0.0), ok


def lookup_uv(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The (u per column, v per row) POV-Ray 3.7.0's distribution 3 looks each pixel up at (module doc)."""
    u = np.arange(width) / width
    u[-1] = (width - 1.5) / width
    v = 1.0 - np.arange(height) / height
    v[0] = 1.0 - 0.5 / height
    return u, v


def sdl(cam: dict, width: int, height: int, b2p) -> str:
    """The ``camera { mesh_camera … }`` of ``cam`` at ``width`` × ``height`` (module doc); ``b2p``:
    export_pov's Blender → POV-Ray axes."""
    d, ok = cycles_rays(cam, width, height)
    loc = np.asarray(cam["matrix"], dtype=np.float64)[:3, 3]
    fwd = b2p(-np.asarray(cam["matrix"], dtype=np.float64)[:3, 2])
    away = (2.0 * float(cam["clip_end"]) + 1.0) * fwd  # beyond the clip shell, pointing out of it
    dp = np.where(ok[..., None], b2p(d), fwd).reshape(-1, 3)
    t = np.where(np.abs(dp[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(dp, t)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(dp, e1)  # e1 × e2 = dp: the winding whose reversed normal is the ray
    centre = np.where(ok.reshape(-1, 1), 0.0, away[None, :])
    uc, vr = lookup_uv(width, height)
    a, b = 0.2 / width, 0.2 / height
    first = (np.arange(width * height) % width == 0)[:, None, None]
    offs = np.where(first, np.array([[0, -1], [1, 0], [0, 1]], float)[None], np.array([[-1, -1], [1, -1], [0, 1]], float)[None])
    verts = centre[:, None, :] + offs[:, :, :1] * e1[:, None, :] + offs[:, :, 1:] * e2[:, None, :]
    uv = np.stack([np.repeat(uc[None, :], height, 0).ravel(), np.repeat(vr[:, None], width, 1).ravel()], axis=1)
    uvs = uv[:, None, :] + offs * np.array([a, b])
    n = width * height
    at = ", ".join(f"{c:.17g}" for c in b2p(loc))
    # single precision is what POV-Ray keeps of a vertex; a UV's rounding moves the ray's origin by
    # its error over the triangle's UV size (0.2/W): 10 digits keep that below 1e-7 (the first
    # column's u = 0 is exact in any precision)
    vs = ",\n".join(["<%.8g,%.8g,%.8g>"] * (3 * n)) % tuple(verts.ravel().tolist())
    us = ",\n".join(["<%.10g,%.10g>"] * (3 * n)) % tuple(uvs.ravel().tolist())
    fs = ",".join(["<%d,%d,%d>"] * n) % tuple(range(3 * n))
    return (f"// Cycles' {cam['panorama_type'].lower()} panorama: one ray per pixel (core.mesh_camera)\n"
            f"#declare PA_CameraMesh = mesh2 {{\n  vertex_vectors {{ {3 * n},\n{vs} }}\n"
            f"  uv_vectors {{ {3 * n},\n{us} }}\n  face_indices {{ {n}, {fs} }}\n}}\n"
            f"camera {{\n  mesh_camera {{ 1 3 mesh {{ PA_CameraMesh translate <{at}> }} }}\n"
            f"  location <0, 0, 0>\n  direction <0, 0, -1>\n}}\n")
