"""Write a large "user" .blend: `python make_big_blend.py OUT.blend [SEGMENTS]`.

One smooth torus of SEGMENTS × SEGMENTS/2 quads (default 448: ~200,000 triangles), a point light
and a camera: a file whose extraction and POV-Ray export take seconds where a small file's take a
fraction of one, for the tests of a batch's scheduling (a large file among small ones). The mesh is
made from arrays (``from_pydata``), so the file itself is quick to write.
"""

import sys

import bpy
import numpy as np
from blendkit import aim, principled


def torus(segments):
    u, v = segments, max(3, segments // 2)
    a, b = np.meshgrid(np.linspace(0, 2 * np.pi, u, endpoint=False), np.linspace(0, 2 * np.pi, v, endpoint=False),
                       indexing="ij")
    r = 1.0 + 0.35 * np.cos(b)
    verts = np.stack([r * np.cos(a), r * np.sin(a), 0.35 * np.sin(b)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(u), np.arange(v), indexing="ij")
    quads = np.stack([i * v + j, ((i + 1) % u) * v + j, ((i + 1) % u) * v + (j + 1) % v, i * v + (j + 1) % v],
                     axis=-1).reshape(-1, 4)
    return verts, quads


def main(out, segments=448):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -5.0, 2.5)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    data = bpy.data.lights.new("Point", "POINT")
    data.energy = 500.0
    light = bpy.data.objects.new("Point", data)
    scene.collection.objects.link(light)
    light.location = (-2.0, -3.0, 3.0)
    verts, quads = torus(segments)
    me = bpy.data.meshes.new("Big")
    me.from_pydata(verts.tolist(), [], quads.tolist())
    me.shade_smooth()
    me.materials.append(principled("Blue", (0.1, 0.2, 0.8), 0.3))
    ob = bpy.data.objects.new("Big", me)
    scene.collection.objects.link(ob)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args[0], int(args[1]) if len(args) > 1 else 448)
