"""`python freestyle_crash.py BLEND`: the positive control of the extraction's Freestyle guard.

Renders BLEND with the extraction engine of phong_approx.blender.scene_data but Freestyle left ON (what
extract_current did before issue 9). Headless, Blender then crashes drawing the strokes (SIGSEGV):
the test expects this process to die by signal 11, and scene_data.extract to succeed on the file.
"""

import sys

import bpy
from phong_approx.blender import scene_data

scene_data.open_blend(sys.argv[1])
scene = bpy.context.scene
assert scene.render.use_freestyle, "the control needs a file with Freestyle on"
scene_data.ensure_engine()
scene_data.RESULT.clear()
scene_data.RESULT["source"] = sys.argv[1]
scene_data.RESULT["area_grid"] = 2
scene.render.engine = scene_data.ENGINE_ID
bpy.ops.render.render(write_still=False)
print("survived", "data" in scene_data.RESULT)
