"""A .blend whose every name is hostile, through the whole pipeline: `python hostile_suite.py OUT_DIR`.

Writes two files of the same scene (a smooth sphere, a flat cube, a point and a sun light, two
Principled materials, a camera) that differ only in their names: ``plain.blend`` with plain names, and
a file named with quotes, braces, a newline and a ``#`` directive whose objects, lights, materials,
camera and scene carry quotes, newlines, braces, ``#`` directives, ``//`` and ``/*``, control
characters, the longest name Blender allows (255 bytes) and non-Latin text. Both are extracted,
exported (both passes), rendered by POV-Ray and by Blender with ``exact`` (one batch, this process'
bpy); OUT_DIR/results.json holds the names as Blender kept them, the paths, the render outcomes and
the baseline numbers. This script asserts nothing (tests/test_untrusted_names.py does).
"""

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
WIDTH = 64
# unencoded, this object name closes its comment and adds a big white sphere to the POV-Ray scene
INJECT = "Ball\nsphere { <0, 0, 0>, 50 pigment { rgb 1 } finish { ambient 10 } }\n// "
NAMES = {
    "sphere": INJECT,
    "cube": 'Box "quoted" {braces} } #declare X = 1; // line /* block */ */ #end',
    "point": 'Lamp\r#include "/etc/passwd"\n#version 3.5;\n}',
    "sun": "Sun\x01\x02\x07\x1b[31m\x7f\x85\u2028\ttab\x0b\x0cend",
    "red": "Mat " + "\u0436" * 125,  # 254 bytes of Cyrillic: about Blender's limit of 255
    "blue": "\u7403\u4f53 \u0395\u03bb\u03bb\u03b7\u03bd\u03b9\u03ba\u03ac \u05e2\u05d1\u05e8\u05d9\u05ea \U0001f642 `$(touch x)`",
    "camera": "/* unterminated block comment",
    "scene": '#declare Scene = "x"\n}}} #undef',
}
FILE_NAME = 'evil "file" {x} #include\nname.blend'


def build(out: Path, names: dict) -> None:
    import math

    import bmesh
    import bpy
    from blendkit import aim, mesh_object, principled

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.name = names["scene"]
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 160, 120, 100

    def mesh(name, make, loc, smooth, mat):
        return mesh_object(name, make, loc, smooth, mat, mesh_name="mesh")

    cam = bpy.data.objects.new(names["camera"], bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    cam.location = (0.5, -7.0, 2.5)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    for key, kind, energy, colour, loc in (("point", "POINT", 800.0, (1.0, 0.8, 0.6), (-3.0, -5.0, 4.0)),
                                           ("sun", "SUN", 0.5, (0.6, 0.7, 1.0), (2.0, -3.0, 5.0))):
        ob = bpy.data.objects.new(names[key], bpy.data.lights.new("light", kind))
        ob.data.energy, ob.data.color = energy, colour
        scene.collection.objects.link(ob)
        ob.location = loc
        aim(ob, (0.0, 0.0, 0.0))
    mesh(names["sphere"], lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=1.0),
         (-1.2, 0.0, 0.0), True, principled(names["red"], (0.8, 0.2, 0.1), 0.3))
    cube = mesh(names["cube"], lambda bm: bmesh.ops.create_cube(bm, size=1.3), (1.3, 0.3, 0.0), False,
                principled(names["blue"], (0.2, 0.3, 0.8), 0.4))
    cube.rotation_euler = (0.3, 0.2, math.radians(35))
    bpy.ops.wm.save_as_mainfile(filepath=str(out))


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(HERE))
    import bpy
    from baseline_suite import metrics_of, read_exr  # imports bpy: only in this child process
    from phong_approx.blender import scene_data
    from phong_approx.core import export_pov
    from phong_pipeline.workers import blender as render_blender
    from phong_pipeline.workers import povray

    res = {"files": {}}
    blends = {"plain": out / "plain.blend", "hostile": out / FILE_NAME}
    plain_names = {k: f"plain {k}" for k in NAMES}
    build(blends["plain"], plain_names)
    build(blends["hostile"], NAMES)
    # the names as Blender kept them (it may shorten a name to its limit)
    bpy.ops.wm.open_mainfile(filepath=str(blends["hostile"]), load_ui=False, use_scripts=False)
    res["kept_names"] = sorted([o.name for o in bpy.data.objects] + [m.name for m in bpy.data.materials]
                               + [bpy.context.scene.name])
    jobs, pov = [], {}
    for key, blend in blends.items():
        d = scene_data.extract(blend)
        scene_data.save(d, out / key / "data")
        w, h = scene_data.frame_size(d, WIDTH)
        for p in export_pov.PASSES:
            export_pov.write_pov(d, out / key / "pov", p, w, h)
            r = povray.render(out / key / "pov" / f"{p}.ini", pass_name=p)
            pov[(key, p)] = r
        jobs.append({"blend": str(blend), "method": "exact", "width": w, "height": h,
                     "out_dir": str(out / key / "blender")})
        res["files"][key] = {"blend": str(blend), "size": [w, h], "warnings": d["warnings"],
                             "objects": [o["name"] for o in scene_data.objects(d)],
                             "lights": [li["name"] for li in d["lights"]],
                             "materials": [m["name"] for m in d["materials"]]}
    bl = render_blender.render_batch(jobs)
    for (key, f), b in zip(res["files"].items(), bl, strict=True):
        f["blender"] = {"ok": b["ok"], "message": b["message"]}
        f["povray"] = {p: {"ok": pov[(key, p)]["ok"], "message": pov[(key, p)]["message"]}
                       for p in export_pov.PASSES}
        f["baseline"] = {}
        for p in export_pov.PASSES:
            if b["ok"] and pov[(key, p)]["ok"]:
                ref = povray.load_image(out / key / "pov" / f"{p}.png")
                test, _ = read_exr(out / key / "blender" / f"{p}.exr")
                f["baseline"][p] = metrics_of(ref, test[..., :3])
                f["baseline"][p]["lit_fraction"] = float(np.mean(ref.max(axis=-1) > 0.01))
    (out / "results.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main(sys.argv[1])
