"""Coinciding-face detection (``coverage.coplanar_overlaps``) on a large regular array: the planes are
grouped once, one object's planes skipped, and only boxes that meet are tested. The result is the old
all-pairs loop's (kept here as the reference, as it was), on an input with true coinciding faces
among hundreds of objects sharing planes; the times of both are printed, a figure, not a limit."""

from __future__ import annotations

import time

import numpy as np
from phong_approx.core import coverage


def _planes(v, f, scale):
    """(keys, min corners, max corners) of an object's triangles' planes, one per plane (a key: the
    normal in 1e-4, turned so that its first clear component is positive, and the offset in 1e-5 of
    the extent, as integers, seen as one item). Orientation-free: both renderers shade either side
    of a face, and an inside-out mesh's faces (a tile whose top faces down) z-fight all the same."""
    p = v[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
    if coverage.ORIENTATION_FREE:  # one orientation per plane: first clear component > 0
        lead = np.argmax(np.abs(n) > 1e-6, axis=-1)
        n *= np.sign(n[np.arange(len(n)), lead])[:, None]
    d = np.einsum("tc,tc->t", n, p[:, 0])
    keys = np.column_stack([np.round(n * 10**coverage.PLANE_DIGITS), np.round(d / (1e-5 * scale))]).astype(np.int64)
    uk, inv = np.unique(np.ascontiguousarray(keys).view(np.dtype((np.void, 32))).ravel(), return_inverse=True)
    inv = inv.reshape(-1)
    lo = np.full((len(uk), 3), np.inf)
    hi = np.full((len(uk), 3), -np.inf)
    np.minimum.at(lo, inv, p.min(axis=1))
    np.maximum.at(hi, inv, p.max(axis=1))
    return uk, lo, hi


def _reference(objects, eye=None) -> list:
    """The all-pairs version the fast one replaced, verbatim but for its name."""
    verts = [np.asarray(o["vertices"], np.float64).reshape(-1, 3) for o in objects]
    if not verts:
        return []
    scale = max(1.0, max(float(np.max(np.abs(v))) if v.size else 0.0 for v in verts))
    rows = []
    for k_obj, (o, v) in enumerate(zip(objects, verts, strict=True)):
        f = np.asarray(o["faces"]).reshape(-1, 3)
        if len(f):
            k, lo, hi = _planes(v, f, scale)
            rows.append((np.full(len(k), int(o["object_id"])), np.full(len(k), k_obj), k, lo, hi))
    if len(rows) < 2:
        return []
    oid, which, keys, lo, hi = (np.concatenate(c) for c in zip(*rows, strict=True))
    _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    tol = 1e-5 * scale
    out = set()
    for g in np.nonzero(counts > 1)[0]:
        idx = np.nonzero(inv == g)[0]
        key = np.frombuffer(keys[idx[0]].tobytes(), np.int64)
        n = key[:3] / 10**coverage.PLANE_DIGITS
        n /= max(float(np.linalg.norm(n)), 1e-300)
        d = float(key[3]) * 1e-5 * scale
        eye_side = 0 if eye is None else coverage.body_side(np.asarray(eye, np.float64).reshape(1, 3), n, d,
                                                            np.full(3, -np.inf), np.full(3, np.inf), scale)
        for i, a in enumerate(idx):
            for b in idx[i + 1:]:
                pair = (int(min(oid[a], oid[b])), int(max(oid[a], oid[b])))
                if oid[a] == oid[b] or pair in out:
                    continue
                c_lo, c_hi = np.maximum(lo[a], lo[b]), np.minimum(hi[a], hi[b])
                if np.sum(c_hi - c_lo > tol) < 2:
                    continue
                sides = [coverage.body_side(verts[which[x]], n, d, lo[x], hi[x], scale) for x in (a, b)]
                hidden = eye_side in sides if eye_side else (sides[0] * sides[1] < 0)
                if not hidden:
                    out.add(pair)
    return sorted(out)


def _sphere(c, r=0.4, u=12, v=6):
    vs = [[c[0] + r * np.sin(np.pi * i / v) * np.cos(2 * np.pi * j / u),
           c[1] + r * np.sin(np.pi * i / v) * np.sin(2 * np.pi * j / u), c[2] + r * np.cos(np.pi * i / v)]
          for i in range(v + 1) for j in range(u)]
    fs = []
    for i in range(v):
        for j in range(u):
            a, b = i * u + j, i * u + (j + 1) % u
            if i > 0:
                fs.append([a, b, b + u])
            if i < v - 1:
                fs.append([a, b + u, a + u])
    return np.array(vs), np.array(fs)


def _quad(x0, y0, x1, y1, z=0.0, tilt=0.0):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    v[:, 2] += tilt * v[:, 0]
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _box(x0, y0, x1, y1, z0, z1):
    v = np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)], float)
    f = [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3],
         [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]]
    return v, np.array(f)


def _scene(n):
    """A floor, an n × n array of spheres on it (their facets share planes along rows and columns),
    tiles lying on the floor (coinciding with it and, two of them, with each other), a tilted decal
    on a tilted panel, and boxes resting on the floor (a contact their bodies hide)."""
    objs = []

    def add(vf):
        objs.append({"object_id": len(objs) + 1, "vertices": vf[0], "faces": vf[1]})

    add(_quad(-1, -1, n + 1, n + 1))  # the floor: 1
    for x in range(n):
        for y in range(n):
            add(_sphere((x + 0.5, y + 0.5, 0.4)))
    add(_quad(0.1, 0.1, 0.3, 0.3))  # tiles on the floor
    add(_quad(0.2, 0.2, 0.35, 0.35))  # overlapping the first tile too
    add(_quad(2.1, 0.05, 2.4, 0.2))
    add(_quad(-0.9, -0.9, -0.2, -0.2, 0.5, tilt=0.3))  # a tilted panel and its decal
    add(_quad(-0.7, -0.7, -0.4, -0.4, 0.5, tilt=0.3))
    for k in range(3):
        add(_box(k * 1.0 + 0.05, n + 0.1, k * 1.0 + 0.45, n + 0.5, 0.0, 0.3))
    return objs


def test_a_large_array_gives_the_old_pairs_in_a_fraction_of_the_time():
    objs = _scene(14)
    eye = np.array([7.0, -12.0, 9.0])
    t0 = time.perf_counter()
    new = coverage.coplanar_overlaps(objs, eye)
    t_new = time.perf_counter() - t0
    t0 = time.perf_counter()
    old = _reference(objs, eye)
    t_old = time.perf_counter() - t0
    floor, tiles = 1, [len(objs) - 7, len(objs) - 6, len(objs) - 5]
    panel, decal = len(objs) - 4, len(objs) - 3
    want = {(floor, tiles[0]), (floor, tiles[1]), (floor, tiles[2]), (tiles[0], tiles[1]), (panel, decal)}
    assert set(old) == want  # the reference finds exactly the coinciding faces built here
    assert new == old
    assert coverage.coplanar_overlaps(objs) == _reference(objs)  # without the camera too
    print(f"\ncoplanar_overlaps, {len(objs)} objects: {t_new:.2f} s (the all-pairs loop: {t_old:.2f} s)")


def test_boxes_apart_in_one_axis_are_not_candidates():
    """Two regions of one tilted plane whose boxes overlap in two axes but are apart in the third
    cannot coincide: no candidate (the all-pairs loop let them through to the side test)."""
    lo = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    hi = np.array([[1.0, 1.0, 1.0], [3.0, 1.0, 1.0]])
    assert len(coverage.box_pairs(lo, hi, np.array([1, 2]), 1e-5)) == 0
    hi2 = hi.copy()
    hi2[0, 0] = 2.5  # now they meet
    assert coverage.box_pairs(lo, hi2, np.array([1, 2]), 1e-5).tolist() == [[0, 1]]
    assert len(coverage.box_pairs(lo, hi2, np.array([1, 1]), 1e-5)) == 0  # one object's


def test_instances_of_shared_meshes_give_the_pairs_of_their_world_copies():
    """The per-mesh path (each mesh's triangles under its instances' matrices, as the extraction
    calls it on a scene document) against the reference on every instance's world-space copy: a
    grid of sphere instances, tile instances turned and lying on a floor (two overlapping), a tilted
    board with a decal instance on it."""
    sphere, tile = _sphere((0.0, 0.0, 0.4)), _quad(-0.1, -0.1, 0.1, 0.1)
    floor, board = _quad(-1, -1, 13, 13), _quad(-0.9, -0.9, -0.2, -0.2, 0.5, tilt=0.3)
    meshes = [sphere, tile, floor, board]
    inst, mats = [], []

    def place(m, x=0.0, y=0.0, z=0.0, turn=0.0, tilt=0.0):
        c, s = np.cos(turn), np.sin(turn)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        if tilt:
            a = np.arctan(tilt)  # about y, as the board's slope z = 0.5 + tilt·x
            rot = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]]) @ rot
        mat = np.eye(4)
        mat[:3, :3], mat[:3, 3] = rot, (x, y, z)
        inst.append(m)
        mats.append(mat)

    place(2)
    place(3)
    for x in range(12):
        for y in range(12):
            place(0, x + 0.5, y + 0.5)
    place(1, 0.2, 0.2, turn=0.3)
    place(1, 0.3, 0.25, turn=1.1)  # overlaps the first tile
    place(1, 3.0, 0.05)
    place(1, -0.55, -0.55, 0.5 + 0.3 * -0.55, tilt=0.3)  # a decal on the board
    oid = np.arange(1, len(inst) + 1)
    mats = np.array(mats)
    world = [{"object_id": int(o), "vertices": meshes[m][0] @ mt[:3, :3].T + mt[:3, 3], "faces": meshes[m][1]}
             for o, m, mt in zip(oid, inst, mats, strict=True)]
    eye = np.array([6.0, -12.0, 9.0])
    got = coverage.coplanar_instances(meshes, inst, mats, oid, eye)
    want = _reference(world, eye)
    n = len(inst)
    assert {(1, n - 3), (1, n - 2), (1, n - 1), (n - 3, n - 2), (2, n)} <= set(want)
    assert got == want
