"""What of the user's scene is compared (bpy; used by ``scene_data`` and ``render_contract``).

* :func:`choose_view`: the scene (``--scene``) and the view layer both stages compare;
* :func:`light_records` / :func:`light_entries`: a light object as the light-type spec's records and
  sub-lights (``core.lights``);
* :func:`face_domain_shading`, :func:`cycles_corner_normals`, :func:`corner_domain_smooth` and
  :func:`fill_zero_normals`: Cycles' rules for normals that the gather follows (a FACE-domain mesh;
  a CORNER-domain mesh's normals and smooth flags; zero-length corner normals);
* :func:`no_adaptive_subdivision`: Cycles' adaptive subdivision off in the working copy.
"""

from __future__ import annotations

import numpy as np

from ..core import cycles_normals, lights, scene_desc
from ..core.untrusted import display_name


def choose_view(scene_name: str | None = None) -> list[str]:
    """Make the scene and view layer to compare the context's (both stages call this right after
    :func:`open_blend`); returns warnings saying which, when the file has several.

    The scene: ``scene_name`` (``--scene``), else the file's active one. The view layer: the
    active one if it is enabled for rendering, else the first enabled one (a 2.7x file's active
    "Viewport" layer is not rendered by F12; its render layers are); the render then renders
    that layer alone (the others are disabled in the working copy), with its collection excludes.
    """
    import bpy

    win = bpy.context.window
    out = []
    if scene_name is not None:
        scene = bpy.data.scenes.get(scene_name)
        if scene is None:
            names = ", ".join(display_name(s.name) for s in bpy.data.scenes)
            raise scene_desc.SceneDataError(f"no scene {display_name(scene_name)} in the file (its scenes: {names})")
        win.scene = scene
    elif len(bpy.data.scenes) > 1:
        out.append(f"scene: {display_name(win.scene.name)}, the file's active scene, compared (the file has "
                   f"{len(bpy.data.scenes)} scenes; --scene NAME compares another)")
    scene = win.scene
    layers = list(scene.view_layers)
    vl = win.view_layer
    if not vl.use:
        vl = next((v for v in layers if v.use), vl)
        win.view_layer = vl
    for v in layers:  # a render renders every enabled layer, use_single_layer or not (bpy 5.0, headless)
        v.use = v == vl
    if len(layers) > 1:
        out.append(f"view layer: {display_name(vl.name)} compared, alone (the scene has {len(layers)}: the active "
                   "one when it is enabled for rendering, else the first enabled one)")
    return out


ADAPTIVE_OFF = True  # False: adaptive subdivision left on, as before (the tests' positive control)


ADAPTIVE_TURNED_OFF: set = set()  # the objects of the open file whose adaptive subdivision was turned off


def no_adaptive_subdivision() -> list[str]:
    """Turn Cycles' adaptive subdivision off in the open file (the working copy: both stages call this
    right after :func:`choose_view`); returns a warning per object it was on for.

    With it on (a last Subdivision modifier's ``use_adaptive_subdivision``, Blender 5.0; before, the
    object's Cycles setting under the experimental feature set) Blender leaves that modifier to
    Cycles, which dices the surface itself at render time: what Cycles renders is not the mesh the
    extraction reads. Off, both get the modifier's mesh at its render levels."""
    import bpy

    if not ADAPTIVE_OFF:
        return []
    experimental = getattr(getattr(bpy.context.scene, "cycles", None), "feature_set", "") == "EXPERIMENTAL"
    ADAPTIVE_TURNED_OFF.clear()
    out = []
    for ob in bpy.data.objects:
        subsurf = [m for m in ob.modifiers if m.type == "SUBSURF"]
        if not subsurf or ob.library is not None:
            continue
        mod, cy = subsurf[-1], getattr(ob, "cycles", None)
        if getattr(mod, "use_adaptive_subdivision", False):
            mod.use_adaptive_subdivision = False
        elif experimental and getattr(cy, "use_adaptive_subdivision", False):
            cy.use_adaptive_subdivision = False
        else:
            continue
        ADAPTIVE_TURNED_OFF.add(ob.name)
        out.append(f"object {display_name(ob.name)}: adaptive subdivision turned off (Cycles would dice its "
                   f"surface itself); both renderers compare its Subdivision modifier's mesh at render level "
                   f"{mod.render_levels}")
    return out


def light_records(obj, grid: int = lights.DEFAULT_AREA_GRID) -> list:
    """The scene document's records of a light object (evaluated): ``core.lights.records`` (one per
    sub-light; an area light's grid), or [] for a type the spec does not list."""
    from . import materials

    light = obj.data
    if lights.get(light.type) is None:
        return []
    return lights.records(obj.name, light.type, tuple(light.color[:3]), float(light.energy),
                          np.array(obj.matrix_world, dtype=np.float64), materials.light_params(light), grid)


def light_entries(scene, warnings: list | None = None, view_layer=None, area_grid: int = lights.DEFAULT_AREA_GRID):
    """(object, ``core.lights.SubLight``) of every sub-light the renders use, in the materials' order."""
    from . import materials, visible

    return materials.usable_lights(visible.supported_lights(scene, warnings, view_layer), None, area_grid)


def face_domain_shading(mesh) -> str | None:
    """How Cycles shades a mesh whose normals domain is FACE (every face or every edge sharp), or
    None for other meshes (their corner normals, or :func:`cycles_uses_vertex_normals`).

    Cycles (intern/cycles/blender/mesh.cpp, 5.0) then takes no corner normals; a triangle is smooth
    when the mesh has a ``sharp_face`` attribute that says its face is not sharp, and shades with
    the VERTEX normals ("vertex"); without that attribute every triangle is flat, with its own
    normal Ng ("flat"). The corner normals would give both the polygon's normal (not Ng on a
    non-planar quad, nor the vertex normals).
    """
    if mesh.normals_domain != "FACE":
        return None
    return "vertex" if mesh.attributes.get("sharp_face") is not None else "flat"


def cycles_corner_normals(mesh, tri_corners) -> np.ndarray:
    """(L, 3) the normal Cycles shades each corner of a CORNER-domain ``mesh`` with.

    Cycles splits a copy of the mesh along its sharp edges and the edges of its flat faces and
    keeps one normal per vertex of the copy, the corner normal written last (``tri_corners``: the
    loop triangles' corners, in order): :mod:`phong_approx.core.cycles_normals`. That is Blender's
    corner normal except where fans of corners share a vertex of the copy (bow-tie vertices, edges
    of three or more faces, corner normals that differ inside a fan).
    """
    n_l, n_e, n_f = len(mesh.loops), len(mesh.edges), len(mesh.polygons)
    corner_verts, corner_edges = np.empty(n_l, dtype=np.int32), np.empty(n_l, dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corner_verts)
    mesh.loops.foreach_get("edge_index", corner_edges)
    face_start, face_size = np.empty(n_f, dtype=np.int32), np.empty(n_f, dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", face_start)
    mesh.polygons.foreach_get("loop_total", face_size)
    smooth_face = np.empty(n_f, dtype=bool)
    mesh.polygons.foreach_get("use_smooth", smooth_face)
    edge_verts, split = np.empty(2 * n_e, dtype=np.int32), np.empty(n_e, dtype=bool)
    mesh.edges.foreach_get("vertices", edge_verts)
    mesh.edges.foreach_get("use_edge_sharp", split)
    split[corner_edges[np.repeat(~smooth_face, face_size)]] = True  # every edge of a flat face
    normals = np.empty(3 * n_l, dtype=np.float32)
    mesh.corner_normals.foreach_get("vector", normals)
    vertex_of = cycles_normals.split_vertices(corner_verts, corner_edges, face_start, edge_verts, split)
    return cycles_normals.last_written(vertex_of, tri_corners, normals.reshape(-1, 3).astype(np.float64))


def corner_domain_smooth(use_smooth):
    """Cycles' smooth flags for the triangles of a CORNER-domain mesh: every one smooth, shaded
    with :func:`cycles_corner_normals` (mesh.cpp: smooth = domain ≠ face); a flat face's corners
    have its polygon normal, which on a non-planar face is not its triangles' own."""
    return np.ones_like(use_smooth)


def fill_zero_normals(corner_n, ng):
    """(corner normals, count) with zero-length corner normals replaced as Cycles shades them.

    Cycles interpolates a smooth triangle's corner normals and falls back to the geometric normal
    Ng when the result is zero (``triangle_smooth_normal``): three zero corners shade flat (Ng);
    a zero corner among others adds nothing, so it gets the normalized sum of the others (exact on
    the edge between them; POV-Ray cannot hold a zero normal). ``count``: triangles changed.
    """
    zero = np.linalg.norm(corner_n, axis=-1) < 1e-12
    bad = zero.any(axis=1)
    if not bad.any():
        return corner_n, 0
    corner_n = corner_n.copy()
    rest = np.where(zero[..., None], 0.0, corner_n).sum(axis=1)
    length = np.linalg.norm(rest, axis=-1, keepdims=True)
    fill = np.where(length > 1e-12, rest / np.maximum(length, 1e-300), ng)
    corner_n[zero] = np.broadcast_to(fill[:, None, :], corner_n.shape)[zero]
    return corner_n, int(bad.sum())
