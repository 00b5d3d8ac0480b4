"""What Blender renders, as plain data: the exporter's and the comparison's single view of a scene.

:func:`extract` opens a .blend (``load_ui=False``, embedded scripts NOT run), gives it a camera and a
light if it lacks them (:mod:`phong_approx.blender.auto_frame`), and reads, through the
*render* depsgraph (a tiny Python render engine receives it, so modifiers use their render settings,
subdivision its render levels, and objects hidden for render are left out):

* geometry, as the scene document of :mod:`phong_approx.core.scene_desc` (its schema): every
  distinct evaluated mesh once (keyed by its datablock: instances and linked duplicates share it),
  and every mesh-like evaluated object instance as (mesh, matrix, object, material binding); a
  mesh used once is stored in world space. Meshes are triangulated exactly as Cycles
  triangulates them (``loop_triangles``), with the normals Cycles shades with: in a CORNER-domain mesh
  (sharp edges, custom normals) every triangle smooth with Cycles' own corner normals
  (``user_scene.cycles_corner_normals``: one per vertex of a copy split along sharp edges, so fans
  that share a vertex share one; flat faces get their polygon's normal), else the vertex normals
  for smooth faces (:func:`cycles_uses_vertex_normals`: flat and smooth faces mixed, nothing else)
  and each flat triangle its own normal Ng (as Cycles). Normals go to world space with the inverse transpose, so mirrored
  (negative-scale) objects are right. A zero-length corner normal is replaced as Cycles shades it
  (``user_scene.fill_zero_normals``, with a warning). Degenerate (zero-area) triangles are dropped (neither renderer
  shows them); so are particle emitters not rendered (``show_self`` off), and a curve/text object's
  own mesh when its geometry set also yields it as an instance. Each instance's object (``sources``)
  carries ``object_id`` (:func:`phong_approx.blender.object_id.object_ids`), its binding the
  materials of its object's slots; ``same_geometry`` groups coincident duplicates. Progress
  (instances read) goes to ``PROGRESS["report"]`` when a caller sets it.
* ``materials``: Phong parameters per material (:func:`params_for_material`): Phong Approx materials
  through ``phong_approx.blender.materials.material_params``, others through ``principled_to_params``
  (a material without a Principled BSDF, or an empty slot, gets a default Principled's mapping).
* ``lights``: those visible for render (:func:`render_visible_objects`; a 2.7x hidden layer's are
  not, and their matrix_world is never evaluated), as the light-type spec's records
  (:func:`phong_approx.core.lights.records`: POINT, SUN, SPOT, and AREA as a grid of sub-lights,
  with the contract's colour). Other types: a warning naming the light, skipped (in ``warnings``).
* ``camera``: type (PERSP / ORTHO / PANO: equirectangular with its latitude and longitude range, or
  Cycles' other panoramas as a mesh camera, :mod:`phong_approx.core.panorama`; custom cameras are replaced by the automatic
  camera, :func:`phong_approx.blender.auto_frame.unmatched_camera`, or with it off → :class:`SceneDataError`), lens, sensor width/height and
  fit, shift x/y, ortho_scale, clip range, and its world matrix with the scale removed (as Cycles
  does); ``render``: resolution, percentage and pixel aspect.

Arrays (one per kind) are numpy arrays in the dict; :func:`save` writes ``scene.json`` + ``arrays.npz``
and :func:`load` reads them back (both in the bpy-free :mod:`phong_approx.core.scene_desc`, with the
types, and re-exported here). Missing or unreadable .blend → :class:`SceneDataError` naming it.
Needs ``bpy`` (imported lazily; the pipeline imports this module without it). Used by the comparison
pipeline and by the extension's Compare with POV-Ray / POV-Ray export.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core import lights, textures

# the bpy-free half (types, save/load, frame size), re-exported: callers may use either module
from ..core.scene_desc import (  # noqa: F401
    FORMAT_VERSION,
    SCHEMA_VERSION,
    TEXTURE_BYTES,
    SceneBuilder,
    SceneDataError,
    bake,
    clip_warnings,
    frame_size,
    load,
    objects,
    save,
)
from ..core.untrusted import display_name
from . import image_textures, user_scene

# opening a file and reading a material's parameters, in modules of their own (callers use them here too)
from .blend_open import blender_quiet, open_blend  # noqa: F401
from .material_params import colour_socket, params_for_material  # noqa: F401

# what a render sees, in a leaf module (auto_frame and object_id need it, and scene_data them)
from .visible import CURVE_TYPES, MESH_TYPES, render_visible_objects, supported_lights  # noqa: F401

ENGINE_ID = "PHONG_APPROX_EXTRACT"
# image textures on Base Color (image_textures): compared unless off ("on" False: flattened, as
# before, the tests' positive control); "max_texels": the size limit per image
# "bake": other networks on Base Color baked to an image first (colour_bake.bake_procedural; False: flattened)
TEXTURES = {"on": True, "max_texels": textures.MAX_TEXELS, "bake": True}
# what results.json's "compared" and the report call each camera type the comparison takes
CAMERA_KINDS = {"PERSP": "perspective", "ORTHO": "orthographic", "PANO": "equirectangular panorama"}


# --- lights ----------------------------------------------------------------------------------




# --- camera ----------------------------------------------------------------------------------

def camera_record(cam_obj, scene) -> dict:
    from ..core import mesh_camera, panorama
    from .auto_frame import unmatched_camera

    cam = cam_obj.data
    why = unmatched_camera(cam_obj)  # replaced by the automatic camera unless --no-auto-camera
    if why is not None:
        raise SceneDataError(f"camera {display_name(cam_obj.name)} is {why}: only perspective, orthographic "
                             "and Cycles' panoramic cameras are compared (give the scene another camera, "
                             "or leave the automatic camera on)")
    pano = {}
    if cam.type == "PANO":  # Cycles' panorama settings (Camera.*, since Blender 4.0)
        pano = {"panorama_type": str(cam.panorama_type), **{k: float(getattr(cam, k)) for k in panorama.KEYS},
                **{k: float(getattr(cam, k, 0.0)) for k in mesh_camera.PARAMS}}
    m = np.array(cam_obj.matrix_world, dtype=np.float64)
    # Cycles removes the camera object's scale (transform_clear_scale)
    for i in range(3):
        m[:3, i] /= np.linalg.norm(m[:3, i])
    r = scene.render
    return {
        "name": cam_obj.name, "type": cam.type, "matrix": m.tolist(),
        "lens": float(cam.lens), "sensor_width": float(cam.sensor_width),
        "sensor_height": float(cam.sensor_height), "sensor_fit": cam.sensor_fit,
        "shift_x": float(cam.shift_x), "shift_y": float(cam.shift_y),
        "ortho_scale": float(cam.ortho_scale),
        "clip_start": float(cam.clip_start), "clip_end": float(cam.clip_end),
        "pixel_aspect_x": float(r.pixel_aspect_x), "pixel_aspect_y": float(r.pixel_aspect_y), **pano,
    }


# --- geometry --------------------------------------------------------------------------------

def cycles_uses_vertex_normals(mesh) -> bool:
    """True when Cycles shades the smooth faces of ``mesh`` with its VERTEX normals.

    Cycles asks for the mesh's normal domain with sharp faces supported (``normals_domain(true)``
    in intern/cycles/blender/mesh.cpp, Blender 4.1 to 5.0): a mesh that mixes flat and smooth faces
    but has no custom normals and no sharp edge is POINT for Cycles (flat faces use their own normal
    anyway), although ``Mesh.normals_domain`` (asked without that support) says CORNER. The vertex
    normals then average over the flat neighbours too, where ``corner_normals`` stop at them: on a
    smooth face next to a flat one the two differ by tens of degrees.
    """
    # POINT: corner_normals are the vertex normals already (custom point normals included)
    if mesh.normals_domain != "CORNER" or mesh.has_custom_normals:
        return False
    attr = mesh.attributes.get("sharp_edge")
    if attr is not None and attr.domain == "EDGE" and len(mesh.edges):
        sharp = np.empty(len(mesh.edges), dtype=bool)
        attr.data.foreach_get("value", sharp)
        if sharp.any():
            return False
    return True


def mesh_arrays(mesh, uv_name: str | None = None) -> dict:
    """Triangles of an evaluated mesh in its own space, with the normals Blender shades with.

    Returns vertices (V,3), normals (N,3, unit), faces (T,3) and normal_indices (T,3) into them,
    material_index (T,) (slot index) and smooth (T,) — all numpy — and zero_normals (how many
    triangles had a zero-length corner normal, filled as Cycles does: ``user_scene.fill_zero_normals``).
    Cycles' rules apply: a FACE-domain mesh's triangles flat, or shaded with vertex normals
    (``user_scene.face_domain_shading``); a CORNER-domain mesh's all smooth, with Cycles' corner
    normals (``user_scene.cycles_corner_normals``). World space is :func:`phong_approx.core.scene_desc.bake`
    (normals through the inverse transpose).
    """
    mesh.calc_loop_triangles()
    nt = len(mesh.loop_triangles)
    nv = len(mesh.vertices)
    co = np.empty(nv * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    verts = co.reshape(-1, 3).astype(np.float64)
    tri_v = np.empty(nt * 3, dtype=np.int32)
    tri_l = np.empty(nt * 3, dtype=np.int32)
    smooth = np.empty(nt, dtype=bool)
    mat_idx = np.empty(nt, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tri_v)
    mesh.loop_triangles.foreach_get("loops", tri_l)
    mesh.loop_triangles.foreach_get("use_smooth", smooth)
    face_mode = user_scene.face_domain_shading(mesh)
    if face_mode == "flat":
        smooth[:] = False
    mesh.loop_triangles.foreach_get("material_index", mat_idx)
    tri_v = tri_v.reshape(-1, 3)
    tri_l = tri_l.reshape(-1, 3)
    nl = len(mesh.loops)
    cn = np.empty(nl * 3, dtype=np.float32)
    if face_mode == "vertex" or cycles_uses_vertex_normals(mesh):
        vn = np.empty(nv * 3, dtype=np.float32)
        mesh.vertex_normals.foreach_get("vector", vn)
        corner_vert = np.empty(nl, dtype=np.int32)
        mesh.loops.foreach_get("vertex_index", corner_vert)
        cn = vn.reshape(-1, 3)[corner_vert].reshape(-1)
    elif face_mode is None and mesh.normals_domain == "CORNER":  # Cycles' own normals, every triangle smooth
        cn = user_scene.cycles_corner_normals(mesh, tri_l).reshape(-1)
        smooth = user_scene.corner_domain_smooth(smooth)
    else:
        mesh.corner_normals.foreach_get("vector", cn)
    cn = cn.reshape(-1, 3).astype(np.float64)
    cn /= np.maximum(np.linalg.norm(cn, axis=1, keepdims=True), 1e-300)

    p0, p1, p2 = verts[tri_v[:, 0]], verts[tri_v[:, 1]], verts[tri_v[:, 2]]
    ng = np.cross(p1 - p0, p2 - p0)
    area2 = np.linalg.norm(ng, axis=1)
    keep = area2 > 1e-14 * np.maximum(1.0, np.max(np.abs(verts)) ** 2) if nv else area2 > 0
    ng = ng / np.maximum(area2[:, None], 1e-300)
    # orient each flat normal like the corner normals of its face (sign is irrelevant to both
    # renderers, which flip towards the viewer, but keep it tidy)
    flip = np.sum(ng * cn[tri_l[:, 0]], axis=1) < 0
    ng[flip] *= -1

    # one normal per corner: corner normal when smooth, the triangle's own normal when flat
    corner_n = np.where(smooth[:, None, None], cn[tri_l], ng[:, None, :])
    corner_n, zero_normals = user_scene.fill_zero_normals(corner_n[keep], ng[keep])
    faces = tri_v[keep]
    normals, inv = np.unique(corner_n.reshape(-1, 3), axis=0, return_inverse=True)
    return {
        "vertices": verts, "faces": faces.astype(np.int32),
        "normals": normals, "normal_indices": inv.reshape(-1, 3).astype(np.int32),
        "material_index": mat_idx[keep].astype(np.int32),
        "smooth": smooth[keep], "zero_normals": zero_normals,
        "uvs": None if uv_name is None else image_textures.uv_corners(mesh, uv_name, tri_l[keep]),
    }


def _collect(depsgraph, scene, source: str, area_grid: int) -> dict:
    from ..core import coverage, object_facts
    from . import instances, object_id, scene_warnings, visible

    warnings: list[str] = []
    if scene.camera is None:
        raise SceneDataError(f"{source}: scene {display_name(scene.name)} has no camera")
    cam_eval = scene.camera.evaluated_get(depsgraph)
    meta = {
        "source": source, "scene": scene.name,
        "render": {
            "resolution_x": int(scene.render.resolution_x), "resolution_y": int(scene.render.resolution_y),
            "resolution_percentage": int(scene.render.resolution_percentage),
            "pixel_aspect_x": float(scene.render.pixel_aspect_x),
            "pixel_aspect_y": float(scene.render.pixel_aspect_y),
        },
        "camera": camera_record(cam_eval, scene),
        "lights": [], "materials": [], "warnings": warnings,
    }
    mat_index: dict[str, int] = {}
    # what was compared (results.json "compared"): a summary of what the warnings say one by one
    kind = CAMERA_KINDS.get(meta["camera"]["type"], meta["camera"]["type"])
    if meta["camera"].get("panorama_type", "EQUIRECTANGULAR") != "EQUIRECTANGULAR":  # core.mesh_camera
        kind = meta["camera"]["panorama_type"].lower().replace("_", " ") + " panorama"
    compared = {"camera": kind, "lights": {},
                "sub_lights": 0, "area_grid": int(area_grid), "objects": 0, "left_out": [], "materials": {},
                "textures": [], "textures_flattened": [], "textures_missing": []}
    meta["compared"] = compared
    tex_files: dict = {}

    def material_slot_index(mat) -> int:
        key = "\x00default" if mat is None else mat.name
        if key not in mat_index:
            params, src = params_for_material(mat)
            rec = {"name": None if mat is None else mat.name, "source": src, **params}
            tex, said_tex, kind = (None, [], None) if mat is None or not TEXTURES["on"] else \
                image_textures.material_texture(mat, colour_socket(mat, src), tex_files, TEXTURES["max_texels"])
            said = scene_warnings.material_warnings(mat, src, base_color_done=kind in ("texture", "missing")
                                                   or bool(said_tex))
            warnings.extend(said_tex + said)
            compared["materials"][src] = compared["materials"].get(src, 0) + 1
            if tex is not None:
                rec["texture"] = tex
                compared["textures"].append(mat.name)
            elif kind == "missing":
                compared["textures_missing"].append(mat.name)
            if any("texture or node" in w for w in said) or (kind == "flat" and bool(said_tex)):
                compared["textures_flattened"].append(mat.name)
            mat_index[key] = len(meta["materials"])
            meta["materials"].append(rec)
        return mat_index[key]

    def uv_name(obj):
        """The UV map the object's textured materials read ("" = active render), or None (no texture)."""
        for slot in obj.material_slots:
            rec = meta["materials"][material_slot_index(slot.material)]
            if "texture" in rec:
                return rec["texture"]["uv_map"]
        return None

    for obj in supported_lights(depsgraph.scene, warnings, depsgraph.view_layer):
        recs = user_scene.light_records(obj.evaluated_get(depsgraph), area_grid)
        meta["lights"].extend(recs)
        compared["lights"][obj.data.type] = compared["lights"].get(obj.data.type, 0) + 1
        compared["sub_lights"] += len(recs)
    ids = object_id.object_ids()

    # holdouts are ordinary objects in both renderers (render_contract.clear_holdouts): named only
    compared["holdouts"] = sorted(scene_warnings.held_objects(depsgraph.scene, depsgraph.view_layer))
    b = SceneBuilder()
    facts: dict = {}
    instances.gather(depsgraph, b, material_slot_index, ids, warnings,
                     lambda mesh, obj: mesh_arrays(mesh, uv_name(obj)), compared, facts)
    for o in compared["left_out"]:
        instances.note_fact(facts, o["name"], f"left out of the export: {o['why']}")
    data = b.document(meta)
    # per object, its materials and what can explain a difference (core.breakdown's causes)
    data["object_facts"] = object_facts.describe(data, facts, ids)
    data[TEXTURE_BYTES] = tex_files
    compared["objects"] = len(data["instance_mesh"])
    if not len(data["instance_mesh"]):  # a rig, an empty, lights only: skipped, not compared as black
        raise visible.nothing_to_render(depsgraph.scene, depsgraph.view_layer, f"{source}: ")
    warnings.extend(clip_warnings(data))
    warnings.extend(scene_warnings.font_warnings(depsgraph.scene))
    warnings.extend(scene_warnings.library_warnings())
    warnings.extend(scene_warnings.holdout_warnings(compared["holdouts"]))
    pairs = coverage.coplanar_overlaps_doc(data, coverage.eye(data))  # per mesh, under its instances
    data["same_geometry"] = coverage.same_geometry(data, pairs)
    names = {int(s["object_id"]): s["name"] for s in data["sources"]}
    for a, b_ in pairs[:5]:
        warnings.append(f"objects {display_name(names[a])} and {display_name(names[b_])} have coinciding faces: "
                        "which one shows there is arbitrary in each renderer, so coverage counts them as one")
    if len(pairs) > 5:
        warnings.append(f"{len(pairs) - 5} more pairs of objects with coinciding faces, counted as one for coverage")
    return data


RESULT: dict = {}  # the extraction engine's result, carried out of its render() call


def ensure_engine():
    """Register the extraction engine once: its render() receives Blender's render depsgraph."""
    import bpy

    if getattr(bpy.types, "PHONG_APPROX_OT_extract_engine_marker", None) is not None:
        return

    class _ExtractEngine(bpy.types.RenderEngine):
        bl_idname = ENGINE_ID
        bl_label = "Phong Approx extraction"

        def render(self, depsgraph):
            try:
                RESULT["data"] = _collect(depsgraph, depsgraph.scene_eval, RESULT["source"], RESULT["area_grid"])
            except Exception as e:  # carried out of the render call, re-raised by extract_current
                RESULT["error"] = e

    bpy.utils.register_class(_ExtractEngine)
    bpy.types.PHONG_APPROX_OT_extract_engine_marker = _ExtractEngine


def extract_current(source: str = "<current>", area_grid: int = lights.DEFAULT_AREA_GRID) -> dict:
    """Extract from the scene loaded in this process' bpy (see module doc)."""
    import bpy

    ensure_engine()
    scene = bpy.context.scene
    r = scene.render
    # Freestyle: after an external engine's render Blender draws the strokes itself, which crashes
    # (SIGSEGV) headless; the sequencer would render strips instead of the scene; one view layer,
    # the one the Blender stage renders. Restored afterwards.
    saved = {k: getattr(r, k) for k in ("engine", "use_freestyle", "use_sequencer", "use_single_layer")}
    RESULT.clear()
    RESULT["source"] = source
    RESULT["area_grid"] = int(area_grid)
    r.engine = ENGINE_ID
    r.use_freestyle, r.use_sequencer, r.use_single_layer = False, False, True
    try:
        with blender_quiet():
            bpy.ops.render.render(write_still=False)
    finally:
        for k, v in saved.items():
            setattr(r, k, v)
    if "error" in RESULT:
        raise RESULT["error"]
    if "data" not in RESULT:
        raise SceneDataError(f"{source}: Blender did not evaluate the scene for render")
    return RESULT["data"]


def extract(blend_path, auto_camera: bool = True, aspect: float | None = None, source: str | None = None,
            scene: str | None = None, area_grid: int = lights.DEFAULT_AREA_GRID) -> dict:
    """Open ``blend_path`` (no UI, no embedded scripts) and return its plain scene data.

    A file without a camera or light gets them from :func:`phong_approx.blender.auto_frame.prepare_file`
    (``auto_camera``, ``aspect``: the Blender stage must be given the same two), reported first in
    ``warnings``. ``source``: how the data and messages name the file (default: its path).
    ``scene``: the scene to compare (``user_scene.choose_view``); ``area_grid``: sub-lights per side of an
    area light (``core.lights``). The Blender stage must be given the same four.
    """
    from . import auto_frame, unexported

    source = str(Path(blend_path)) if source is None else source
    external = open_blend(blend_path)
    try:
        framing = user_scene.choose_view(scene) + user_scene.no_adaptive_subdivision()
        gone = unexported.leave_out()
        framing += unexported.warnings(gone) + auto_frame.prepare_file(auto_camera, aspect)
    except SceneDataError as e:  # its kind kept (NothingToRender: skipped)
        raise type(e)(f"{source}: {e}") from None
    from . import colour_bake, simulations

    said, left_out = simulations.warnings_and_left_out()
    baking = TEXTURES["on"] and TEXTURES["bake"]
    baked = colour_bake.bake_procedural() if baking else []
    data = extract_current(source, area_grid)
    data["warnings"][:0] = framing + external + said + baked
    data["compared"]["left_out"][:0] = left_out + [{"name": n, "why": why} for n, why in gone]
    data["compared"]["textures_baked"] = [dict(b) for b in colour_bake.BAKED] if baking else []
    data["compared"]["automatic_camera"] = any(w.startswith("camera: automatic") for w in framing)
    data["compared"]["automatic_light"] = any(w.startswith("light: automatic") for w in framing)
    return data


