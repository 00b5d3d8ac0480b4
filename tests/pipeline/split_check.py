"""`python split_check.py`: does ``core.cycles_normals.split_vertices`` split a mesh as Blender's own
``Mesh.split_faces`` does (the split Cycles makes of a corner-domain mesh)? Prints one JSON line,
per mesh: its vertex count before and after Blender's split, and whether the corners that share a
vertex in Blender's split copy are exactly those ``split_vertices`` labels alike ("cycles"), and the
same with the edges of flat faces left unsplit ("sharp_only", a wrong rule, the positive control).

The meshes: those of ``make_normals_blends.py`` (an hourglass, three fins on one edge, a grid of
twisted quads), the hourglass with an edge at its bow-tie vertex marked sharp, and UV spheres with
random flat faces and sharp edges. Asserts nothing.
"""

import json
import random
import sys
from pathlib import Path

import bpy
import numpy as np
from phong_approx.core import cycles_normals

sys.path.insert(0, str(Path(__file__).parent))
import make_normals_blends  # noqa: E402  (after the path: a script of this folder)


def _same_partition(a, b) -> bool:
    pairs = set(zip(np.asarray(a).tolist(), np.asarray(b).tolist(), strict=True))
    return len(pairs) == len({p[0] for p in pairs}) == len({p[1] for p in pairs})


def _get(coll, key, n, dtype):
    a = np.empty(n, dtype=dtype)
    coll.foreach_get(key, a)
    return a


def _arrays(me):
    n_l, n_f, n_e = len(me.loops), len(me.polygons), len(me.edges)
    return (_get(me.loops, "vertex_index", n_l, np.int32), _get(me.loops, "edge_index", n_l, np.int32),
            _get(me.polygons, "loop_start", n_f, np.int32), _get(me.polygons, "loop_total", n_f, np.int32),
            _get(me.polygons, "use_smooth", n_f, bool), _get(me.edges, "vertices", 2 * n_e, np.int32),
            _get(me.edges, "use_edge_sharp", n_e, bool))


def check(me) -> dict:
    cv, ce, start, size, smooth, ev, sharp = _arrays(me)
    flat_edges = np.zeros_like(sharp)
    flat_edges[ce[np.repeat(~smooth, size)]] = True
    copy = me.copy()
    copy.split_faces()
    split_cv = _arrays(copy)[0]
    out = {"verts": len(me.vertices), "split_verts": len(copy.vertices)}
    bpy.data.meshes.remove(copy)
    for rule, split in (("cycles", sharp | flat_edges), ("sharp_only", sharp)):
        out[rule] = _same_partition(cycles_normals.split_vertices(cv, ce, start, ev, split), split_cv)
    return out


def main():
    import bmesh  # after bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    make_normals_blends.bow_tie(scene)
    make_normals_blends.twisted(scene)
    res = {ob.name: check(ob.data) for ob in scene.objects if ob.type == "MESH"}
    me = bpy.data.meshes["Hourglass"].copy()
    for e in me.edges:  # an edge at the bow-tie vertex: the split separates its two fans there
        e.use_edge_sharp = set(e.vertices) == {0, 3}
    res["Hourglass, apex edge sharp"] = check(me)
    rng = random.Random(7)
    for t in range(5):
        bm = bmesh.new()
        bmesh.ops.create_uvsphere(bm, u_segments=12, v_segments=8, radius=1.0)
        me = bpy.data.meshes.new(f"Sphere {t}")
        bm.to_mesh(me)
        bm.free()
        for p in me.polygons:
            p.use_smooth = rng.random() > 0.1 * t
        for e in me.edges:
            e.use_edge_sharp = rng.random() < 0.08 * t
        res[me.name] = check(me)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
