"""The scene document as plain data, without bpy: its schema, builder, save/load, frame size, clip range.

The document is gathered from Blender by :mod:`phong_approx.blender.scene_data` (the only writer),
and read by :mod:`phong_approx.core.export_pov`, the pipeline's stages and the checks. It is a dict
whose keys :data:`META` and :data:`ARRAYS` declare (name → kind, required or optional); the
document's ``version`` is :data:`SCHEMA_VERSION`, and :func:`validate` refuses another version with
a message naming both. New optional keys are one line in those tables: readers use ``doc.get``.

Instances stay instances: each distinct mesh is stored once, and each instance as (mesh, matrix,
source object, material binding). Every kind of data is ONE array for the whole scene, so size and
load time grow linearly with meshes, instances and vertices (no key per object):

* meshes: ``mesh_vertices`` (V, 3), ``mesh_normals`` (N, 3) — the normals the renderers shade with
  —, ``mesh_faces`` (T, 3) and ``mesh_normal_indices`` (T, 3) indexing *their mesh's* rows,
  ``mesh_slots`` (T,) the face's material slot, ``mesh_smooth`` (T,); ``mesh_offsets`` (M + 1, 3):
  where mesh m's vertices, normals and faces start (cumulative; the last row holds the totals).
  A mesh used by one instance only is stored in world space with an identity matrix (Cycles
  bakes a single-user mesh's transform the same way); a shared mesh in its own space.
* instances: ``instance_mesh`` (I,), ``instance_matrix`` (I, 3, 4) float32 (Blender's own
  precision: the object-to-world transform's first three rows), ``instance_source`` (I,) into
  ``sources`` (``[{"name", "object_id"}]``: the object a render's id pass shows),
  ``instance_binding`` (I,) into ``bindings`` (per binding, slot → index into ``materials``; a
  slot past the binding's end takes its last, as Blender clamps).

:class:`SceneBuilder` assembles a document; :func:`objects` realises it as one world-space dict per
instance (tests, small files); :func:`triangle_count` is the triangles after instancing (the
budget, :data:`TRIANGLE_BUDGET`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from . import panorama, textures
from .untrusted import display_name

SCHEMA_VERSION = 2
FORMAT_VERSION = SCHEMA_VERSION  # the name used before the schema had one
META_FILE, ARRAYS_FILE = "scene.json", "arrays.npz"
DATA_FILES = (META_FILE, ARRAYS_FILE)

# key → (type, required). Types: a Python type of the JSON value.
META: dict[str, tuple[type, bool]] = {
    "version": (int, True), "source": (str, True), "scene": (str, True), "render": (dict, True),
    "camera": (dict, True), "lights": (list, True), "materials": (list, True), "warnings": (list, True),
    "sources": (list, True), "bindings": (list, True), "meshes": (list, True), "same_geometry": (dict, False),
    "triangles": (int, False),  # triangle_count(): the budget, readable without the arrays
    "instances": (int, False),
    "compared": (dict, False),  # what was compared (scene_data: results.json's "compared")
    "textures": (list, False),  # converted texture files (core.textures.file_name), saved beside the arrays
    "object_facts": (list, False),  # [{"name", "object_id", "facts"}]: what can explain a difference (core.breakdown)
}
# each record of "lights": key → (type, required) (core.lights writes them; POINT and AREA cells
# have a location, SUN a direction, SPOT and AREA cells the cone, an AREA cell its light and cell)
REAL = (int, float)
LIGHT: dict[str, tuple[type | tuple, bool]] = {
    "name": (str, True), "type": (str, True), "color": (list, True),
    "location": (list, False), "direction": (list, False), "axis": (list, False),
    "cos_outer": (REAL, False), "cos_inner": (REAL, False), "tightness": (REAL, False),
    "light": (str, False), "cell": (int, False),
}
# key → (dtype kinds allowed, shape after the first axis, required); dtype is what save() writes
ARRAYS: dict[str, tuple[str, tuple, bool, str]] = {
    "mesh_vertices": ("f", (3,), True, "f8"), "mesh_normals": ("f", (3,), True, "f8"),
    "mesh_faces": ("iu", (3,), True, "i4"), "mesh_normal_indices": ("iu", (3,), True, "i4"),
    "mesh_slots": ("iu", (), True, "i4"), "mesh_smooth": ("b", (), True, "?"),
    "mesh_offsets": ("iu", (3,), True, "i8"),
    "instance_mesh": ("iu", (), True, "i4"), "instance_matrix": ("f", (3, 4), True, "f4"),
    "instance_source": ("iu", (), True, "i4"), "instance_binding": ("iu", (), True, "i4"),
    # per face, its corners' UVs (the textured materials' UV map; zeros for meshes without one)
    "mesh_uvs": ("f", (3, 2), False, "f4"),
}
# per-face arrays (same length as mesh_faces) and per-instance ones (same length as instance_mesh)
FACE_ARRAYS = ("mesh_faces", "mesh_normal_indices", "mesh_slots", "mesh_smooth")
OPTIONAL_FACE_ARRAYS = ("mesh_uvs",)
TEXTURE_BYTES = "texture_bytes"  # the document's {file name: PNG bytes} (not in scene.json: files of their own)
INSTANCE_ARRAYS = ("instance_mesh", "instance_matrix", "instance_source", "instance_binding")
# triangles after instancing that a scene may have by default (--max-triangles raises it): ~5 GB
# of POV-Ray memory for a scene without instancing; a 2-core machine renders it in minutes
TRIANGLE_BUDGET = 20_000_000


class SceneDataError(Exception):
    """A scene that cannot be read or described (the message names the file/object)."""


# --- schema ----------------------------------------------------------------------------------

def validate(doc: dict, where: str = "scene data") -> dict:
    """Refuse a document this code cannot read (another version, a missing or mistyped key, arrays
    that do not fit together); returns ``doc``. Optional keys may be absent; unknown keys pass."""
    _check_version(doc.get("version"), where)
    for k, (typ, required) in META.items():
        if k not in doc:
            if required:
                raise SceneDataError(f"{where}: scene data lacks {k!r}")
            continue
        if not isinstance(doc[k], typ):
            raise SceneDataError(f"{where}: scene data's {k!r} is a {type(doc[k]).__name__}, not a {typ.__name__}")
    for li in doc["lights"]:  # the LIGHT table: optional keys may be absent, unknown keys pass
        if not isinstance(li, dict):
            raise SceneDataError(f"{where}: a light record is a {type(li).__name__}, not a dict")
        for k, (typ, required) in LIGHT.items():
            if k not in li:
                if required:
                    raise SceneDataError(f"{where}: light {display_name(str(li.get('name')))} lacks {k!r}")
                continue
            if not isinstance(li[k], typ) or isinstance(li[k], bool):
                raise SceneDataError(f"{where}: light {display_name(str(li.get('name')))}'s {k!r} is a "
                                     f"{type(li[k]).__name__}, not a {getattr(typ, '__name__', 'number')}")
    for k, (kinds, tail, required, _dt) in ARRAYS.items():
        if k not in doc:
            if required:
                raise SceneDataError(f"{where}: scene data lacks the array {k!r}")
            continue
        a = doc[k] = np.asarray(doc[k])
        if a.dtype.kind not in kinds or a.shape[1:] != tail or a.ndim != 1 + len(tail):
            raise SceneDataError(f"{where}: scene data's {k!r} is {a.dtype} {a.shape}, expected shape (N"
                                 f"{''.join(', ' + str(t) for t in tail)})")
    n_faces, n_inst = len(doc["mesh_faces"]), len(doc["instance_mesh"])
    for k in (*FACE_ARRAYS, *OPTIONAL_FACE_ARRAYS, *INSTANCE_ARRAYS):
        per_face = k in FACE_ARRAYS or k in OPTIONAL_FACE_ARRAYS
        if k in doc and len(doc[k]) != (n_faces if per_face else n_inst):
            raise SceneDataError(f"{where}: scene data's {k!r} has {len(doc[k])} rows, expected "
                                 f"{n_faces if per_face else n_inst}")
    for name in doc.get("textures", []):
        if not textures.is_texture_name(name):
            raise SceneDataError(f"{where}: scene data names a texture file {display_name(name)}")
    off = doc["mesh_offsets"]
    totals = [len(doc["mesh_vertices"]), len(doc["mesh_normals"]), n_faces]
    if len(off) != len(doc["meshes"]) + 1 or np.any(off[0] != 0) or np.any(np.diff(off, axis=0) < 0) \
            or list(off[-1]) != totals:
        raise SceneDataError(f"{where}: scene data's mesh_offsets do not fit its {len(doc['meshes'])} meshes")
    fm = face_mesh(doc)
    nv, nn = np.diff(off[:, 0]), np.diff(off[:, 1])
    for k, bound in (("mesh_faces", nv[fm]), ("mesh_normal_indices", nn[fm])):
        a = doc[k]
        if a.size and (a.min() < 0 or np.any(a.max(axis=1) >= bound)):
            bad = int(fm[np.nonzero((a.min(axis=1) < 0) | (a.max(axis=1) >= bound))[0][0]])
            raise SceneDataError(f"{where}: {_mesh_user(doc, bad)}: {k[5:]} index out of range of its mesh")
    for k, n in (("instance_mesh", len(doc["meshes"])), ("instance_source", len(doc["sources"])),
                 ("instance_binding", len(doc["bindings"]))):
        a = doc[k]
        if a.size and (a.min() < 0 or a.max() >= n):
            raise SceneDataError(f"{where}: scene data's {k!r} index out of range [0, {n})")
    n_mat = len(doc["materials"])
    for b in doc["bindings"]:
        if not b or any(not isinstance(i, int) or not 0 <= i < n_mat for i in b):
            raise SceneDataError(f"{where}: a material binding {display_name(b)} is not a list of material indices")
    return doc


def _mesh_user(doc: dict, m: int) -> str:
    """"object 'name'" of the first instance showing mesh ``m`` (for messages), else "mesh m"."""
    try:
        i = int(np.nonzero(np.asarray(doc["instance_mesh"]) == m)[0][0])
        return f"object {display_name(doc['sources'][int(doc['instance_source'][i])]['name'])}"
    except (IndexError, KeyError, TypeError, ValueError):
        return f"mesh {m}"


def _check_version(v, where: str) -> None:
    if v != SCHEMA_VERSION or isinstance(v, bool):
        shown = str(v) if isinstance(v, int) and not isinstance(v, bool) else display_name(v)
        raise SceneDataError(f"{where}: scene data of version {shown}; this Phong Approx reads version "
                             f"{SCHEMA_VERSION} (extract the .blend again)")


def face_mesh(doc: dict) -> np.ndarray:
    """The mesh of every face (T,)."""
    off = np.asarray(doc["mesh_offsets"])
    return np.repeat(np.arange(len(off) - 1), np.diff(off[:, 2]))


# --- building --------------------------------------------------------------------------------

class SceneBuilder:
    """Collects meshes and instances; :meth:`document` concatenates them into one array per kind."""

    def __init__(self):
        self.meshes: list[dict] = []
        self.parts: dict[str, list] = {k: [] for k in ("mesh_vertices", "mesh_normals", *FACE_ARRAYS)}
        self.inst: dict[str, list] = {k: [] for k in INSTANCE_ARRAYS}
        self.sources: dict[tuple, int] = {}
        self.bindings: dict[tuple, int] = {}
        self.uvs: list = []  # per mesh its (T, 3, 2) corner UVs, or None

    def add_mesh(self, name: str, vertices, normals, faces, normal_indices, slots, smooth,
                 mirrored: bool = False, uvs=None) -> int:
        """``mirrored``: the mesh was baked into world space from a negative-scale matrix; ``uvs``:
        its faces' corner UVs (T, 3, 2), for textured materials."""
        for k, a in zip(self.parts, (vertices, normals, faces, normal_indices, slots, smooth), strict=True):
            self.parts[k].append(np.asarray(a))
        self.uvs.append(None if uvs is None else np.asarray(uvs, dtype=np.float32).reshape(-1, 3, 2))
        self.meshes.append({"name": str(name), "mirrored": bool(mirrored)})
        return len(self.meshes) - 1

    def source(self, name: str, object_id: int) -> int:
        return self.sources.setdefault((str(name), int(object_id)), len(self.sources))

    def binding(self, materials) -> int:
        return self.bindings.setdefault(tuple(int(m) for m in materials), len(self.bindings))

    def add_instances(self, mesh, matrices, source, binding) -> None:
        """One instance per matrix (K, 3+, 4) of ``mesh`` (an int or K ints)."""
        m = np.asarray(matrices, dtype=np.float64).reshape(-1, *np.shape(matrices)[-2:])[:, :3, :4]
        k = len(m)
        self.inst["instance_matrix"].append(m.astype(np.float32))
        for key, v in (("instance_mesh", mesh), ("instance_source", source), ("instance_binding", binding)):
            self.inst[key].append(np.broadcast_to(np.asarray(v, dtype=np.int32), (k,)))

    def document(self, meta: dict) -> dict:
        def cat(parts, tail, dt):
            return np.concatenate(parts).astype(dt) if parts else np.zeros((0, *tail), dtype=dt)

        doc = {**meta, "version": SCHEMA_VERSION, "meshes": self.meshes,
               "sources": [{"name": n, "object_id": i} for (n, i) in self.sources],
               "bindings": [list(b) for b in self.bindings]}
        for k, parts in {**self.parts, **self.inst}.items():
            _kinds, tail, _req, dt = ARRAYS[k]
            doc[k] = cat([p.reshape(-1, *tail) for p in parts], tail, dt)
        counts = np.array([[len(v), len(n), len(f)] for v, n, f in
                           zip(self.parts["mesh_vertices"], self.parts["mesh_normals"], self.parts["mesh_faces"],
                               strict=True)], dtype=np.int64).reshape(-1, 3)
        doc["mesh_offsets"] = np.vstack([np.zeros((1, 3), np.int64), np.cumsum(counts, axis=0)])
        if any(u is not None for u in self.uvs):
            doc["mesh_uvs"] = np.concatenate([np.zeros((len(np.asarray(f).reshape(-1, 3)), 3, 2), np.float32)
                                              if u is None else u
                                              for u, f in zip(self.uvs, self.parts["mesh_faces"], strict=True)])
        doc["triangles"], doc["instances"] = triangle_count(doc), len(doc["instance_mesh"])
        return doc


IDENTITY = np.eye(4)[:3]


def world_normals(normals, matrix) -> np.ndarray:
    """Unit normals through ``matrix``'s inverse transpose (right for negative scale too)."""
    m3 = np.asarray(matrix, np.float64)[:3, :3]
    if abs(np.linalg.det(m3)) > 1e-300:
        nmat = np.linalg.inv(m3).T
    else:  # flattened (a zero scale): the cofactor matrix, det·M⁻ᵀ's limit, turns normals to the flat axis
        c0, c1, c2 = m3.T
        nmat = np.column_stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)])
    n = np.asarray(normals, np.float64) @ nmat.T
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def bake(arrays: dict, matrix) -> dict:
    """A mesh's ``vertices`` and ``normals`` in world space under ``matrix`` (4×4 or 3×4); the rest
    (faces, indices, per-face values) is unchanged."""
    m = np.asarray(matrix, np.float64)
    return {**arrays, "vertices": np.asarray(arrays["vertices"], np.float64) @ m[:3, :3].T + m[:3, 3],
            "normals": world_normals(arrays["normals"], m)}


def from_objects(meta: dict, objects: list[dict]) -> dict:
    """A document from world-space objects (``vertices``, ``normals``, ``faces``, ``normal_indices``,
    ``material`` (global material index per face), ``smooth``, ``name``, ``object_id``): each one
    mesh and one instance with an identity matrix. For hand-made scenes (tests, tools)."""
    b = SceneBuilder()
    every = b.binding(range(max(1, len(meta["materials"]))))
    for o in objects:
        m = b.add_mesh(o["name"], np.asarray(o["vertices"], np.float64).reshape(-1, 3),
                       np.asarray(o["normals"], np.float64).reshape(-1, 3), np.asarray(o["faces"]).reshape(-1, 3),
                       np.asarray(o["normal_indices"]).reshape(-1, 3), np.asarray(o["material"]).reshape(-1),
                       np.asarray(o["smooth"], bool).reshape(-1))
        b.add_instances(m, IDENTITY, b.source(o["name"], o.get("object_id", 1)), every)
    rest = {k: v for k, v in meta.items() if k != "objects"}
    return b.document(rest)


# --- reading ---------------------------------------------------------------------------------

def mesh(doc: dict, m: int) -> dict:
    """Mesh ``m``'s own arrays: vertices, normals, faces, normal_indices, slots, smooth."""
    (v0, n0, f0), (v1, n1, f1) = doc["mesh_offsets"][m], doc["mesh_offsets"][m + 1]
    return {"vertices": doc["mesh_vertices"][v0:v1], "normals": doc["mesh_normals"][n0:n1],
            "faces": doc["mesh_faces"][f0:f1], "normal_indices": doc["mesh_normal_indices"][f0:f1],
            "slots": doc["mesh_slots"][f0:f1], "smooth": doc["mesh_smooth"][f0:f1],
            "uvs": doc["mesh_uvs"][f0:f1] if "mesh_uvs" in doc else None}


def matrix4(m34) -> np.ndarray:
    """A (…, 3, 4) matrix as (…, 4, 4) float64."""
    m34 = np.asarray(m34, dtype=np.float64)
    out = np.zeros((*m34.shape[:-2], 4, 4))
    out[..., :3, :] = m34
    out[..., 3, 3] = 1.0
    return out


def face_materials(doc: dict, slots, binding: int) -> np.ndarray:
    """Global material index of faces with these ``slots`` under ``binding`` (clamped to its last)."""
    lut = np.asarray(doc["bindings"][binding], dtype=np.int32)
    return lut[np.clip(np.asarray(slots), 0, len(lut) - 1)]


def instance_names(doc: dict) -> list[str]:
    """How messages and SDL comments name each instance: its object's name, with ``#i`` (its index)
    when the object has several instances."""
    src = np.asarray(doc["instance_source"], dtype=np.int64)
    many = np.bincount(src, minlength=len(doc["sources"])) > 1
    return [doc["sources"][s]["name"] + (f"#{i}" if many[s] else "") for i, s in enumerate(src.tolist())]


def objects(doc: dict) -> list[dict]:
    """One world-space dict per instance (name, object_id, vertices, normals, faces, normal_indices,
    material, smooth, negative_scale): the document as it was before instancing. Linear in the
    realised size: for tests and small files, not for the pipeline's stages."""
    out = []
    names = instance_names(doc)
    for i in range(len(doc["instance_mesh"])):
        g = mesh(doc, int(doc["instance_mesh"][i]))
        d_mesh = doc["meshes"][int(doc["instance_mesh"][i])]
        m = matrix4(doc["instance_matrix"][i])
        w = bake(g, m)
        out.append({"name": names[i], "object_id": doc["sources"][int(doc["instance_source"][i])]["object_id"],
                    "vertices": w["vertices"], "normals": w["normals"],
                    "faces": g["faces"], "normal_indices": g["normal_indices"],
                    "material": face_materials(doc, g["slots"], int(doc["instance_binding"][i])),
                    "smooth": g["smooth"],
                    "negative_scale": bool(np.linalg.det(m[:3, :3]) < 0) != bool(d_mesh.get("mirrored"))})
    return out


def triangle_count(doc: dict) -> int:
    """Triangles after instancing: what the renderers trace."""
    per_mesh = np.diff(np.asarray(doc["mesh_offsets"])[:, 2])
    return int(per_mesh[np.asarray(doc["instance_mesh"], dtype=np.int64)].sum()) if len(per_mesh) else 0


def world_bounds(doc: dict, along=None):
    """Per instance (min, max) of its vertices projected on the unit vector ``along`` (world space),
    or the (I, 3) world bounding boxes' min and max when ``along`` is None. Exact: a linear function's
    extremes over a mesh are found per mesh in its own space, one product per instance."""
    inst_mesh = np.asarray(doc["instance_mesh"], dtype=np.int64)
    m = np.asarray(doc["instance_matrix"], dtype=np.float64)
    dirs = np.eye(3) if along is None else np.asarray(along, np.float64).reshape(1, 3)
    lo = np.full((len(inst_mesh), len(dirs)), np.inf)
    hi = np.full((len(inst_mesh), len(dirs)), -np.inf)
    for k in np.unique(inst_mesh):
        sel = np.nonzero(inst_mesh == k)[0]
        v = np.asarray(mesh(doc, int(k))["vertices"], np.float64)
        if not len(v):
            continue
        # d·(R v + t) = (Rᵀ d)·v + d·t: each instance's direction in the mesh's space
        a = np.einsum("kd,ido->iko", dirs, m[sel, :, :3])  # (n, D, 3)
        if len(sel) * len(v) <= 4_000_000:
            p = np.einsum("iko,vo->ikv", a, v)
            plo, phi = p.min(axis=2), p.max(axis=2)
        else:  # many instances of a big mesh: a chunk at a time
            plo, phi = np.empty(a.shape[:2]), np.empty(a.shape[:2])
            step = max(1, 4_000_000 // len(v))
            for s in range(0, len(sel), step):
                p = np.einsum("iko,vo->ikv", a[s:s + step], v)
                plo[s:s + step], phi[s:s + step] = p.min(axis=2), p.max(axis=2)
        t = m[sel, :, 3] @ dirs.T
        lo[sel], hi[sel] = plo + t, phi + t
    return (lo[:, 0], hi[:, 0]) if along is not None else (lo, hi)


def crossing_clip(doc: dict) -> np.ndarray:
    """Per instance (I,) bool: its vertices reach past the camera's clip range (depth along the view
    axis below clip_start or above clip_end), exactly (:func:`world_bounds`); for a panoramic camera
    the distance from it (:func:`phong_approx.core.panorama.crossing_clip`)."""
    cam = doc["camera"]
    if panorama.is_panorama(cam):  # a panorama clips by distance from the camera (core.panorama)
        def world_vertices(i):
            m = np.asarray(doc["instance_matrix"][i], dtype=np.float64)
            v = np.asarray(mesh(doc, int(doc["instance_mesh"][i]))["vertices"], np.float64)
            return v @ m[:3, :3].T + m[:3, 3]
        return panorama.crossing_clip(doc, world_bounds, world_vertices)
    m = np.asarray(cam["matrix"], dtype=np.float64)
    fwd, loc = -m[:3, 2], m[:3, 3]
    lo, hi = world_bounds(doc, fwd)
    depth0 = float(loc @ fwd)
    return (lo - depth0 < cam["clip_start"]) | (hi - depth0 > cam["clip_end"])


def clip_warnings(doc: dict, limit: int = 20) -> list[str]:
    """Objects crossing the camera's clip range (both renderers clip them, the exporter with
    ``clipped_by`` planes per instance: for the record)."""
    cam = doc["camera"]
    bad = np.nonzero(crossing_clip(doc))[0]
    by_source = dict.fromkeys(int(doc["instance_source"][i]) for i in bad)
    out = []
    for s in list(by_source)[:limit]:
        out.append(f"object {display_name(doc['sources'][s]['name'])} crosses camera {display_name(cam['name'])}'s "
                   f"clip range [{cam['clip_start']:g}, {cam['clip_end']:g}]: clipped there in both renderers")
    if len(by_source) > limit:
        out.append(f"… and {len(by_source) - limit} more objects cross the clip range")
    return out


# --- persistence -----------------------------------------------------------------------------

def save(doc: dict, out_dir) -> Path:
    """Write ``scene.json`` (everything but the arrays) and ``arrays.npz`` (one member per array
    kind, whatever the scene's size) in ``out_dir``."""
    validate(doc)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(v) for k, v in doc.items() if isinstance(v, np.ndarray)}
    tex = doc.get(TEXTURE_BYTES) or {}
    meta = {k: v for k, v in doc.items() if k not in arrays and k != TEXTURE_BYTES}
    meta["textures"] = sorted(tex)
    for name, data in tex.items():
        if not textures.is_texture_name(name):
            raise SceneDataError(f"texture file name {display_name(name)}: not one the extraction makes")
        (out / name).write_bytes(data)
    np.savez_compressed(out / ARRAYS_FILE, **arrays)
    (out / META_FILE).write_text(json.dumps(meta, indent=1))
    return out


def load_meta(in_dir_or_text, where: str = "scene data") -> dict:
    """``scene.json`` alone (no arrays), version checked: what needs no geometry reads this."""
    try:
        text = in_dir_or_text if isinstance(in_dir_or_text, str | bytes) else \
            (Path(in_dir_or_text) / META_FILE).read_text()
        meta = json.loads(text)
    except (OSError, ValueError) as e:
        raise SceneDataError(f"{where}: cannot read scene data: {e}") from None
    _check_version(meta.get("version") if isinstance(meta, dict) else None, where)
    return meta


def load(in_dir) -> dict:
    d = Path(in_dir)
    meta = load_meta(d, str(d))
    try:
        with np.load(d / ARRAYS_FILE) as z:
            for k in z.files:  # one read per array kind: the member list is a handful of names
                meta[k] = z[k]
        meta = validate(meta, str(d))
        meta[TEXTURE_BYTES] = {n: (d / n).read_bytes() for n in meta.get("textures", [])}
    except (OSError, ValueError) as e:
        raise SceneDataError(f"{d}: cannot read scene data: {e}") from None
    return meta


def data_files(meta: dict) -> tuple:
    """The files a saved document is made of: :data:`DATA_FILES` and its textures."""
    return (*DATA_FILES, *(n for n in meta.get("textures", []) if textures.is_texture_name(n)))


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
