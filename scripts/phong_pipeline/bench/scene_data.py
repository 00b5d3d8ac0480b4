"""`phong-approx bench --scene-data`: scene data's growth with the number of instances (seconds).

For 1,000, 10,000 and 100,000 instances of one small mesh (an icosahedron, 20 triangles; each
instance turned, scaled and placed at random, as a scattered forest is), each size in a fresh
process, as a worker runs it: the document built (:class:`phong_approx.core.scene_desc.SceneBuilder`),
written (``save``: scene.json + arrays.npz), read back (``load``, what every POV-Ray task does),
and exported (``export_pov.write_pov``, one pass); each step's time (the best of :data:`REPEATS`),
the files' size and the process' peak resident memory. Then the growth factors from 10k to 100k
(linear growth: 10×; the issue's bound for loading: ≤ 12×). Where bpy is installed, also a bpy
host's part on the largest size: a file of that many instances built (:func:`build_blend`), then
extracted and saved in a fresh bpy process (:func:`extraction`), with its time and peak memory.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIZES = (1_000, 10_000, 100_000)
STEPS = ("build", "write", "load", "export")


def icosahedron():
    import numpy as np

    p = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p],
                  [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], dtype=np.float64) * 0.05
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int32)
    return v, f


def scattered(n: int, seed: int = 0) -> dict:
    """A scene document: ``n`` instances of the icosahedron on a square field, a camera above it."""
    import numpy as np
    from phong_approx.core import scene_desc

    rng = np.random.default_rng(seed)
    v, f = icosahedron()
    n_v = v / np.linalg.norm(v, axis=1, keepdims=True)
    b = scene_desc.SceneBuilder()
    leaf = b.add_mesh("leaf", v, n_v, f, f, np.zeros(len(f), np.int32), np.ones(len(f), bool))
    side = n ** 0.5 * 0.25
    a = rng.uniform(0, 2 * np.pi, (n, 3))
    cx, sx, cy, sy, cz, sz = np.cos(a[:, 0]), np.sin(a[:, 0]), np.cos(a[:, 1]), np.sin(a[:, 1]), np.cos(a[:, 2]), \
        np.sin(a[:, 2])
    rot = np.stack([np.stack([cy * cz, sx * sy * cz - cx * sz, cx * sy * cz + sx * sz], -1),
                    np.stack([cy * sz, sx * sy * sz + cx * cz, cx * sy * sz - sx * cz], -1),
                    np.stack([-sy, sx * cy, cx * cy], -1)], 1)
    m = np.zeros((n, 3, 4))
    m[:, :, :3] = rot * rng.uniform(0.6, 1.4, (n, 1, 1))
    m[:, :2, 3] = rng.uniform(-side / 2, side / 2, (n, 2))
    b.add_instances(np.full(n, leaf, np.int32), m, b.source("Field", 1), b.binding([0]))
    cam = np.eye(4)
    cam[:3, 3] = (0.0, 0.0, side)
    meta = {"source": "bench", "scene": f"scatter {n}",
            "render": {"resolution_x": 320, "resolution_y": 200, "resolution_percentage": 100,
                       "pixel_aspect_x": 1.0, "pixel_aspect_y": 1.0},
            "camera": {"name": "Camera", "type": "PERSP", "matrix": cam.tolist(), "lens": 25.0, "sensor_width": 36.0,
                       "sensor_height": 24.0, "sensor_fit": "AUTO", "shift_x": 0.0, "shift_y": 0.0, "ortho_scale": 1.0,
                       "clip_start": 0.1, "clip_end": 10 * side, "pixel_aspect_x": 1.0, "pixel_aspect_y": 1.0},
            "lights": [{"name": "Key", "type": "POINT", "location": [0.0, -side, side], "color": [1.0, 1.0, 1.0]}],
            "materials": [{"name": "Leaf", "source": "principled", "pigment": [0.2, 0.6, 0.15], "ambient": 0.1,
                           "diffuse": 0.6, "phong": 1.0, "phong_size": 60.0, "method": "exact"}],
            "warnings": []}
    return b.document(meta)


REPEATS = 5  # each step's best of 5: the small sizes' times are milliseconds, noise on a shared machine


def _best(fn, repeats=REPEATS):
    """(least wall time of ``repeats`` calls, the last call's value)."""
    best, value = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - t0)
    return best, value


def one_size(n: int) -> dict:
    """The steps for ``n`` instances in this process (module doc), each the best of :data:`REPEATS`."""
    import resource

    from phong_approx.core import export_pov, scene_desc

    out: dict = {"instances": n, "repeats": REPEATS}
    with tempfile.TemporaryDirectory(prefix="pa-bench-data-") as tmp:
        data = Path(tmp) / "data"
        out["build_s"], doc = _best(lambda: scattered(n))
        out["write_s"], _ = _best(lambda: scene_desc.save(doc, data))
        out["bytes"] = sum(p.stat().st_size for p in data.iterdir())
        out["load_s"], back = _best(lambda: scene_desc.load(data))
        out["export_s"], job = _best(lambda: export_pov.write_pov(back, Path(tmp) / "job", "beauty", 320, 200))
        out["sdl_bytes"] = job["pov"].stat().st_size
    out["triangles"] = int(doc["triangles"])
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def build_blend(n: int, path: str) -> None:
    """(bpy) A file of ``n`` instances of one 20-triangle icosphere: vertex instancing on a grid
    of n points, the instancer itself not rendered."""
    import bpy
    import numpy as np

    bmesh = __import__("bmesh")  # importable once bpy is
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    leaf_mesh = bpy.data.meshes.new("Leaf")
    bm = bmesh.new()
    bmesh.ops.create_icosphere(bm, subdivisions=1, radius=0.09)
    bm.to_mesh(leaf_mesh)
    bm.free()
    side = int(round(n ** 0.5))
    grid = bpy.data.meshes.new("Field")
    k = np.arange(n)
    grid.vertices.add(n)
    grid.vertices.foreach_set("co", np.column_stack([k % side, k // side, np.zeros(n)]).ravel() * 0.25)
    field = bpy.data.objects.new("Field", grid)
    field.instance_type, field.show_instancer_for_render = "VERTS", False
    leaf = bpy.data.objects.new("Leaf", leaf_mesh)
    leaf.parent = field
    for ob in (field, leaf):
        scene.collection.objects.link(ob)
    bpy.ops.wm.save_as_mainfile(filepath=path)


def extraction(path: str) -> dict:
    """(bpy) What a bpy host does with the file: open, gather, save; its time and peak memory."""
    import resource

    from phong_approx.blender import scene_data

    with tempfile.TemporaryDirectory(prefix="pa-bench-extract-") as tmp:
        t0 = time.perf_counter()
        doc = scene_data.extract(path)
        scene_data.save(doc, Path(tmp) / "data")
        out = {"extract_s": time.perf_counter() - t0, "instances": int(doc["instances"]),
               "bytes": sum(p.stat().st_size for p in (Path(tmp) / "data").iterdir())}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def _child(*args) -> dict:
    p = subprocess.run([sys.executable, "-m", "phong_pipeline.bench.scene_data", *map(str, args)], capture_output=True,
                       text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def run(sizes=SIZES) -> dict:
    import importlib.util

    rows = [_child(n) for n in sizes]  # a fresh process per size: its peak memory is that size's
    fig: dict = {"sizes": rows}
    if importlib.util.find_spec("bpy") is not None:  # the bpy host's part, on the largest size
        with tempfile.TemporaryDirectory(prefix="pa-bench-blend-") as tmp:
            blend = str(Path(tmp) / "instances.blend")
            _child("build", max(sizes), blend)
            fig["extraction"] = _child("extract", blend)
    by = {r["instances"]: r for r in rows}
    growth = {}
    if 10_000 in by and 100_000 in by:
        growth = {s: by[100_000][f"{s}_s"] / max(by[10_000][f"{s}_s"], 1e-9) for s in STEPS}
        growth["bytes"] = by[100_000]["bytes"] / by[10_000]["bytes"]
    fig["growth_10k_to_100k"] = growth
    return fig


def report(fig: dict) -> None:
    print("scene data, instances of one 20-triangle mesh (each size in a fresh process; each step the best "
          f"of {REPEATS}):")
    print(f"  {'instances':>10} {'build s':>8} {'write s':>8} {'load s':>8} {'export s':>9} {'files MB':>9} "
          f"{'SDL MB':>7} {'peak RSS MB':>12}")
    for r in fig["sizes"]:
        print(f"  {r['instances']:>10,} {r['build_s']:8.3f} {r['write_s']:8.3f} {r['load_s']:8.3f} {r['export_s']:9.3f} "
              f"{r['bytes'] / 1e6:9.2f} {r['sdl_bytes'] / 1e6:7.1f} {r['peak_rss_mb']:12.0f}")
    g = fig["growth_10k_to_100k"]
    if g:
        print("  growth 10k → 100k: " + ", ".join(f"{k} {v:.1f}×" for k, v in g.items())
              + f" (linear: 10×; load target ≤ 12×: {'✓' if g['load'] <= 12 else '✗'})")
    e = fig.get("extraction")
    if e:
        print(f"  extraction in a bpy process (a bpy host's work: open, gather, save) of {e['instances']:,} "
              f"instances: {e['extract_s']:.2f} s, {e['bytes'] / 1e6:.2f} MB, peak RSS {e['peak_rss_mb']:.0f} MB")


if __name__ == "__main__":
    if sys.argv[1] == "build":
        build_blend(int(sys.argv[2]), sys.argv[3])
        print("{}")
    elif sys.argv[1] == "extract":
        print(json.dumps(extraction(sys.argv[2])))
    else:
        print(json.dumps(one_size(int(sys.argv[1]))))
