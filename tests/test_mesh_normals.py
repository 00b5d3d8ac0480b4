"""Mesh normals as Cycles shades them, in a CORNER-domain mesh: every triangle smooth (flat faces too,
with their polygon's normal: custom normals, Bevel's hardened normals, Weighted Normal, non-planar
flat faces) and one normal per vertex of Cycles' split copy (bow-tie vertices, an edge of three
faces). Each class on a small synthetic .blend (tests/pipeline/make_normals_blends.py) through every
stage (real_file_check.py: real bpy/Cycles, POV-Ray), each with its positive control (the old
normals fail); the split itself checked against Blender's own ``Mesh.split_faces``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from phong_approx.core import cycles_normals

from tests.pipeline import suite

WIDTH = 64


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("normals")
    out = {"dir": d}
    for kind in ("corner-flat", "bow-tie", "twisted", "twisted-face", "twisted-mixed"):
        out[kind] = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_normals_blends.py", kind, out[kind])
    return out


def _check(files, kind, *flags):
    return suite.real_file_check(files[kind], files["dir"] / f"{kind}{''.join(flags)}", WIDTH, *flags)


def _passes(res):
    """The baseline holds to Cycles' noise: mean error below 1e-5, no failing pixel, same coverage."""
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    for p in ("beauty", "specular"):
        r = res["passes"][p]
        assert r["ref_max"] > 0.05, p
        assert r["full"]["mean_abs"] <= 1e-5, (p, r["full"])
        assert r["full"]["fail_fraction"] <= 1e-3, (p, r["full"])
        assert r["coverage"]["coverage_mismatch"] == 0, p


def _fails(res):
    assert res["rc"] == 0, res.get("error") or res["stderr"]
    assert res["passes"]["beauty"]["full"]["mean_abs"] > 1e-3, res["passes"]["beauty"]["full"]
    assert res["passes"]["beauty"]["full"]["fail_fraction"] > 0.05


def test_corner_domain_flat_faces_are_smooth_shaded(files):
    """Custom normals, a Bevel that hardens normals, a Weighted Normal modifier, all on flat faces."""
    res = _check(files, "corner-flat")
    _passes(res)
    assert res["object_names"] == ["Custom ball", "Hardened box", "Weighted can"]
    _fails(_check(files, "corner-flat", "--flat-ng"))  # positive control: flat faces flat, as before


def test_fans_sharing_a_vertex_share_cycles_one_normal(files):
    """An hourglass (two fans at its waist vertex) and three fins on one edge: Cycles' normal per vertex."""
    res = _check(files, "bow-tie")
    _passes(res)
    assert res["object_names"] == ["Fins", "Hourglass"]
    _fails(_check(files, "bow-tie", "--fan-normals"))  # positive control: Blender's per-fan normals


def test_non_planar_flat_faces_get_their_polygon_normal_in_the_corner_domain(files):
    res = _check(files, "twisted")
    _passes(res)
    _fails(_check(files, "twisted", "--flat-ng"))  # positive control: each triangle its own normal


@pytest.mark.parametrize("kind", ["twisted-face", "twisted-mixed"])
def test_non_planar_flat_faces_keep_their_triangle_normals_elsewhere(files, kind):
    """The same grid all flat (the face domain) or with smooth faces and no sharp edge (Cycles: the
    vertex normals): Cycles shades each flat triangle with its own normal, as exported. Its control is
    the corner-domain test's: that grid with every triangle's own normal fails."""
    _passes(_check(files, kind))


def test_split_is_blenders_own():
    """``split_vertices`` groups the corners as Blender's ``Mesh.split_faces`` does (the split Cycles
    makes); without the edges of flat faces it does not (positive control)."""
    p = suite.run_python(suite.HERE / "split_check.py", timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads([ln for ln in p.stdout.splitlines() if ln.startswith("{")][-1])
    assert len(res) == 9
    assert all(r["cycles"] for r in res.values()), res
    assert not all(r["sharp_only"] for r in res.values()), res
    assert res["Hourglass"]["split_verts"] == res["Hourglass"]["verts"]  # the bow-tie vertex stays one
    assert res["Hourglass, apex edge sharp"]["split_verts"] == res["Hourglass"]["verts"] + 2


def test_split_vertices_and_last_written_by_hand():
    """Two triangles meeting at vertex 0 only (a bow-tie), and a third sharing edge 0–1 of the first
    through a sharp edge: vertex 0 stays one for the bow-tie and is split off along the sharp edge."""
    # faces: (0, 1, 2), (0, 3, 4), (1, 0, 5); edges: 0:(0,1) 1:(1,2) 2:(2,0) 3:(0,3) 4:(3,4) 5:(4,0) 6:(0,5) 7:(5,1)
    corner_verts = [0, 1, 2, 0, 3, 4, 1, 0, 5]
    corner_edges = [0, 1, 2, 3, 4, 5, 0, 6, 7]
    edge_verts = [(0, 1), (1, 2), (2, 0), (0, 3), (3, 4), (4, 0), (0, 5), (5, 1)]
    face_start = [0, 3, 6]
    none = cycles_normals.split_vertices(corner_verts, corner_edges, face_start, edge_verts, [False] * 8)
    assert _groups(none) == _groups(corner_verts)  # nothing split: every vertex keeps its corners
    sharp = [True] + [False] * 7  # edge 0–1
    lab = cycles_normals.split_vertices(corner_verts, corner_edges, face_start, edge_verts, sharp)
    # vertex 0: corners 0 and 3 (joined through no edge: faces 0 and 1 touch at the vertex only, each
    # on its own), corner 7 (face 2); vertex 1: corners 1 and 6 apart
    assert _groups(lab) == [{0}, {1}, {2}, {3}, {4}, {5}, {6}, {7}, {8}]
    sharp = [False, False, True, False, False, False, False, False]  # edge 2–0: corner 0 and 7 joined by 0–1
    lab = cycles_normals.split_vertices(corner_verts, corner_edges, face_start, edge_verts, sharp)
    assert {0, 7} in _groups(lab) and {3} in _groups(lab) and {1, 6} in _groups(lab)

    normals = np.eye(3)[[0, 1, 2, 1, 2, 0, 2, 0, 1]].astype(float)
    tris = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    out = cycles_normals.last_written(np.array(corner_verts), tris, normals)
    # vertex 0 is written by corners 0, 3, 7: corner 7's normal wins; vertex 1 by 1 and 6: corner 6's
    assert np.array_equal(out[[0, 3, 7]], np.tile(normals[7], (3, 1)))
    assert np.array_equal(out[[1, 6]], np.tile(normals[6], (2, 1)))
    assert np.array_equal(out[[2, 4, 5, 8]], normals[[2, 4, 5, 8]])


def _groups(labels):
    out = {}
    for c, g in enumerate(np.asarray(labels).tolist()):
        out.setdefault(g, set()).add(c)
    return sorted(out.values(), key=min)
