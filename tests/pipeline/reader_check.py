"""`python reader_check.py plain|guarded BLEND TARGET [render]`: whether opening BLEND (and evaluating
frames 1–2, and with ``render`` rendering it in Cycles) reads or writes outside its folder.

Every file and folder under TARGET (a file or a folder) has its access time set to 1970 first (any read
moves it: with relatime an access time older than the modification time is updated). ``plain``: bpy as
it is (``open_mainfile``, a Cycles render with OSL on, into a folder of the test's); ``guarded``: the
pipeline's opening (``scene_data.open_blend``) and, with ``render``, the pipeline's render
(``render_contract``). Prints one JSON line: ``read`` (the paths whose access time moved), ``files``
(every file under TARGET's folder and BLEND's folder afterwards) and ``warnings`` (guarded).
"""

import json
import os
import sys
import tempfile
from pathlib import Path

import bpy

mode, blend, target = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
render = "render" in sys.argv[4:]
paths = [target, *sorted(target.rglob("*"))] if target.is_dir() else [target] if target.exists() else []
for p in paths:
    os.utime(p, (0, p.stat().st_mtime))
warnings = []
out = Path(tempfile.mkdtemp(prefix="reader-check-"))
if mode == "plain":
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False, use_scripts=False)
else:
    from phong_approx.blender import scene_data

    warnings = scene_data.open_blend(blend)
scene = bpy.context.scene
for frame in (1, 2):
    scene.frame_set(frame)
    bpy.context.evaluated_depsgraph_get()
if render:
    if mode == "plain":
        scene.render.engine = "CYCLES"
        scene.cycles.device, scene.cycles.shading_system, scene.cycles.samples = "CPU", True, 1
        scene.render.filepath = str(out / "plain.png")
        bpy.ops.render.render(write_still=True)
    else:
        from phong_approx.blender import render_contract

        scene, more, _ = render_contract.open_and_prepare(str(blend), "exact", True, 32 / 24)
        warnings += more
        render_contract.apply_render_settings(scene, 32, 24, output=out / "guarded.exr")
        bpy.ops.render.render(write_still=True)
read = [str(p) for p in paths if p.stat().st_atime > 1]
files = sorted({str(p) for d in (target if target.is_dir() else target.parent, blend.parent)
                for p in d.rglob("*") if p.is_file()})
print(json.dumps({"read": read, "files": files, "warnings": warnings}))
sys.stdout.flush()
os._exit(0)
