"""Scene data (:mod:`phong_approx.blender.scene_data`) → POV-Ray 3.7 SDL + .ini. Pure Python, no bpy.

:func:`write_pov` ``(scene_data, out_dir, pass_name, width, height, antialias=False)`` writes
``<pass>.pov``, ``<pass>.ini`` and ``<pass>.json`` (the scale S and the settings) into ``out_dir``, plus
``.povray/3.7/povray.conf`` (I/O confined to the folder when POV-Ray is run with ``HOME`` set to it, as
:mod:`phong_approx.core.povray_run` does), and returns ``dict(pov=Path, ini=Path, scale=float)``.
The job runs with plain ``povray <pass>.ini`` from that folder.

Conventions (see also ``povray/README.md``):

* Coordinates: Blender (x, y, z) → POV-Ray <x, z, y> everywhere. Swapping y and z turns Blender's
  right-handed z-up frame into POV-Ray's left-handed y-up one with the same geometry; since the camera
  is written as explicit location/direction/right/up vectors, POV-Ray's ray for pixel (i, j) is
  ``direction + x0·right + y0·up`` with x0 = (i+½)/W − ½, y0 = ½ − (j+½)/H (tracepixel.cpp), exactly
  Cycles' pixel-centre ray when those vectors span Cycles' view plane at distance 1.
* Camera (Cycles' ``blender_camera_viewplane``): with xr = W·pixel_aspect_x, yr = H·pixel_aspect_y,
  fit = horizontal for HORIZONTAL, vertical for VERTICAL, and for AUTO horizontal iff xr > yr;
  F = sensor/lens (sensor_width unless VERTICAL) for perspective, F = ortho_scale for orthographic.
  The fitted dimension spans F, the other F·(ratio), and the shift offsets the view plane by
  (shift_x·F, shift_y·F): an off-axis direction (perspective) or a moved location (orthographic,
  which also starts its rays at clip_start, as Blender does).
* Geometry: one ``mesh2`` per object with vertex_vectors / normal_vectors / face_indices /
  normal_indices (POV-Ray interpolates mesh normals barycentrically, Mesh::Smooth_Mesh_Normal, like
  Cycles), a texture_list with one texture per material, ``no_shadow``. POV-Ray turns a triangle
  with three equal normals into a flat one (its geometric normal): where those normals are not the
  geometric normal (custom normals) :func:`keep_smooth_normals` spreads them by 2e-5 rad.
* Clip range: an object reaching past the camera's clip_start or clip_end is ``clipped_by`` the two
  planes at those depths (:func:`clip_sdl`), as Cycles clips it.
* Shading, eq. (1) as POV-Ray computes it: finish with every value explicit — ambient a, emission 0,
  diffuse d, brilliance 1, phong p, phong_size n, specular 0, roughness, metallic 0, reflection 0,
  crand 0; ``global_settings { assumed_gamma 1.0 ambient_light 1/S }``. Pass ``beauty``: the full
  colour; pass ``specular``: ambient 0, diffuse 0, the phong term alone.
* Lights: the light-type spec's SDL (:mod:`phong_approx.core.lights`): point → ``light_source`` at
  its position; sun → ``parallel`` light from the sun direction with ``point_at`` the origin; spot
  and each area sub-light → ``spotlight`` (radius, falloff, tightness); colour per the contract
  divided by S; no fade.
* Scale: 16-bit PNG holds [0, 1]; S ≥ 1 is an upper bound of the pass's values
  (max over materials of ambient·max(pigment) + Σ lights max(colour)·(diffuse·max(pigment) + phong),
  or Σ max(colour)·phong for the specular pass). Every light and the ambient light are divided by S,
  and the reader (the pipeline's ``render_povray.load_image``, the extension's compare) multiplies back.
* Untrusted input (:func:`check_scene`, run first): names reach the SDL only as one-line ``//``
  comment bodies encoded by :func:`phong_approx.core.untrusted.sdl_comment`, never as identifiers or
  strings, so no name can add to or change the scene. A value that is not finite (camera, light,
  material, vertex, normal), a negative colour or finish value (POV-Ray's PNG cannot hold what it
  would give), a zero normal, an index out of range or a scale that overflows is an
  :class:`ExportError` naming the object; zero-area triangles (invisible in both renderers) and objects
  without triangles are left out; phong_size is clamped to N_MIN = 2^-10 as the node groups do.
* Pass ``id`` (:data:`ID_PASS`, for :mod:`phong_approx.core.coverage`): each object one flat unlit
  colour id/65535 (its ``object_id``), no lights, scale 1, so the 16-bit PNG decodes to exact ids.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import lights
from .scene_desc import crosses_clip
from .untrusted import display_name, sdl_comment

PASSES = ("beauty", "specular")
ID_PASS = "id"  # object ids for the coverage comparison (phong_approx.core.coverage), not a shading pass
ID_SCALE = 65535.0  # the id pass stores id/ID_SCALE: 16-bit PNG, exact integers back
ROUGHNESS = 0.05  # unused while specular is 0; written so nothing is left to defaults
# images are float32 (Blender's values too): a pass bound beyond this cannot be carried back
MAX_SCALE = 1e30
N_MIN = 2.0**-10  # the node groups' clamp of n (addon/blender/nodes.py N_MIN): same highlight for n <= 0


class ExportError(Exception):
    """The scene cannot be written as POV-Ray SDL (message names the scene and the reason)."""


def b2p(v) -> np.ndarray:
    """Blender (x, y, z) → POV-Ray (x, z, y)."""
    v = np.asarray(v, dtype=np.float64)
    return v[..., [0, 2, 1]]


def _vec(v) -> str:
    return "<{:.9g}, {:.9g}, {:.9g}>".format(*(float(c) for c in v))


# --- camera ----------------------------------------------------------------------------------

def view_plane(cam: dict, width: int, height: int) -> dict:
    """Cycles' view plane at distance 1 (perspective) or in scene units (ortho), in camera axes.

    Returns full_width, full_height and the shift offset (dx, dy), all along camera +X / +Y.
    """
    xr = width * cam.get("pixel_aspect_x", 1.0)
    yr = height * cam.get("pixel_aspect_y", 1.0)
    fit = cam["sensor_fit"]
    horizontal = True if fit == "HORIZONTAL" else False if fit == "VERTICAL" else xr > yr
    if cam["type"] == "ORTHO":
        f = cam["ortho_scale"]
    else:
        sensor = cam["sensor_height"] if fit == "VERTICAL" else cam["sensor_width"]
        f = sensor / cam["lens"]
    if horizontal:
        fw, fh = f, f * yr / xr
    else:
        fw, fh = f * xr / yr, f
    return {"full_width": fw, "full_height": fh, "dx": cam["shift_x"] * f, "dy": cam["shift_y"] * f,
            "horizontal_fit": horizontal}


def camera_vectors(cam: dict, width: int, height: int) -> dict:
    """Location, direction, right, up in Blender world space such that POV-Ray's ray for pixel
    (i, j) is Cycles' pixel-centre ray (see module doc)."""
    m = np.asarray(cam["matrix"], dtype=np.float64)
    rx, uy, back = m[:3, 0], m[:3, 1], m[:3, 2]
    fwd = -back
    vp = view_plane(cam, width, height)
    loc = m[:3, 3].copy()
    right = rx * vp["full_width"]
    up = uy * vp["full_height"]
    if cam["type"] == "ORTHO":
        loc = loc + rx * vp["dx"] + uy * vp["dy"] + fwd * cam["clip_start"]
        direction = fwd
    else:
        direction = fwd + rx * vp["dx"] + uy * vp["dy"]
    return {"type": cam["type"], "location": loc, "direction": direction, "right": right, "up": up}


def pixel_rays(cam: dict, width: int, height: int):
    """(origins, unit directions) of the pixel-centre rays, (H, W, 3), Blender world space.

    The same formula POV-Ray applies to the written camera; used by tests and for checks.
    """
    cv = camera_vectors(cam, width, height)
    x0 = (np.arange(width) + 0.5) / width - 0.5
    y0 = 0.5 - (np.arange(height) + 0.5) / height
    X, Y = np.meshgrid(x0, y0)
    off = X[..., None] * cv["right"] + Y[..., None] * cv["up"]
    if cam["type"] == "ORTHO":
        org = cv["location"] + off
        d = np.broadcast_to(cv["direction"], org.shape).copy()
    else:
        org = np.broadcast_to(cv["location"], off.shape).copy()
        d = cv["direction"] + off
    return org, d / np.linalg.norm(d, axis=-1, keepdims=True)


def clip_sdl(cam: dict) -> str:
    """``clipped_by`` the camera's clip range: depth along the view axis in [clip_start, clip_end].

    Cycles starts each camera ray on the plane at depth clip_start and ends it on the plane at
    clip_end (planes, not spheres: ``camera_sample_perspective`` scales both by 1/D.z), so surfaces
    outside are not seen and the ray goes on; POV-Ray's ``clipped_by`` does the same to an object.
    """
    m = np.asarray(cam["matrix"], dtype=np.float64)
    fwd, loc = -m[:3, 2], m[:3, 3]
    d0 = float(fwd @ loc)
    return (f"clipped_by {{ plane {{ {_vec(b2p(fwd))}, {d0 + cam['clip_end']:.17g} }} "
            f"plane {{ {_vec(b2p(-fwd))}, {-(d0 + cam['clip_start']):.17g} }} }}")


def camera_sdl(cam: dict, width: int, height: int) -> str:
    cv = camera_vectors(cam, width, height)
    kind = "orthographic" if cam["type"] == "ORTHO" else "perspective"
    return (
        f"camera {{\n  {kind}\n"
        f"  location {_vec(b2p(cv['location']))}\n"
        f"  direction {_vec(b2p(cv['direction']))}\n"
        f"  right {_vec(b2p(cv['right']))}\n"
        f"  up {_vec(b2p(cv['up']))}\n}}\n"
    )


# --- scale, lights, finishes -----------------------------------------------------------------

def pass_bound(scene_data: dict, pass_name: str) -> float:
    """Upper bound of any channel of the pass (module doc)."""
    lights = sum(max(li["color"]) for li in scene_data["lights"] if max(li["color"]) > 0)
    best = 0.0
    for m in scene_data["materials"]:
        pig = max(max(m["pigment"]), 0.0)
        if pass_name == "specular":
            v = lights * max(m["phong"], 0.0)
        else:
            v = m["ambient"] * pig + lights * (max(m["diffuse"], 0.0) * pig + max(m["phong"], 0.0))
        best = max(best, v)
    return best


def pass_scale(scene_data: dict, pass_name: str) -> float:
    return max(1.0, pass_bound(scene_data, pass_name))


def lights_sdl(scene_data: dict, scale: float) -> str:
    """Every light record as POV-Ray SDL (:func:`phong_approx.core.lights.sdl`)."""
    out = []
    for li in scene_data["lights"]:
        try:
            out.append(lights.sdl(li, scale))
        except ValueError as e:
            raise ExportError(str(e)) from None
    return "\n".join(out) + "\n"


def finish_sdl(m: dict, pass_name: str) -> str:
    amb, dif = (0.0, 0.0) if pass_name == "specular" else (m["ambient"], m["diffuse"])
    return (
        f"finish {{ ambient rgb <{amb:.9g}, {amb:.9g}, {amb:.9g}> emission rgb <0, 0, 0> "
        f"diffuse {dif:.9g} brilliance 1 phong {m['phong']:.9g} phong_size {max(m['phong_size'], N_MIN):.9g} "
        f"specular 0 roughness {ROUGHNESS} metallic 0 reflection {{ 0 }} crand 0 }}"
    )


def id_texture_sdl(object_id: int) -> str:
    """Flat colour id/65535 on all channels: ambient 1 under ambient_light 1, nothing else, no
    lights, so the 16-bit PNG holds exactly ``object_id`` (decoded by phong_approx.core.coverage)."""
    v = f"{int(object_id) / ID_SCALE:.12g}"
    return (f"texture {{ pigment {{ rgb <{v}, {v}, {v}> }} finish {{ ambient rgb <1, 1, 1> emission rgb <0, 0, 0> "
            f"diffuse 0 brilliance 1 phong 0 phong_size 1 specular 0 roughness {ROUGHNESS} metallic 0 "
            f"reflection {{ 0 }} crand 0 }} }}")


def texture_sdl(m: dict, pass_name: str) -> str:
    pig = m["pigment"] if pass_name == "beauty" else (1.0, 1.0, 1.0)
    return f"texture {{ pigment {{ rgb {_vec(pig)} }} {finish_sdl(m, pass_name)} }}"


# --- meshes ----------------------------------------------------------------------------------

def _rows(fmt: str, arr, per_line: int = 4) -> str:
    items = [fmt.format(*r) for r in arr]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return ",\n    ".join(lines)


# POV-Ray's mesh2 parser makes a triangle FLAT (its own geometric normal) when its corner normals
# are equal: |N1 − N2|² ≤ EPSILON and |N1 − N3|² ≤ EPSILON, EPSILON = 1e-10 (parse.cpp, Parse_Mesh2).
POV_EPSILON = 1e-10
# spread given to such corners when their normal is NOT the geometric one (custom normals): a
# direction error ≤ NORMAL_SPREAD rad inside the triangle, none at its centre line
NORMAL_SPREAD = 2e-5


def keep_smooth_normals(verts, faces, normals, nidx):
    """(normals, normal_indices) so that POV-Ray keeps every intended normal.

    Triangles whose three corner normals are equal (POV-Ray would drop them for the flat normal)
    but differ from the triangle's own normal get two new corner normals N ± δ·t (t ⟂ N, δ =
    NORMAL_SPREAD): barycentric interpolation then stays within δ of N everywhere.
    """
    normals = np.asarray(normals, dtype=np.float64)
    nidx = np.asarray(nidx)
    if len(nidx) == 0:
        return normals, nidx
    n = normals[nidx]  # (T, 3, 3)
    same = (np.sum((n[:, 0] - n[:, 1]) ** 2, -1) <= 4 * POV_EPSILON) & \
           (np.sum((n[:, 0] - n[:, 2]) ** 2, -1) <= 4 * POV_EPSILON)
    p = verts[faces]
    g = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    g /= np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-300)
    off = np.abs(np.sum(g * n[:, 0], -1)) < 1 - 1e-12
    fix = np.nonzero(same & off)[0]
    if len(fix) == 0:
        return normals, nidx
    base = n[fix, 0]
    t = np.cross(base, g[fix])
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    extra = np.concatenate([base + NORMAL_SPREAD * t, base - NORMAL_SPREAD * t])
    extra /= np.linalg.norm(extra, axis=-1, keepdims=True)
    k = len(normals)
    nidx = nidx.copy()
    nidx[fix, 0] = k + np.arange(len(fix))
    nidx[fix, 1] = k + len(fix) + np.arange(len(fix))
    return np.concatenate([normals, extra]), nidx


def mesh_sdl(obj: dict, scene_data: dict, pass_name: str) -> str:
    """One object as mesh2 (world space; per-face texture from the texture_list)."""
    faces = np.asarray(obj["faces"])
    vco = np.asarray(obj["vertices"], dtype=np.float64)
    mats = np.asarray(obj["material"])
    nidx = np.asarray(obj["normal_indices"])
    keep = _nonzero_area(vco, faces)
    faces, mats, nidx = faces[keep], mats[keep], nidx[keep]
    verts = b2p(vco)
    cam = scene_data.get("camera")
    clip = f"  {clip_sdl(cam)}\n" if cam is not None and crosses_clip(cam, vco) else ""
    if pass_name == ID_PASS:  # one flat colour per object: no texture_list
        return (
            f"// object {sdl_comment(obj['name'])}\nmesh2 {{\n"
            f"  vertex_vectors {{ {len(verts)},\n    {_rows('<{:.9g}, {:.9g}, {:.9g}>', verts)}\n  }}\n"
            f"  face_indices {{ {len(faces)},\n    {_rows('<{}, {}, {}>', faces)}\n  }}\n"
            f"  {id_texture_sdl(obj.get('object_id', 0))}\n{clip}  no_shadow\n}}\n"
        )
    normals, nidx = keep_smooth_normals(vco, faces, obj["normals"], nidx)
    norms = b2p(normals)
    used = sorted(set(int(i) for i in np.unique(mats)))
    local = {g: k for k, g in enumerate(used)}
    tex = ",\n    ".join(texture_sdl(scene_data["materials"][g], pass_name) for g in used)
    fi = np.column_stack([faces, [local[int(g)] for g in mats]])
    return (
        f"// object {sdl_comment(obj['name'])}\nmesh2 {{\n"
        f"  vertex_vectors {{ {len(verts)},\n    {_rows('<{:.9g}, {:.9g}, {:.9g}>', verts)}\n  }}\n"
        f"  normal_vectors {{ {len(norms)},\n    {_rows('<{:.9g}, {:.9g}, {:.9g}>', norms)}\n  }}\n"
        f"  texture_list {{ {len(used)},\n    {tex}\n  }}\n"
        f"  face_indices {{ {len(fi)},\n    {_rows('<{}, {}, {}>, {}', fi)}\n  }}\n"
        f"  normal_indices {{ {len(nidx)},\n    {_rows('<{}, {}, {}>', nidx)}\n  }}\n"
        f"  {texture_sdl(scene_data['materials'][used[0]], pass_name)}\n"
        f"{clip}  no_shadow\n}}\n"
    )


def _nonzero_area(verts, faces) -> np.ndarray:
    """Triangles with an area (POV-Ray drops the others itself; extraction already does)."""
    if len(faces) == 0:
        return np.zeros(0, dtype=bool)
    p = verts[faces]
    area2 = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=-1)
    return area2 > 1e-14 * max(1.0, float(np.max(np.abs(verts))) ** 2)


# --- untrusted input -------------------------------------------------------------------------

def _finite(what: str, values) -> None:
    try:
        a = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ExportError(f"{what}: not a number ({display_name(values)})") from None
    if not np.all(np.isfinite(a)):
        raise ExportError(f"{what}: value not finite (NaN or infinite)")


def _non_negative(what: str, values) -> None:
    # POV-Ray's 16-bit PNG holds [0, 1] only: a negative term would be clipped where Blender keeps it
    if np.any(np.asarray(values, dtype=np.float64) < 0):
        raise ExportError(f"{what}: negative values cannot be compared (POV-Ray's image holds no "
                          "negative numbers)")


def _indices(what: str, idx, shape_tail, bound: int) -> np.ndarray:
    a = np.asarray(idx)
    if a.size and (a.dtype.kind not in "iu" or a.shape[1:] != shape_tail):
        raise ExportError(f"{what}: expected integer indices of shape (N, {', '.join(map(str, shape_tail))})")
    if a.size and (a.min() < 0 or a.max() >= bound):
        raise ExportError(f"{what}: index out of range [0, {bound})")
    return a


def check_scene(scene_data: dict) -> None:
    """Refuse what POV-Ray would misread or Blender would render differently (module doc)."""
    cam = scene_data["camera"]
    cname = f"camera {display_name(cam.get('name', '?'))}"
    for k in ("matrix", "lens", "sensor_width", "sensor_height", "shift_x", "shift_y", "ortho_scale",
              "clip_start", "clip_end"):
        if k in cam:
            _finite(f"{cname} {k}", cam[k])
    must = ["ortho_scale"] if cam["type"] == "ORTHO" else ["lens", "sensor_width", "sensor_height"]
    for k in [*must, "pixel_aspect_x", "pixel_aspect_y"]:
        if not cam.get(k, 1.0) > 0:  # a zero would make the view plane degenerate (or divide by zero)
            raise ExportError(f"{cname}: {k} must be positive")
    for li in scene_data["lights"]:
        lname = f"light {display_name(li.get('name', '?'))}"
        _finite(f"{lname} color", li["color"])
        _non_negative(f"{lname} color", li["color"])
        _finite(f"{lname} position", li.get("location", li.get("direction")))
        for k in ("axis", "cos_outer", "cos_inner", "tightness"):
            if k in li:
                _finite(f"{lname} {k}", li[k])
    for m in scene_data["materials"]:
        mname = f"material {display_name(m.get('name'))}"
        for k in ("pigment", "ambient", "diffuse", "phong", "phong_size"):
            _finite(f"{mname} {k}", m[k])
        for k in ("pigment", "ambient", "diffuse", "phong"):
            _non_negative(f"{mname} {k}", m[k])
    n_mat = len(scene_data["materials"])
    for o in scene_data["objects"]:
        oname = f"object {display_name(o.get('name', '?'))}"
        v = np.asarray(o["vertices"], dtype=np.float64).reshape(-1, 3) if len(o["vertices"]) else np.zeros((0, 3))
        _finite(f"{oname} vertices", v)
        faces = _indices(f"{oname} faces", o["faces"], (3,), len(v))
        n = np.asarray(o["normals"], dtype=np.float64)
        _finite(f"{oname} normals", n)
        nidx = _indices(f"{oname} normal_indices", o["normal_indices"], (3,), len(n))
        mats = _indices(f"{oname} material", np.asarray(o["material"]).reshape(-1, 1), (1,), n_mat)
        if not (len(faces) == len(nidx) == len(mats)):
            raise ExportError(f"{oname}: {len(faces)} faces, {len(nidx)} normal triples, {len(mats)} materials")
        if len(faces) and np.any(np.linalg.norm(n[np.unique(nidx)], axis=-1) < 1e-12):
            raise ExportError(f"{oname}: a zero-length normal")
    for p in PASSES:
        if not pass_scale(scene_data, p) <= MAX_SCALE:
            raise ExportError(f"scene {display_name(scene_data.get('scene', '?'))}: values too large to "
                              f"export (the {p} pass' scale overflows)")


# --- files -----------------------------------------------------------------------------------

POVRAY_CONF = """; Written by phong-approx: POV-Ray's file I/O confined to this job folder.
; Read when POV-Ray runs with HOME set to this folder (phong_approx.core.povray_run does).
[File I/O Security]
restricted
[Shellout Security]
forbidden
[Permitted Paths]
read+write = {folder}
"""


def ini_text(pov_name: str, png_name: str, width: int, height: int, antialias: bool) -> str:
    aa = ["Antialias=On", "Sampling_Method=2", "Antialias_Depth=3", "Antialias_Threshold=0.0",
          "Jitter=Off"] if antialias else ["Antialias=Off"]
    return "\n".join([
        "; phong-approx POV-Ray job: run with `povray " + pov_name.replace(".pov", ".ini") + "` here",
        f"Input_File_Name={pov_name}",
        f"Output_File_Name={png_name}",
        f"Width={width}",
        f"Height={height}",
        *aa,
        "Output_File_Type=N",
        "Bits_Per_Color=16",
        "File_Gamma=1.0",
        "Output_Alpha=Off",
        "Display=Off",
        "Verbose=Off",
        "Pause_When_Done=Off",
        "Output_To_File=On",
        "",
    ])


def write_pov(scene_data: dict, out_dir, pass_name: str, width: int, height: int,
              antialias: bool = False, exposure: int = 1) -> dict:
    """Write the POV-Ray job for one pass (module doc); returns dict(pov, ini, scale).

    ``exposure`` k > 1: the same pass k times brighter (scale S/k), as ``<pass>-x<k>.*``: values
    above S/k clip, those below get k times finer steps (merged by
    :func:`phong_pipeline.workers.povray.merge_exposures`).
    """
    if pass_name not in (*PASSES, ID_PASS):
        raise ValueError(f"pass {pass_name!r}: expected one of {', '.join((*PASSES, ID_PASS))}")
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise ValueError(f"image size {width}x{height}: must be positive")
    check_scene(scene_data)
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    exposure = int(exposure)
    if exposure < 1 or (exposure > 1 and pass_name == ID_PASS):
        raise ValueError(f"exposure {exposure}: must be ≥ 1, and 1 for the id pass")
    scale = 1.0 if pass_name == ID_PASS else pass_scale(scene_data, pass_name) / exposure
    stem = pass_name if exposure == 1 else f"{pass_name}-x{exposure}"
    src = scene_data.get("source", "?")
    parts = [
        f"// phong-approx export of {sdl_comment(src)} (scene {sdl_comment(scene_data.get('scene', '?'))}), "
        f"pass {pass_name}\n"
        f"// Blender (x, y, z) -> POV-Ray <x, z, y>; values scaled by 1/{scale:.9g} (multiply back on load)\n",
        "#version 3.7;\n",
        f"global_settings {{ assumed_gamma 1.0 ambient_light rgb {_vec([1.0 / scale] * 3)} }}\n",
        "background { rgb <0, 0, 0> }\n",
        camera_sdl(scene_data["camera"], width, height),
        "" if pass_name == ID_PASS else lights_sdl(scene_data, scale),
    ]
    for obj in scene_data["objects"]:
        if np.any(_nonzero_area(np.asarray(obj["vertices"], dtype=np.float64).reshape(-1, 3),
                                np.asarray(obj["faces"]).reshape(-1, 3))):
            parts.append(mesh_sdl(obj, scene_data, pass_name))
    pov = out / f"{stem}.pov"
    ini = out / f"{stem}.ini"
    pov.write_text("".join(parts))
    ini.write_text(ini_text(pov.name, f"{stem}.png", width, height, antialias))
    (out / f"{stem}.json").write_text(json.dumps({
        "pass": pass_name, "scale": scale, "width": width, "height": height, "antialias": bool(antialias),
        "source": src, "scene": scene_data.get("scene"), "image": f"{stem}.png",
    }, indent=1))
    conf = out / ".povray" / "3.7" / "povray.conf"
    conf.parent.mkdir(parents=True, exist_ok=True)
    conf.write_text(POVRAY_CONF.format(folder=str(out)))
    return {"pov": pov, "ini": ini, "scale": scale}
