"""Scene data (:mod:`phong_approx.blender.scene_data`) → POV-Ray 3.7 SDL + .ini. Pure Python, no bpy.

:func:`write_pov` ``(scene_data, out_dir, pass_name, width, height, antialias=False)`` writes
``<pass>.pov``, ``<pass>.ini`` and ``<pass>.json`` (the scale S and the settings) into ``out_dir``, plus
``.povray/3.7/povray.conf`` (asking for I/O restricted to the folder when POV-Ray is run with ``HOME``
set to it; Debian's POV-Ray ignores that, so :mod:`phong_approx.core.povray_run` confines it from
outside, and the file says so), and returns ``dict(pov=Path, ini=Path, scale=float)``.
The job runs with plain ``povray <pass>.ini`` from that folder. :func:`write_passes` writes several
passes so, and ``passes.ini``, which renders them all in one POV-Ray run (a frame each).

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
* Panoramic camera (type PANO, equirectangular): POV-Ray's ``spherical`` camera with ``angle H V``
  and location/direction/right/up such that every pixel-centre ray is Cycles' (:mod:`.panorama`);
  its clip range is a shell of spheres about the camera. Fisheyes, mirror ball, cube-map face,
  central cylindrical: a ``mesh_camera`` holding Cycles' ray of every pixel (:mod:`.mesh_camera`;
  pixel centres only: with antialiasing, :class:`ExportError`).
* Geometry: instances stay instances (:mod:`phong_approx.core.scene_desc`): one ``#declare`` of a
  ``mesh2`` per mesh (per mesh and material binding in the shading passes) with vertex_vectors /
  normal_vectors / face_indices / normal_indices (POV-Ray interpolates mesh normals
  barycentrically, Mesh::Smooth_Mesh_Normal, like Cycles), a texture_list with one texture per
  material, ``no_shadow``; one ``object { PA_M… matrix <…> }`` per instance (none for a mesh stored
  in world space). POV-Ray shares a declared mesh2's data between its objects, as Cycles does. POV-Ray turns a triangle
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
import re
from pathlib import Path

import numpy as np

from . import lights, mesh_camera, panorama, scene_desc, textures
from .contract import ID_PASS, N_MIN, PASSES  # noqa: F401  (callers read them here too)
from .pov_mesh import (  # noqa: F401  (the exporter's names, as before the split)
    FLAT_SCALE,
    ID_SCALE,
    MATRIX_FMT,
    NORMAL_SPREAD,
    POV_EPSILON,
    ROUGHNESS,
    b2p,
    clip_sdl,
    finish_sdl,
    id_texture_sdl,
    instances_sdl,
    keep_smooth_normals,
    mesh_sdl,
    nonzero_area,
    pov_matrices,
    texture_sdl,
    unflatten,
)
from .pov_mesh import vec as _vec
from .untrusted import display_name, sdl_comment

# images are float32 (Blender's values too): a pass bound beyond this cannot be carried back
MAX_SCALE = 1e30
STEM_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")  # a job's file names (write_pov's stem)


class ExportError(Exception):
    """The scene cannot be written as POV-Ray SDL (message names the scene and the reason)."""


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
    if mesh_camera.is_mesh_camera(cam):  # Cycles' own rays, one per pixel (core.mesh_camera)
        d = mesh_camera.cycles_rays(cam, width, height)[0]
        return np.broadcast_to(np.asarray(cam["matrix"], np.float64)[:3, 3], d.shape).copy(), d
    if panorama.is_panorama(cam):
        d = panorama.povray_rays(panorama.spherical_vectors(cam), width, height)
        return np.broadcast_to(np.asarray(cam["matrix"], np.float64)[:3, 3], d.shape).copy(), d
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


def camera_sdl(cam: dict, width: int, height: int) -> str:
    if mesh_camera.is_mesh_camera(cam):  # Cycles' other panoramas (core.mesh_camera)
        return mesh_camera.sdl(cam, width, height, b2p)
    if panorama.is_panorama(cam):  # Cycles' equirectangular panorama (core.panorama)
        sv = panorama.spherical_vectors(cam)
        return (f"camera {{\n  spherical\n  angle {sv['h_angle']:.17g}, {sv['v_angle']:.17g}\n"
                f"  location {_vec(b2p(sv['location']))}\n"
                f"  direction {_vec(b2p(sv['direction']))}\n"
                f"  right {_vec(b2p(sv['right']))}\n"
                f"  up {_vec(b2p(sv['up']))}\n}}\n")
    cv = camera_vectors(cam, width, height)
    kind = "orthographic" if cam["type"] == "ORTHO" else "perspective"
    return (
        f"camera {{\n  {kind}\n"
        f"  location {_vec(b2p(cv['location']))}\n"
        f"  direction {_vec(b2p(cv['direction']))}\n"
        f"  right {_vec(b2p(cv['right']))}\n"
        f"  up {_vec(b2p(cv['up']))}\n}}\n"
    )


def _camera_once(cam: dict, width: int, height: int, memo: dict | None) -> str:
    """:func:`camera_sdl`, made once for a scene's passes (``memo``: a mesh camera is megabytes)."""
    if memo is None:
        return camera_sdl(cam, width, height)
    key = ("camera", width, height)
    if key not in memo:
        memo[key] = camera_sdl(cam, width, height)
    return memo[key]


# --- scale, lights, finishes -----------------------------------------------------------------

def pass_bound(scene_data: dict, pass_name: str) -> float:
    """Upper bound of any channel of the pass (module doc)."""
    lights = sum(max(li["color"]) for li in scene_data["lights"] if max(li["color"]) > 0)
    best = 0.0
    for m in scene_data["materials"]:
        pig = max(max(m["texture"]["max"] if m.get("texture") else m["pigment"]), 0.0)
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


def _check_geometry(d: dict) -> None:
    """The meshes and instances, whole arrays at a time; a fault names an object showing the mesh."""
    try:
        scene_desc.validate(d, f"scene {display_name(d.get('scene', '?'))}")
    except scene_desc.SceneDataError as e:
        raise ExportError(str(e)) from None
    inst_mesh = np.asarray(d["instance_mesh"], dtype=np.int64)

    def culprit(mesh_ids) -> str:
        bad = np.nonzero(np.isin(inst_mesh, np.asarray(mesh_ids)))[0]
        i = int(bad[0]) if len(bad) else None
        name = d["sources"][int(d["instance_source"][i])]["name"] if i is not None else "?"
        return f"object {display_name(name)}"

    off = np.asarray(d["mesh_offsets"])
    for k, col in (("vertices", 0), ("normals", 1)):
        a = np.asarray(d[f"mesh_{k}"], dtype=np.float64)
        rows = np.nonzero(~np.all(np.isfinite(a), axis=1))[0]
        if len(rows):
            raise ExportError(f"{culprit(np.searchsorted(off[:, col], rows, side='right') - 1)} {k}: value not "
                              "finite (NaN or infinite)")
    m = np.asarray(d["instance_matrix"], dtype=np.float64)
    bad = np.nonzero(~np.all(np.isfinite(m), axis=(1, 2)))[0]
    if len(bad):
        raise ExportError(f"object {display_name(scene_desc.instance_names(d)[int(bad[0])])} matrix: value not "
                          "finite (NaN or infinite)")
    used = np.asarray(d["mesh_normal_indices"]).reshape(-1) + np.repeat(off[:-1, 1], 3 * np.diff(off[:, 2]))
    n = np.asarray(d["mesh_normals"], dtype=np.float64)
    zero = np.nonzero(np.linalg.norm(n[np.unique(used)], axis=-1) < 1e-12)[0] if len(used) else []
    if len(zero):
        row = np.unique(used)[zero[0]]
        raise ExportError(f"{culprit([np.searchsorted(off[:, 1], row, side='right') - 1])}: a zero-length normal")


def check_scene(scene_data: dict) -> None:
    """Refuse what POV-Ray would misread or Blender would render differently (module doc)."""
    cam = scene_data["camera"]
    cname = f"camera {display_name(cam.get('name', '?'))}"
    for k in ("matrix", "lens", "sensor_width", "sensor_height", "shift_x", "shift_y", "ortho_scale",
              "clip_start", "clip_end"):
        if k in cam:
            _finite(f"{cname} {k}", cam[k])
    if panorama.is_panorama(cam):
        for k in panorama.KEYS:
            _finite(f"{cname} {k}", cam.get(k))
        why = panorama.check(cam)
        if why is not None:
            raise ExportError(f"{cname} is {why}: only equirectangular panoramas and those of "
                              "core.mesh_camera are compared")
        if mesh_camera.is_mesh_camera(cam):
            for k in mesh_camera.PARAMS:
                _finite(f"{cname} {k}", cam.get(k, 0.0))
    must = {"ORTHO": ["ortho_scale"], "PANO": []}.get(cam["type"], ["lens", "sensor_width", "sensor_height"])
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
        if m.get("texture") is not None:  # a file name we made, one the document carries
            t = m["texture"]
            if not isinstance(t, dict) or not textures.is_texture_name(t.get("file")) \
                    or t["file"] not in (scene_data.get("textures") or scene_data.get(scene_desc.TEXTURE_BYTES) or ()):
                raise ExportError(f"{mname}: its texture is not a file of the scene data")
            _finite(f"{mname} texture max", t.get("max", [1.0]))
    _check_geometry(scene_data)
    for p in PASSES:
        if not pass_scale(scene_data, p) <= MAX_SCALE:
            raise ExportError(f"scene {display_name(scene_data.get('scene', '?'))}: values too large to "
                              f"export (the {p} pass' scale overflows)")


# --- files -----------------------------------------------------------------------------------

POVRAY_CONF = """; Written by phong-approx. It asks POV-Ray to keep file I/O in this job folder and to forbid
; shell-outs; POV-Ray reads it when run with HOME set to this folder. It is NOT a confinement:
; POV-Ray 3.7 as Debian and Ubuntu ship it misreads [File I/O Security] and leaves file I/O open
; whatever this says. phong-approx runs POV-Ray inside bubblewrap instead; to run this job yourself
; with the same safety, run it in a sandbox (bubblewrap, a container).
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
              antialias: bool = False, exposure: int = 1, memo: dict | None = None,
              scale: float | None = None, stem: str | None = None) -> dict:
    """Write the POV-Ray job for one pass (module doc); returns dict(pov, ini, scale).

    ``exposure`` k > 1: the same pass k times brighter (scale S/k), as ``<pass>-x<k>.*``: values
    above S/k clip, those below get k times finer steps (merged by
    :func:`phong_pipeline.workers.povray.merge_exposures`). ``scale``: the pass's S instead of the
    bound :func:`pass_scale` (one taken from a first render of the image, which is often far below
    the bound; values above it clip), any finite number > 0; ``stem``: the files' name instead of
    ``<pass>`` / ``<pass>-x<k>``. ``memo``: shared by the passes of one scene (:func:`write_passes`),
    which then format each mesh's data once; the text is the same.
    """
    if pass_name not in (*PASSES, ID_PASS):
        raise ValueError(f"pass {pass_name!r}: expected one of {', '.join((*PASSES, ID_PASS))}")
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise ValueError(f"image size {width}x{height}: must be positive")
    if antialias and mesh_camera.is_mesh_camera(scene_data["camera"]):
        raise ExportError(f"camera {display_name(scene_data['camera'].get('name', '?'))} is a "
                          f"{scene_data['camera']['panorama_type'].lower().replace('_', ' ')} panorama, drawn by "
                          "POV-Ray's mesh camera at the pixel centres only: compare it without --antialias")
    if memo is None or not memo.get("checked"):
        check_scene(scene_data)
        if memo is not None:
            memo["checked"] = True
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    exposure = int(exposure)
    if exposure < 1 or (exposure > 1 and pass_name == ID_PASS):
        raise ValueError(f"exposure {exposure}: must be ≥ 1, and 1 for the id pass")
    if scale is not None and (pass_name == ID_PASS or not 0 < float(scale) <= MAX_SCALE):
        raise ValueError(f"scale {scale!r}: must be a finite number > 0, and none for the id pass")
    if stem is not None and not STEM_RE.fullmatch(str(stem)):
        raise ValueError(f"stem {stem!r}: letters, digits, '-' and '_' only")
    base = pass_scale(scene_data, pass_name) if scale is None else float(scale)
    scale = 1.0 if pass_name == ID_PASS else base / exposure
    stem = stem or (pass_name if exposure == 1 else f"{pass_name}-x{exposure}")
    src = scene_data.get("source", "?")
    parts = [
        f"// phong-approx export of {sdl_comment(src)} (scene {sdl_comment(scene_data.get('scene', '?'))}), "
        f"pass {pass_name}\n"
        f"// Blender (x, y, z) -> POV-Ray <x, z, y>; values scaled by 1/{scale:.9g} (multiply back on load)\n",
        "#version 3.7;\n",
        f"global_settings {{ assumed_gamma 1.0 ambient_light rgb {_vec([1.0 / scale] * 3)} }}\n",
        "background { rgb <0, 0, 0> }\n",
        _camera_once(scene_data["camera"], width, height, memo),
        "" if pass_name == ID_PASS else lights_sdl(scene_data, scale),
    ]
    parts.extend(instances_sdl(scene_data, pass_name, memo))
    pov = out / f"{stem}.pov"
    ini = out / f"{stem}.ini"
    pov.write_text("".join(parts))
    if pass_name == "beauty":  # the converted textures the SDL names (core.textures), beside it
        for name, data in (scene_data.get(scene_desc.TEXTURE_BYTES) or {}).items():
            if textures.is_texture_name(name):
                (out / name).write_bytes(data)
    ini.write_text(ini_text(pov.name, f"{stem}.png", width, height, antialias))
    (out / f"{stem}.json").write_text(json.dumps({
        "pass": pass_name, "scale": scale, "width": width, "height": height, "antialias": bool(antialias),
        "source": src, "scene": scene_data.get("scene"), "image": f"{stem}.png",
    }, indent=1))
    conf = out / ".povray" / "3.7" / "povray.conf"
    conf.parent.mkdir(parents=True, exist_ok=True)
    conf.write_text(POVRAY_CONF.format(folder=str(out)))
    return {"pov": pov, "ini": ini, "scale": scale}


PASSES_STEM = "passes"  # the job that renders several passes in one POV-Ray run (write_passes)
EXPOSURES_STEM = "exposures"  # the one that renders further exposures of them (write_frames)


def write_passes(scene_data: dict, out_dir, passes, width: int, height: int, antialias: bool = False) -> dict:
    """Every pass of ``passes`` as :func:`write_pov` writes it (each still runs alone with
    ``povray <pass>.ini``, the same text as one written alone), and with more than one pass a job
    that renders them all in ONE POV-Ray run: ``passes.ini`` renders frames 1…k of ``passes.pov``,
    frame i being pass i's own SDL (``#include "<pass>.pov"`` by ``frame_number``), to
    ``frame<i>.png`` (:func:`phong_approx.core.povray_run.job_images`). One process instead of k: POV-Ray 3.7 spends
    most of its start and end waiting on its own message polling, far longer than a frame costs
    (figures in docs/benchmarks).

    Returns ``{"passes": {pass: write_pov's dict}, "ini": the job to run, "images": {pass: the image
    that job writes}}``.
    """
    passes = list(passes)
    if not passes or len(set(passes)) != len(passes):
        raise ValueError(f"passes {passes!r}: expected distinct pass names")
    return write_frames(scene_data, out_dir, [{"stem": p, "pass": p} for p in passes], width, height, antialias,
                        PASSES_STEM, "frame")


def write_frames(scene_data: dict, out_dir, jobs, width: int, height: int, antialias: bool = False,
                 run_stem: str = EXPOSURES_STEM, image_stem: str | None = None, memo: dict | None = None) -> dict:
    """:func:`write_passes` for any jobs: ``jobs`` is ``[{"stem", "pass", "scale"?, "exposure"?}]``,
    each written by :func:`write_pov` under its stem, and with more than one a job ``<run_stem>.ini``
    rendering them as its frames (images ``<image_stem><i>.png``, default the run's stem). Returns
    ``{"passes": {stem: write_pov's dict}, "ini", "images": {stem: the image that job writes}}``."""
    jobs = [dict(j) for j in jobs]
    stems = [j["stem"] for j in jobs]
    if not jobs or len(set(stems)) != len(stems):
        raise ValueError(f"jobs {stems!r}: expected distinct stems")
    memo = {} if memo is None else memo
    out = Path(out_dir).resolve()
    got = {j["stem"]: write_pov(scene_data, out, j["pass"], width, height, antialias=antialias, memo=memo,
                                exposure=j.get("exposure", 1), scale=j.get("scale"), stem=j["stem"]) for j in jobs}
    if len(jobs) == 1:
        return {"passes": got, "ini": got[stems[0]]["ini"], "images": {stems[0]: f"{stems[0]}.png"}}
    pov = out / f"{run_stem}.pov"
    pov.write_text("".join([
        "// phong-approx: the passes of this job in one POV-Ray run; frame i is pass i, its own SDL\n",
        "#version 3.7;\n#switch (frame_number)\n",
        *(f"  #case ({i}) #include \"{p}.pov\" #break\n" for i, p in enumerate(stems, 1)),
        "#end\n"]))
    ini = out / f"{run_stem}.ini"
    ini.write_text(ini_text(pov.name, f"{image_stem or run_stem}.png", width, height, antialias)
                   + f"Initial_Frame=1\nFinal_Frame={len(jobs)}\n")
    from .povray_run import job_images

    return {"passes": got, "ini": ini, "images": dict(zip(stems, (im.name for im in job_images(ini)), strict=True))}
