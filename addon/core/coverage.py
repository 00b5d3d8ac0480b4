"""Geometry the renderers disagree on, measured as geometry: the coverage comparison. Pure numpy.

Both renderers write which object each pixel-centre ray hits: Cycles the "objid" AOV
(:mod:`phong_approx.blender.object_id`, ``objid.exr``), POV-Ray the "id" pass (:mod:`phong_approx.core.export_pov`,
``id.png``: id/65535 in 16 bits), 0 where the ray misses. Where they disagree — one hits and the
other misses (the horizon of a huge ground plane beyond Blender's clip_end, which POV-Ray does not
have; a grazing silhouette), or they hit different objects — the two images cannot be compared as
shading: those pixels are counted as ``coverage_mismatch`` (a fraction of the frame) and left out
of the shading numbers, which are computed on the pixels where both ids agree (background, 0 = 0,
included, so on a frame without mismatch they are exactly the full-frame numbers).

* :func:`decode_ids` — an id image (either renderer's) → int array (H, W);
* :func:`coverage` ``(ref_ids, test_ids)`` → the mask of agreeing pixels and the counts;
* :func:`shading_on` ``(ref, test, mask)`` → mean_abs, max_abs, fail_fraction on the mask;
* :func:`baseline_parts` → both parts with their verdicts (shading ≤ 1e-4 mean abs on agreeing
  pixels, coverage ≤ 0.5 % of the frame).
"""

from __future__ import annotations

import hashlib

import numpy as np

from .contract import FAIL_THRESHOLD

ID_SCALE = 65535.0  # export_pov.ID_SCALE
COVERAGE_MAX = 0.005
SHADING_MEAN_MAX = 1e-4


def decode_ids(img, scale: float = 1.0) -> np.ndarray:
    """Object ids (H, W) int from an id image: channel 0 times ``scale``, rounded.

    Blender's objid.exr holds the ids themselves (``scale`` 1); POV-Ray's id.png read as floats in
    [0, 1] holds id/65535 (``scale`` = ID_SCALE; :func:`phong_pipeline.workers.povray.load_image`
    already multiplies by the pass scale 1). Values more than 0.25 from an integer mean the image is
    not an id pass (filtered or anti-aliased): ValueError.
    """
    a = np.asarray(img, dtype=np.float64)
    if a.ndim == 3:
        a = a[:, :, 0]
    v = a * scale
    r = np.rint(v)
    if a.size and np.max(np.abs(v - r)) > 0.25:
        raise ValueError(f"not an id image: values up to {np.max(np.abs(v - r)):.3g} from an integer "
                         "(rendered with anti-aliasing or a pixel filter?)")
    return r.astype(np.int64)


def canonical(ids, same: dict | None) -> np.ndarray:
    """``ids`` with every duplicate object's id replaced by its group's (``same``: {id: canonical},
    keys may be strings, as in scene data saved as JSON: same_geometry)."""
    ids = np.asarray(ids)
    if not same:
        return ids
    lut_from = np.array([int(k) for k in same], dtype=np.int64)
    lut_to = np.array([int(v) for v in same.values()], dtype=np.int64)
    out = ids.copy()
    for a, b in zip(lut_from, lut_to, strict=True):
        out[ids == a] = b
    return out


def coverage(ref_ids, test_ids, same: dict | None = None) -> dict:
    """Agreement of two id images (H, W); ``same`` merges duplicate objects (:func:`canonical`).

    Returns ``mask`` (bool, ids equal once merged), ``shading_mask`` (the pixels whose shading is
    compared: ids equal before merging too; where the renderers show different members of a
    group, which coincide, each shows its own material), ``coverage_mismatch`` (fraction of pixels where they differ),
    ``pixels``, ``hit_fraction`` (pixels where the reference hits an object), ``n_mismatch`` and its
    three kinds: ``ref_only`` (reference hits, test misses),
    ``test_only`` (the other way) and ``different`` (both hit, different objects).
    """
    ref = canonical(ref_ids, same)
    test = canonical(test_ids, same)
    if ref.shape != test.shape:
        raise ValueError(f"id image sizes differ: reference {ref.shape[::-1]}, test {test.shape[::-1]}")
    mask = ref == test
    n = int(mask.size)
    bad = ~mask
    return {
        "mask": mask, "shading_mask": mask & (np.asarray(ref_ids) == np.asarray(test_ids)), "pixels": n, "n_mismatch": int(bad.sum()),
        "coverage_mismatch": float(bad.sum()) / n if n else 0.0,
        "hit_fraction": float(np.mean(ref != 0)) if n else 0.0,  # 0: the frame shows no object at all
        "ref_only": int(np.sum(bad & (ref != 0) & (test == 0))),
        "test_only": int(np.sum(bad & (ref == 0) & (test != 0))),
        "different": int(np.sum(bad & (ref != 0) & (test != 0))),
    }


def shading_on(ref, test, mask, failthresh: float = FAIL_THRESHOLD) -> dict:
    """mean_abs (over every channel value of the masked pixels), max_abs and fail_fraction (masked
    pixels with any channel off by more than ``failthresh``, over the masked pixels)."""
    ref = np.asarray(ref, dtype=np.float64)
    test = np.asarray(test, dtype=np.float64)
    if ref.ndim == 2:
        ref, test = ref[:, :, None], test[:, :, None]
    c = min(ref.shape[2], test.shape[2], 3)
    return shading_of_diff(np.abs(test[:, :, :c] - ref[:, :, :c]), mask, failthresh)


def shading_of_diff(diff, mask, failthresh: float = FAIL_THRESHOLD) -> dict:
    """:func:`shading_on` from |test − ref| per channel (H, W, C), when the caller has it already."""
    diff = np.asarray(diff)
    mask = np.asarray(mask, dtype=bool)
    if diff.ndim == 3 and diff.shape[2] == 3 and mask.any():  # per pixel first: no (N, 3) copy to reduce
        total = diff[:, :, 0] + diff[:, :, 1] + diff[:, :, 2]
        worst = np.maximum(np.maximum(diff[:, :, 0], diff[:, :, 1]), diff[:, :, 2])[mask]
        return {"mean_abs": float(total[mask].sum() / (3 * worst.size)), "max_abs": float(worst.max()),
                "fail_fraction": float(np.count_nonzero(worst > failthresh) / worst.size), "pixels": int(worst.size)}
    d = diff[mask]
    if d.size == 0:
        return {"mean_abs": 0.0, "max_abs": 0.0, "fail_fraction": 0.0, "pixels": 0}
    return {"mean_abs": float(d.mean()), "max_abs": float(d.max()),
            "fail_fraction": float(np.mean(d.max(axis=1) > failthresh)), "pixels": int(d.shape[0])}


def baseline_parts(ref, test, ref_ids, test_ids, same: dict | None = None,
                   shading_max: float = SHADING_MEAN_MAX, coverage_max: float = COVERAGE_MAX) -> dict:
    """The baseline's two parts for one pass: ``shading`` (on agreeing pixels) and ``coverage``,
    each with ``ok``; ``ok`` when both hold. ``same``: the scene data's ``same_geometry``."""
    cov = coverage(ref_ids, test_ids, same)
    sh = shading_on(ref, test, cov["shading_mask"])
    sh["ok"] = sh["mean_abs"] <= shading_max
    cv = {k: v for k, v in cov.items() if k not in ("mask", "shading_mask")}
    cv["ok"] = cov["coverage_mismatch"] <= coverage_max
    return {"shading": sh, "coverage": cv, "ok": sh["ok"] and cv["ok"]}


def same_geometry(doc: dict, pairs=None) -> dict:
    """{object id: smallest id of its group} for objects that lie on top of each other.

    Duplicated objects (identical world-space triangles) and objects with coinciding faces
    (:func:`coplanar_overlaps`: tiles, decals, a collider on its floor; ``pairs`` when already
    computed) are common in user files; which one a ray hits is arbitrary in each renderer
    (z-fighting), so the coverage comparison counts each group as one object (the shading only where
    both renderers show the same member: :func:`coverage`'s ``shading_mask``). Two instances are duplicates when their meshes hold the same triangles and
    their matrices are equal (a mesh used once is stored in world space, under an identity matrix:
    scene_desc's doc).
    """
    from .scene_desc import mesh

    parent: dict = {}

    def find(a):
        while parent.get(a, a) != a:
            a = parent[a]
        return a

    def union(a, b):
        a, b = find(a), find(b)
        if a != b:
            parent[max(a, b)] = min(a, b)

    mesh_hash = []
    for m in range(len(doc["meshes"])):
        g = mesh(doc, m)
        mesh_hash.append(hashlib.sha256(np.round(np.asarray(g["vertices"], np.float64), 6).tobytes()
                                        + np.asarray(g["faces"], np.int64).tobytes()).digest())
    mats = np.round(np.asarray(doc["instance_matrix"], np.float64), 6)
    ids = [int(doc["sources"][s]["object_id"]) for s in np.asarray(doc["instance_source"]).tolist()]
    first: dict = {}
    for i, k in enumerate(np.asarray(doc["instance_mesh"]).tolist()):
        union(first.setdefault(mesh_hash[k] + mats[i].tobytes(), ids[i]), ids[i])
    for a, b in (coplanar_overlaps_doc(doc, eye(doc)) if pairs is None else pairs):
        union(a, b)
    return {str(i): find(i) for i in sorted(set(ids)) if find(i) != i}


PLANE_DIGITS = 4  # a plane's normal rounded to 1e-4, its offset to 1e-5 of the scene's extent


def _rows_as_items(a) -> np.ndarray:
    """Each row of an int64 (N, 4) array as one opaque item: np.unique on them is a 1-D sort."""
    return np.ascontiguousarray(a).view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).ravel()


ORIENTATION_FREE = True  # False: faces coincide only facing the same way (the tests' positive control)


def eye(doc: dict) -> np.ndarray:
    """The camera's position in world space (the scene document's camera matrix)."""
    return np.asarray(doc["camera"]["matrix"], dtype=np.float64)[:3, 3]


SIDE_TOL = 1e-3  # of the scene's extent: a body thinner than this over the plane counts as flat


def body_side(v, n, d, lo, hi, scale) -> int:
    """Which side of the plane n·p = d the object with vertices ``v`` lies on over the box ``lo``–``hi``
    (the extent of its own faces in that plane): +1, −1, or 0 (flat there, or no vertex over it).
    Its vertices whose projection on the plane falls in the box say it: the one farthest from the
    plane (a cone's apex over its base)."""
    tol = SIDE_TOL * scale
    s = v @ n - d
    proj = v - s[:, None] * n
    over = np.all((proj >= lo - tol) & (proj <= hi + tol), axis=1)
    if not over.any():
        return 0
    far = s[over][np.argmax(np.abs(s[over]))]
    return 0 if abs(far) <= tol else int(np.sign(far))


PAIR_CHUNK = 1 << 20  # candidate pairs tested at once (memory: ~100 bytes each)


def box_pairs(lo, hi, oid, tol) -> np.ndarray:
    """:func:`_plane_pairs` of one plane's boxes."""
    return _plane_pairs(np.zeros(len(lo), np.int64), lo, hi, oid, tol)


def _plane_pairs(group, lo, hi, oid, tol) -> np.ndarray:
    """(i, j) pairs, i < j, of boxes (N, 3) in the same plane (``group``: dense plane numbers) and of
    different objects that overlap by more than ``tol`` along at least two axes and are apart by no
    more than ``tol`` along any (regions of one plane whose boxes are apart cannot overlap). One sort
    and sweep for all planes, each along the axis its boxes spread most: a regular array of objects
    costs its neighbours, not all pairs of a plane's boxes."""
    n = len(lo)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    ng = int(group.max()) + 1
    gmin = np.full((ng, 3), np.inf)
    gmax = np.full((ng, 3), -np.inf)
    np.minimum.at(gmin, group, lo)
    np.maximum.at(gmax, group, lo)
    ax = np.argmax(gmax - gmin, axis=1)[group]
    rows = np.arange(n)
    val = lo[rows, ax] - gmin[group, ax]
    top = hi[rows, ax] - gmin[group, ax]
    stride = float(np.max(top)) + 2.0 * tol + 1.0  # planes one after the other on one axis
    key, key_top = val + group * stride, top + group * stride
    srt = np.argsort(key, kind="stable")
    end = np.searchsorted(key[srt], key_top[srt] + tol, side="right")
    n_after = np.maximum(end - rows - 1, 0)  # candidates j > i in its plane, not apart along its axis
    lo_s, hi_s, oid_s = lo[srt], hi[srt], oid[srt]
    out = []
    first = 0
    cum_all = np.cumsum(n_after)
    while first < n:  # chunks of rows whose candidates fit PAIR_CHUNK
        base = cum_all[first - 1] if first else 0
        last = max(first + 1, int(np.searchsorted(cum_all, base + PAIR_CHUNK, side="right")))
        r = np.arange(first, min(last, n))
        k = n_after[r]
        i = np.repeat(r, k)
        if len(i):
            j = i + 1 + (np.arange(len(i)) - np.repeat(np.cumsum(k) - k, k))
            over = np.minimum(hi_s[i], hi_s[j]) - np.maximum(lo_s[i], lo_s[j])
            keep = np.all(over >= -tol, axis=1) & (np.sum(over > tol, axis=1) >= 2) & (oid_s[i] != oid_s[j])
            a, b = srt[i[keep]], srt[j[keep]]
            out.append(np.column_stack([np.minimum(a, b), np.maximum(a, b)]))
        first = min(last, n)
    return np.concatenate(out) if out else np.zeros((0, 2), np.int64)


def coplanar_overlaps(objects, eye=None) -> list:
    """(id, id) pairs of objects with triangles in a common plane whose extents overlap in it.

    Such surfaces coincide (a map tile's top on another's, a decal, an inside-out tile under a
    floor): each renderer shows one of them, arbitrarily. Not counted: a contact that a body hides,
    an object resting on another (a cone's base on its floor), where one object's body
    (:func:`body_side`, over its own faces in the plane) lies on the side of the plane of ``eye``, the
    camera's position (without ``eye``: where the two bodies lie on opposite sides). Planes match
    to 1e-4 in the normal, 1e-5 of the scene's extent in the offset. ``objects``: world-space
    ``{"object_id", "vertices", "faces"}``; :func:`coplanar_overlaps_doc` is the same on a scene
    document's meshes and instances, without making every instance's world-space copy.

    Cost: the planes are grouped once (a sort), a plane of one object's is skipped, and within a
    plane only the pairs whose boxes meet are tested (:func:`box_pairs`, a sort and sweep), so a
    regular array of instances (tiles, props on flat ground) costs about its size, not its square;
    each object's side of a plane is found once (:func:`body_side`).
    """
    meshes = [(np.asarray(o["vertices"], np.float64).reshape(-1, 3), np.asarray(o["faces"]).reshape(-1, 3))
              for o in objects]
    return coplanar_instances(meshes, np.arange(len(meshes)), None, [int(o["object_id"]) for o in objects], eye)


def coplanar_overlaps_doc(doc: dict, eye=None) -> list:
    """:func:`coplanar_overlaps` of a scene document (``scene_desc``): each mesh's triangles under
    each of its instances' matrices, a chunk of instances at a time."""
    from .scene_desc import matrix4, mesh

    meshes = []
    for m in range(len(doc["meshes"])):
        g = mesh(doc, m)
        meshes.append((np.asarray(g["vertices"], np.float64).reshape(-1, 3), np.asarray(g["faces"]).reshape(-1, 3)))
    oid = [int(doc["sources"][s]["object_id"]) for s in np.asarray(doc["instance_source"]).tolist()]
    return coplanar_instances(meshes, doc["instance_mesh"], matrix4(doc["instance_matrix"]), oid, eye)


CHUNK_VALUES = 1 << 22  # vertex or triangle coordinates of a chunk of instances transformed at once


def _world(meshes, inst_mesh, mats, k):
    """World-space vertices (len(k), V, 3) of instances ``k`` (all of one mesh); ``mats`` None: identity."""
    v = meshes[int(inst_mesh[k[0]])][0]
    if mats is None:
        return np.broadcast_to(v, (len(k), *v.shape))
    m = mats[k]
    return v[None] @ np.swapaxes(m[:, :3, :3], 1, 2) + m[:, None, :3, 3]


def _by_mesh(inst_mesh, n_meshes) -> list:
    """The instances of each mesh (index arrays), from one sort."""
    by_mesh = np.argsort(inst_mesh, kind="stable")
    bounds = np.searchsorted(inst_mesh[by_mesh], np.arange(n_meshes + 1))
    return [by_mesh[bounds[m]:bounds[m + 1]] for m in range(n_meshes)]


def _instance_planes(meshes, inst_mesh, mats, scale):
    """Per instance and plane of its triangles: (instance, key item, min corner, max corner), as
    one object at a time gave them (keys: the normal in 1e-4, turned so that its first clear component
    is positive, orientation-free: both renderers shade either side of a face, and an inside-out
    mesh's faces z-fight all the same; the offset in 1e-5 of the extent), for every instance of
    each mesh at once."""
    out = []
    for (_v, f), ks in zip(meshes, _by_mesh(inst_mesh, len(meshes)), strict=True):
        if not len(ks) or not len(f):
            continue
        step = max(1, CHUNK_VALUES // max(1, 9 * len(f)))
        for c in range(0, len(ks), step):
            k = ks[c:c + step]
            p = _world(meshes, inst_mesh, mats, k)[:, f]  # (c, F, 3, 3)
            n = np.cross(p[..., 1, :] - p[..., 0, :], p[..., 2, :] - p[..., 0, :])
            n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
            if ORIENTATION_FREE:
                lead = np.argmax(np.abs(n) > 1e-6, axis=-1)
                n *= np.sign(np.take_along_axis(n, lead[..., None], axis=-1))
            d = np.einsum("ktc,ktc->kt", n, p[..., 0, :])
            keys = np.concatenate([np.broadcast_to(k[:, None, None], (*d.shape, 1)),
                                   np.round(n * 10**PLANE_DIGITS), np.round(d / (1e-5 * scale))[..., None]],
                                  axis=-1).astype(np.int64).reshape(-1, 5)
            inv, first = _group_rows(keys)
            order = np.argsort(inv, kind="stable")
            starts = np.searchsorted(inv[order], np.arange(len(first)))
            lo = np.minimum.reduceat(p.min(axis=2).reshape(-1, 3)[order], starts)
            hi = np.maximum.reduceat(p.max(axis=2).reshape(-1, 3)[order], starts)
            rows = keys[first]
            out.append((rows[:, 0], rows[:, 1:], lo, hi))
    return out


_MIX = np.uint64(0x9E3779B97F4A7C15)


def _group_rows(a) -> tuple:
    """(inverse, first): a dense group number per row of the int64 array ``a`` (R, C), equal rows
    alike, and each group's first row. Rows are hashed to one 64-bit number and those sorted (a
    sort of the rows themselves compares bytes and is several times slower); a collision, checked
    for, falls back to that sort."""
    a = np.ascontiguousarray(a, dtype=np.int64)
    h = np.zeros(len(a), np.uint64)
    for c in range(a.shape[1]):
        h = (h ^ a[:, c].view(np.uint64)) * _MIX
        h ^= h >> np.uint64(31)
    _, first, inv = np.unique(h, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    if not np.array_equal(a[first[inv]], a):  # two different rows with one hash
        _, first, inv = np.unique(_rows_as_items(a), return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
    return inv, first


def coplanar_instances(meshes, inst_mesh, mats, inst_oid, eye=None) -> list:
    """:func:`coplanar_overlaps` of instances: ``meshes`` [(vertices, faces)], ``inst_mesh`` each
    instance's mesh, ``mats`` their (N, 4, 4) matrices (None: the meshes are in world space),
    ``inst_oid`` their object ids."""
    inst_mesh = np.asarray(inst_mesh, np.int64).reshape(-1)
    inst_oid = np.asarray(inst_oid, np.int64).reshape(-1)
    mats = None if mats is None else np.asarray(mats, np.float64)
    if not len(inst_mesh):
        return []
    scale = 1.0  # the largest world coordinate (the tolerances are fractions of it)
    for m, ks in enumerate(_by_mesh(inst_mesh, len(meshes))):
        step = max(1, CHUNK_VALUES // max(1, 3 * len(meshes[m][0])))
        for c in range(0, len(ks), step) if meshes[m][0].size else ():
            scale = max(scale, float(np.max(np.abs(_world(meshes, inst_mesh, mats, ks[c:c + step])))))
    rows = _instance_planes(meshes, inst_mesh, mats, scale)
    if len({int(x) for r in rows for x in np.unique(r[0])}) < 2:
        return []
    which, keys, lo, hi = (np.concatenate(c) for c in zip(*rows, strict=True))
    oid = inst_oid[which]
    verts: dict = {}

    def world_verts(x):
        if x not in verts:
            verts[x] = _world(meshes, inst_mesh, mats, np.array([x]))[0]
        return verts[x]

    inv = _group_rows(keys)[0]
    # the planes that several objects have (few): their rows, and the pairs whose boxes meet in them
    per = np.unique(inv * (int(oid.max()) + 1) + oid) // (int(oid.max()) + 1)
    n_obj = np.bincount(per, minlength=int(inv.max()) + 1)
    shared = np.nonzero(n_obj[inv] >= 2)[0]
    tol = 1e-5 * scale
    out = set()
    if not len(shared):
        return []
    dense = np.unique(inv[shared], return_inverse=True)[1].reshape(-1)
    pairs = shared[_plane_pairs(dense, lo[shared], hi[shared], oid[shared], tol)]
    plane: dict = {}  # per plane: its normal, offset, the eye's side, each object's side
    for a, b in pairs[np.argsort(inv[pairs[:, 0]], kind="stable")] if len(pairs) else ():
        pair = (int(min(oid[a], oid[b])), int(max(oid[a], oid[b])))
        if pair in out:
            continue
        g = int(inv[a])
        if g not in plane:
            key = keys[a]
            n = key[:3] / 10**PLANE_DIGITS
            n /= max(float(np.linalg.norm(n)), 1e-300)
            d = float(key[3]) * 1e-5 * scale
            eye_side = 0 if eye is None else body_side(np.asarray(eye, np.float64).reshape(1, 3), n, d,
                                                       np.full(3, -np.inf), np.full(3, np.inf), scale)
            plane[g] = (n, d, eye_side, {})
        n, d, eye_side, side = plane[g]
        for x in (a, b):
            if x not in side:
                side[x] = body_side(world_verts(int(which[x])), n, d, lo[x], hi[x], scale)
        sides = [side[a], side[b]]
        hidden = eye_side in sides if eye_side else (sides[0] * sides[1] < 0)
        if not hidden:
            out.add(pair)
    return sorted(out)
