"""The scene document's schema (addon/core/scene_desc.py): version, keys, arrays, instances. No bpy."""

from __future__ import annotations

import json

import numpy as np
import pytest
from phong_approx.core import export_pov, scene_desc
from phong_pipeline.bench import scene_data as bench_scene_data

from tests.pipeline import synthetic


def test_round_trip_keeps_every_array_and_key(tmp_path):
    d = bench_scene_data.scattered(50)
    d["note_from_a_newer_gatherer"] = "kept"  # unknown keys pass: the schema grows by optional keys
    scene_desc.save(d, tmp_path / "a")
    back = scene_desc.load(tmp_path / "a")
    for k in scene_desc.ARRAYS:
        if k in d or scene_desc.ARRAYS[k][2]:  # optional arrays (mesh_uvs) only when a scene has them
            assert np.array_equal(back[k], d[k]) and back[k].dtype == d[k].dtype, k
    assert back["sources"] == d["sources"] and back["bindings"] == d["bindings"]
    assert back["note_from_a_newer_gatherer"] == "kept" and back["triangles"] == 50 * 20 == back["instances"] * 20


def test_one_array_per_kind_whatever_the_instance_count(tmp_path):
    """Loading reads a dozen members: the old layout had a member per object and array (numpy scans
    its member list on every read: quadratic in objects)."""
    names = []
    for n in (10, 5000):
        scene_desc.save(bench_scene_data.scattered(n), tmp_path / str(n))
        with np.load(tmp_path / str(n) / scene_desc.ARRAYS_FILE) as z:
            names.append(sorted(z.files))
    assert names[0] == names[1] and len(names[0]) == sum(req for _k, _s, req, _d in scene_desc.ARRAYS.values())


def test_another_version_is_refused_naming_both(tmp_path):
    d = synthetic.quad_scene()
    scene_desc.save(d, tmp_path / "a")
    meta = json.loads((tmp_path / "a" / "scene.json").read_text())
    meta["version"] = 1
    (tmp_path / "a" / "scene.json").write_text(json.dumps(meta))
    for read in (scene_desc.load, scene_desc.load_meta):
        with pytest.raises(scene_desc.SceneDataError) as e:
            read(tmp_path / "a")
        assert "version 1" in str(e.value) and "version 2" in str(e.value), e.value
    with pytest.raises(scene_desc.SceneDataError, match="version 1.*version 2"):
        scene_desc.validate(dict(d, version=1))


SPOT = {"name": "Spot", "type": "SPOT", "color": [1.0, 1.0, 1.0], "location": [0.0, 0.0, 3.0],
        "axis": [0.0, 0.0, -1.0], "cos_outer": 0.7, "cos_inner": 0.8, "tightness": 1}


@pytest.mark.parametrize("spoil, needle", [
    (lambda d: d.pop("camera"), "lacks 'camera'"),
    (lambda d: d.pop("instance_matrix"), "lacks the array 'instance_matrix'"),
    (lambda d: d.update(mesh_vertices=np.zeros((4, 2))), "'mesh_vertices'"),
    (lambda d: d.update(lights={}), "'lights' is a dict"),
    (lambda d: d.update(instance_mesh=np.array([3], np.int32)), "'instance_mesh' index out of range"),
    (lambda d: d.update(instance_binding=np.array([0, 0], np.int32)), "'instance_binding' has 2 rows"),
    (lambda d: d.update(bindings=[[5]]), "material binding"),
    (lambda d: d.update(compared=[]), "'compared' is a list"),
    (lambda d: d["lights"].append(dict(SPOT, cos_outer="0.5")), "light 'Spot''s 'cos_outer' is a str"),
    (lambda d: d["lights"].append({k: v for k, v in SPOT.items() if k != "color"}), "light 'Spot' lacks 'color'"),
    (lambda d: d["mesh_faces"].__setitem__((0, 0), 9), "object 'Quad': faces index out of range"),
])
def test_a_document_that_does_not_fit_is_refused(spoil, needle):
    d = synthetic.quad_scene()
    d["mesh_faces"] = d["mesh_faces"].copy()
    d["lights"] = [*d["lights"], SPOT]  # issue 18's optional light keys and "compared" pass
    d["compared"] = {"lights": {"SPOT": 1}}
    scene_desc.validate(d)
    spoil(d)
    with pytest.raises(scene_desc.SceneDataError) as e:
        scene_desc.validate(d)
    assert needle in str(e.value), e.value


def test_instances_realise_to_world_space_with_their_own_binding():
    q = synthetic.quad_objects()
    o = q["objects"][0]
    q["materials"].append(dict(q["materials"][0], name="Other", pigment=[0.1, 0.2, 0.9]))
    b = scene_desc.SceneBuilder()
    m = b.add_mesh("quad", o["vertices"], o["normals"], o["faces"], o["normal_indices"], o["material"], o["smooth"])
    mirror = np.diag([-1.0, 2.0, 1.0, 1.0])
    mirror[:3, 3] = (5.0, 0.0, 1.0)
    b.add_instances([m, m], [np.eye(4), mirror], [b.source("Quad", 1), b.source("Quad", 2)],
                    [b.binding([0]), b.binding([1])])
    d = b.document({k: v for k, v in q.items() if k != "objects"})
    assert scene_desc.triangle_count(d) == 4 and len(d["meshes"]) == 1
    a, c = scene_desc.objects(d)
    assert np.allclose(c["vertices"], a["vertices"] @ np.diag([-1.0, 2.0, 1.0]) + (5.0, 0.0, 1.0))
    assert c["negative_scale"] and not a["negative_scale"]
    assert list(a["material"]) == [0, 0] and list(c["material"]) == [1, 1]
    assert np.allclose(np.linalg.norm(c["normals"], axis=1), 1.0)
    assert scene_desc.instance_names(d) == ["Quad", "Quad"]  # two objects, one instance each


def test_pov_matrix_is_the_same_map_as_the_instance_matrix():
    """POV-Ray's `matrix <…>` (rows: images of x, y, z, then the translation, in POV-Ray's axes)
    moves a point where Blender's matrix does, axes swapped (b2p)."""
    rng = np.random.default_rng(3)
    m = rng.normal(size=(3, 4))
    v = export_pov.pov_matrices(m).reshape(4, 3)  # POV-Ray's rows
    p = rng.normal(size=3)
    pov = export_pov.b2p(p) @ v[:3] + v[3]
    assert np.allclose(pov, export_pov.b2p(m[:, :3] @ p + m[:, 3]))


def test_clip_warnings_are_exact_per_instance():
    d = synthetic.quad_scene()  # the quad at z = 0, the camera at z = 5 looking down, clip 0.1 … 100
    assert scene_desc.clip_warnings(d) == []
    d["instance_matrix"] = d["instance_matrix"].copy()
    d["instance_matrix"][0, 2, 3] = 4.95  # 0.05 in front of the camera: inside clip_start
    (w,) = scene_desc.clip_warnings(d)
    assert "object 'Quad' crosses camera 'Camera'" in w


@pytest.mark.povray
def test_a_flattened_instance_renders_as_the_limit_of_a_shrinking_scale(tmp_path):
    """A zero scale (a particle at size 0 on one axis) has no inverse, and POV-Ray replaces such a
    `matrix` column by its own: the exporter writes 1e-6 of the largest scale instead, which renders
    as an almost-flat instance does (scale 2e-6: POV-Ray inverts it as it is)."""
    from phong_pipeline.workers import povray

    def render(name, z_scale, raw=False):
        d = bench_scene_data.scattered(1)
        d["instance_matrix"] = np.diag([1.0, 1.0, z_scale, 1.0])[None, :3].astype(np.float32)
        job = export_pov.write_pov(d, tmp_path / name, "beauty", 24, 16)
        sdl = job["pov"].read_text()
        if raw:  # the instance's own singular matrix, as it came
            written = export_pov.MATRIX_FMT % tuple(export_pov.pov_matrices(export_pov.unflatten(d["instance_matrix"])[0]))
            assert written in sdl
            sdl = sdl.replace(written, export_pov.MATRIX_FMT % tuple(export_pov.pov_matrices(d["instance_matrix"][0])))
            job["pov"].write_text(sdl)
        r = povray.render(job["ini"])
        assert r["ok"], r["message"]
        return povray.load_image(r["image"]), sdl

    flat, sdl = render("flat", 0.0)
    assert "1e-06" in sdl
    almost, _ = render("almost", 2e-6)
    assert flat.max() > 0.1 and np.abs(flat - almost).max() <= 1e-3
    # positive control: POV-Ray given the singular `matrix` as it is draws something else
    raw, sdl = render("raw", 0.0, raw=True)
    assert np.abs(raw - almost).max() > 0.01


def test_uvs_and_textures_round_trip_and_are_checked(tmp_path):
    """mesh_uvs (per face, optional) and the converted texture files saved beside the arrays."""
    d = synthetic.quad_scene()
    n = len(d["mesh_faces"])
    d["mesh_uvs"] = np.arange(n * 6, dtype=np.float32).reshape(n, 3, 2) / 10
    d[scene_desc.TEXTURE_BYTES] = {"tex_000.png": b"\x89PNG..."}
    scene_desc.save(d, tmp_path / "a")
    assert (tmp_path / "a" / "tex_000.png").read_bytes() == b"\x89PNG..."
    back = scene_desc.load(tmp_path / "a")
    assert np.array_equal(back["mesh_uvs"], d["mesh_uvs"]) and back["textures"] == ["tex_000.png"]
    assert back[scene_desc.TEXTURE_BYTES] == {"tex_000.png": b"\x89PNG..."}
    assert scene_desc.data_files(back) == (*scene_desc.DATA_FILES, "tex_000.png")
    d[scene_desc.TEXTURE_BYTES] = {"../evil.png": b"x"}
    with pytest.raises(scene_desc.SceneDataError, match="evil"):
        scene_desc.save(d, tmp_path / "b")
    d[scene_desc.TEXTURE_BYTES] = {}
    d["mesh_uvs"] = d["mesh_uvs"][:-1]
    with pytest.raises(scene_desc.SceneDataError, match="mesh_uvs"):
        scene_desc.save(d, tmp_path / "c")
