"""The normal Cycles shades each corner of a corner-domain mesh with (numpy, no bpy).

When a mesh's normals domain is the corner (sharp edges, custom normals, a Weighted Normal or a Bevel
that hardens normals, imported split normals), Cycles (intern/cycles/blender/mesh.cpp and util.h,
Blender 4.1 to 5.0) does not keep one normal per corner: it copies the mesh, splits the copy along
its sharp edges and the edges of its flat faces (``Mesh.split_faces``, i.e. ``geometry::split_edges``),
and stores ONE normal per vertex of the copy, writing each triangle's three corner normals in turn
(triangle order, corners 0, 1, 2), so the last corner written wins. Every triangle is then
smooth-shaded with those vertex normals, whatever its face's smooth flag.

Where the split separates every fan of corners around a vertex (a manifold mesh), that is Blender's
corner normal everywhere. Where it does not, the fans meeting at one vertex share one normal in
Cycles: a bow-tie vertex (two fans that touch at a point only, no split edge at it), an edge of
three or more faces (Blender's corner normals treat it as sharp; the split does not, unless it is
marked), corner normals that differ inside one fan (free custom normals).

:func:`split_vertices` says which vertex of the split copy each corner lands on (as
``geometry::split_edges`` does: at a vertex with a split edge, the corners joined through the
vertex's other edges stay together; a vertex without one is left as it is);
:func:`last_written` gives each corner its vertex's last-written normal.
"""

from __future__ import annotations

import numpy as np


def split_vertices(corner_verts, corner_edges, face_start, edge_verts, split_edge) -> np.ndarray:
    """(L,) a label per corner: equal labels ⇔ the same vertex after splitting ``split_edge``.

    ``corner_verts``/``corner_edges`` (L,): each corner's vertex and the edge from it to the next
    corner of its face; ``face_start`` (F,): each face's first corner (faces' corners contiguous,
    in order); ``edge_verts`` (E, 2); ``split_edge`` (E,) bool.
    """
    corner_verts = np.asarray(corner_verts, dtype=np.int64)
    corner_edges = np.asarray(corner_edges, dtype=np.int64)
    edge_verts = np.asarray(edge_verts, dtype=np.int64).reshape(-1, 2)
    split_edge = np.asarray(split_edge, dtype=bool)
    n_l, n_e = len(corner_verts), len(edge_verts)
    if n_l == 0:
        return np.zeros(0, dtype=np.int64)
    start = np.asarray(face_start, dtype=np.int64)
    size = np.diff(np.append(start, n_l))
    face_of = np.repeat(np.arange(len(start)), size)
    first = start[face_of]
    c = np.arange(n_l)
    prev = np.where(c == first, first + size[face_of] - 1, c - 1)
    n_v = int(max(corner_verts.max(), edge_verts.max() if n_e else 0)) + 1
    touched = np.zeros(n_v, dtype=bool)
    touched[edge_verts[split_edge].ravel()] = True
    at = touched[corner_verts]
    # a vertex without a split edge keeps its corners: its label is n_l + the vertex
    label = n_l + corner_verts
    tc = np.nonzero(at)[0]
    if len(tc) == 0:
        return label
    # the others: a graph of their corners (0..len(tc)-1) and the ends of their unsplit edges, each
    # end (2e or 2e+1) joining the corners of that vertex whose faces have that edge
    ends, who = [], []
    for e in (corner_edges[tc], corner_edges[prev[tc]]):  # the corner's two edges at its vertex
        keep = ~split_edge[e]
        ends.append(2 * e[keep] + (edge_verts[e[keep], 1] == corner_verts[tc[keep]]))
        who.append(np.nonzero(keep)[0])
    ends, who = np.concatenate(ends), np.concatenate(who)
    end_ids, end_of = np.unique(ends, return_inverse=True)
    comp = _components(len(tc) + len(end_ids), who, len(tc) + end_of.ravel())
    label[tc] = tc[comp[:len(tc)]]  # each component's smallest corner: not a vertex label (≥ n_l)
    return label


def _components(n: int, a, b) -> np.ndarray:
    """Each of ``n`` nodes' connected component (links a[i]–b[i]), as its smallest node."""
    label = np.arange(n)
    while True:
        la, lb = label[a], label[b]
        differ = la != lb
        if not differ.any():
            return label
        # hook each root onto the smaller root it is linked to, then flatten the trees
        np.minimum.at(label, np.maximum(la, lb)[differ], np.minimum(la, lb)[differ])
        while True:
            up = label[label]
            if np.array_equal(up, label):
                break
            label = up


def last_written(vertex_of, tri_corners, corner_normals) -> np.ndarray:
    """(L, 3): each corner's normal replaced by the one written last to its vertex (``vertex_of``,
    :func:`split_vertices`) when the triangles' corners (``tri_corners`` (T, 3), in order) write
    their normals one after another."""
    order = np.asarray(tri_corners, dtype=np.int64).ravel()
    normals = np.asarray(corner_normals)
    out = normals.copy()
    if len(order) == 0:
        return out
    v = np.asarray(vertex_of, dtype=np.int64)[order]
    last = np.full(int(v.max()) + 1, -1, dtype=np.int64)
    np.maximum.at(last, v, np.arange(len(order)))  # per vertex: the position written last
    out[order] = normals[order[last[v]]]
    return out
