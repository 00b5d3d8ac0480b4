"""Materials and geometry as POV-Ray SDL: textures and finishes, ``mesh2`` per mesh, one
``object { … matrix }`` per instance (:mod:`phong_approx.core.export_pov` writes the job with them;
its module doc gives the conventions). Pure Python, no bpy.
"""

from __future__ import annotations

import numpy as np

from . import panorama, scene_desc, textures
from .contract import ID_PASS, N_MIN
from .untrusted import sdl_comment

ID_SCALE = 65535.0  # the id pass stores id/ID_SCALE: 16-bit PNG, exact integers back
ROUGHNESS = 0.05  # unused while specular is 0; written so nothing is left to defaults


def b2p(v) -> np.ndarray:
    """Blender (x, y, z) → POV-Ray (x, z, y)."""
    v = np.asarray(v, dtype=np.float64)
    return v[..., [0, 2, 1]]


def vec(v) -> str:
    return "<{:.9g}, {:.9g}, {:.9g}>".format(*(float(c) for c in v))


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
    """A material's texture: its pigment in the beauty pass (the image's texels for a textured one,
    ``core.textures.pigment_sdl``), white in the others (they hold the highlight alone)."""
    if pass_name == "beauty" and m.get("texture"):
        return f"texture {{ {textures.pigment_sdl(m['texture'])} {finish_sdl(m, pass_name)} }}"
    pig = m["pigment"] if pass_name == "beauty" else (1.0, 1.0, 1.0)
    return f"texture {{ pigment {{ rgb {vec(pig)} }} {finish_sdl(m, pass_name)} }}"


def uv_sdl(uvs, keep) -> tuple[str, str]:
    """(``uv_vectors`` block, ``uv_indices`` block) of the kept faces' corner UVs (T, 3, 2): each
    distinct UV once. POV-Ray's uv_mapping reads them as Blender does (u right, v up the image)."""
    uv = np.asarray(uvs, dtype=np.float64)[keep].reshape(-1, 2)
    vals, inv = np.unique(uv, axis=0, return_inverse=True)
    idx = inv.reshape(-1, 3)
    return (f"  uv_vectors {{ {len(vals)},\n    {rows('<{:.9g}, {:.9g}>', vals)}\n  }}\n",
            f"  uv_indices {{ {len(idx)},\n    {rows('<{}, {}, {}>', idx)}\n  }}\n")


# --- meshes ----------------------------------------------------------------------------------

def rows(fmt: str, arr, per_line: int = 4) -> str:
    """``per_line`` rows of ``arr`` per line, each through ``fmt`` (a mesh2 block's vectors or indices)."""
    # Python numbers: str.format on numpy scalars is twice as slow and gives the same text (the
    # mesh data is most of an export's time)
    items = [fmt.format(*r) for r in np.asarray(arr).tolist()]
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


def _once(memo: dict | None, key, make):
    """``make()``, kept in ``memo`` under ``key`` when there is one (a scene's passes share their
    meshes' vertices, faces and normals: :func:`phong_approx.core.export_pov.write_passes`)."""
    if memo is None:
        return make()
    if key not in memo:
        memo[key] = make()
    return memo[key]


def mesh_sdl(g: dict, materials, scene_data: dict, pass_name: str, memo: dict | None = None, mesh_key=None) -> str:
    """One mesh as mesh2 in its own space (``g``: :func:`phong_approx.core.scene_desc.mesh`'s
    arrays); ``materials`` its faces' global material indices (their texture_list). The id pass
    has no textures: its instances carry their own. ``memo`` with ``mesh_key`` (the mesh's index,
    the same for every binding of it): its data's text is formatted once for all passes."""
    if memo is None:
        mesh_key = None
    faces = np.asarray(g["faces"])
    vco = np.asarray(g["vertices"], dtype=np.float64)
    mats = np.asarray(materials)
    keep = _once(memo, ("keep", mesh_key), lambda: nonzero_area(vco, faces))
    faces, mats = faces[keep], mats[keep]
    v_txt = _once(memo, ("v", mesh_key), lambda: rows('<{:.9g}, {:.9g}, {:.9g}>', b2p(vco)))
    if pass_name == ID_PASS:
        return (
            f"mesh2 {{\n"
            f"  vertex_vectors {{ {len(vco)},\n    {v_txt}\n  }}\n"
            f"  face_indices {{ {len(faces)},\n    {_once(memo, ('f', mesh_key), lambda: rows('<{}, {}, {}>', faces))}\n  }}\n"
            f"  no_shadow\n}}"
        )

    def smooth():
        normals, nidx = keep_smooth_normals(vco, faces, g["normals"], np.asarray(g["normal_indices"])[keep])
        return len(normals), rows('<{:.9g}, {:.9g}, {:.9g}>', b2p(normals)), len(nidx), rows('<{}, {}, {}>', nidx)

    n_norms, norms_txt, n_nidx, nidx_txt = _once(memo, ("n", mesh_key), smooth)
    used = sorted(set(int(i) for i in np.unique(mats)))
    local = {gi: k for k, gi in enumerate(used)}
    tex = ",\n    ".join(texture_sdl(scene_data["materials"][gi], pass_name) for gi in used)
    fi_txt = _once(memo, ("fi", mesh_key, mats.tobytes()), lambda: rows(
        '<{}, {}, {}>, {}', np.column_stack([faces, [local[int(gi)] for gi in mats]])))
    textured = pass_name == "beauty" and any(scene_data["materials"][gi].get("texture") for gi in used)
    uv_v, uv_i = uv_sdl(g["uvs"], keep) if textured and g.get("uvs") is not None else ("", "")
    return (
        f"mesh2 {{\n"
        f"  vertex_vectors {{ {len(vco)},\n    {v_txt}\n  }}\n"
        f"  normal_vectors {{ {n_norms},\n    {norms_txt}\n  }}\n"
        f"{uv_v}"
        f"  texture_list {{ {len(used)},\n    {tex}\n  }}\n"
        f"  face_indices {{ {len(faces)},\n    {fi_txt}\n  }}\n"
        f"  normal_indices {{ {n_nidx},\n    {nidx_txt}\n  }}\n"
        f"{uv_i}"
        f"  {texture_sdl(scene_data['materials'][used[0]], pass_name)}\n"
        f"  no_shadow\n}}"
    )


def pov_matrices(m34) -> np.ndarray:
    """POV-Ray's ``matrix`` values (…, 12) for Blender object-to-world (…, 3, 4) matrices, axes
    swapped (b2p on both sides): POV-Ray lists the images of its x, y, z axes, then the translation."""
    m = np.asarray(m34, dtype=np.float64)
    a = m[..., [0, 2, 1], :][..., [0, 2, 1, 3]]  # P·M·P on the 3×3 part, P·t on the translation
    return np.swapaxes(a, -1, -2).reshape(*a.shape[:-2], 12)


MATRIX_FMT = "matrix <" + ", ".join(["%.9g"] * 12) + ">"
FLAT_SCALE = 1e-6  # a zero scale becomes this fraction of the instance's largest


def unflatten(m34) -> np.ndarray:
    """Instance matrices with every zero scale (a flattened instance: no inverse, and POV-Ray would
    replace such a ``matrix`` column by its own) set to FLAT_SCALE of the largest: the same flat
    shape to 1e-6, and normals as the limit of a shrinking scale gives them."""
    m = np.array(m34, dtype=np.float64)
    if not len(m):
        return m
    s_all = np.linalg.svd(m[:, :, :3], compute_uv=False)
    bad = np.nonzero(s_all[:, -1] <= FLAT_SCALE * np.maximum(s_all[:, 0], 1e-300))[0]
    for i in bad:
        u, s, vt = np.linalg.svd(m[i, :, :3])
        m[i, :, :3] = (u * np.maximum(s, FLAT_SCALE * max(s[0], 1e-300))) @ vt
    return m


def clip_sdl(cam: dict) -> str:
    """``clipped_by`` the camera's clip range: depth along the view axis in [clip_start, clip_end].

    Cycles starts each camera ray on the plane at depth clip_start and ends it on the plane at
    clip_end (planes, not spheres: ``camera_sample_perspective`` scales both by 1/D.z), so surfaces
    outside are not seen and the ray goes on; POV-Ray's ``clipped_by`` does the same to an object.
    """
    if panorama.is_panorama(cam):  # distance along each ray, not depth: spheres (core.panorama)
        return panorama.clip_sdl(cam, b2p, vec)
    m = np.asarray(cam["matrix"], dtype=np.float64)
    fwd, loc = -m[:3, 2], m[:3, 3]
    d0 = float(fwd @ loc)
    return (f"clipped_by {{ plane {{ {vec(b2p(fwd))}, {d0 + cam['clip_end']:.17g} }} "
            f"plane {{ {vec(b2p(-fwd))}, {-(d0 + cam['clip_start']):.17g} }} }}")


def instances_sdl(scene_data: dict, pass_name: str, memo: dict | None = None):
    """The scene's geometry: one ``#declare`` per mesh (per mesh and material binding in the
    shading passes), one ``object { … matrix }`` per instance. Yields SDL pieces. ``memo``: shared
    by a scene's passes (:func:`mesh_sdl`), the instances' matrices formatted once too."""
    d = scene_data
    inst_mesh = np.asarray(d["instance_mesh"], dtype=np.int64)
    inst_bind = np.asarray(d["instance_binding"], dtype=np.int64)
    inst_src = np.asarray(d["instance_source"], dtype=np.int64)

    def placed():
        mats = unflatten(np.asarray(d["instance_matrix"], dtype=np.float64))
        drawn = np.zeros(len(d["meshes"]), dtype=bool)
        for m in np.unique(inst_mesh):
            g = scene_desc.mesh(d, int(m))
            drawn[m] = bool(np.any(nonzero_area(np.asarray(g["vertices"], np.float64), g["faces"])))
        where = np.nonzero(drawn[inst_mesh])[0]
        ident = np.all(mats[where] == scene_desc.IDENTITY, axis=(1, 2)).tolist()
        # the camera's clip planes after the matrix: in world space, on the instances that cross them
        cam = d.get("camera")
        clip_s = f" {clip_sdl(cam)}" if cam is not None else ""
        clips = (scene_desc.crossing_clip(d)[where] if cam is not None else np.zeros(len(where), bool)).tolist()
        place = [f"{'' if e else ' ' + MATRIX_FMT % tuple(v)}{clip_s if c else ''} }}"
                 for e, v, c in zip(ident, pov_matrices(mats[where]).tolist(), clips, strict=True)]
        return where, place

    where, place = _once(memo, "instances", placed)
    shading = pass_name != ID_PASS
    if not shading:
        for s in np.unique(inst_src):
            yield f"#declare PA_ID{int(s)} = {id_texture_sdl(d['sources'][int(s)]['object_id'])}\n"
    # declared meshes: per (mesh, binding) for the shading passes' texture_lists, per mesh for the id pass
    key = inst_mesh * (len(d["bindings"]) if shading else 1) + (inst_bind if shading else 0)
    keys, first = np.unique(key[where], return_index=True)
    for k, i in sorted(zip(keys.tolist(), where[first].tolist(), strict=True), key=lambda t: t[1]):
        m, b = int(inst_mesh[i]), int(inst_bind[i])
        g = scene_desc.mesh(d, m)
        mat = scene_desc.face_materials(d, g["slots"], b) if shading else g["slots"]
        yield (f"// mesh {m}, first shown by {sdl_comment(d['sources'][int(inst_src[i])]['name'])}\n"
               f"#declare PA_K{k} = {mesh_sdl(g, mat, d, pass_name, memo, m)}\n")
    tex = (lambda i: "") if shading else (lambda i: f" texture {{ PA_ID{i} }}")
    lines = [f"object {{ PA_K{k}{tex(s)}{rest}"
             for k, s, rest in zip(key[where].tolist(), inst_src[where].tolist(), place, strict=True)]
    if lines:
        yield "\n".join(lines) + "\n"


def nonzero_area(verts, faces) -> np.ndarray:
    """Triangles with an area (POV-Ray drops the others itself; extraction already does)."""
    if len(faces) == 0:
        return np.zeros(0, dtype=bool)
    p = verts[faces]
    area2 = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=-1)
    return area2 > 1e-14 * max(1.0, float(np.max(np.abs(verts))) ** 2)
