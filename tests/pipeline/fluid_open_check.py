"""`python fluid_open_check.py MODE BLEND`: open BLEND (a file with a fluid simulation), step a frame
forward and back, and exit the usual way (exit handlers run, as they do when Blender quits).

MODE ``guarded`` opens it as both stages do (``scene_data.open_blend``: simulations made inert first);
MODE ``plain`` with a plain ``open_mainfile`` (the positive control: Mantaflow runs, writes into the
domain's cache folder, and Blender aborts as it frees the solver). Prints one line ``opened N`` with
the number of FLUID modifiers still on for render. Asserts nothing.
"""

import sys

import bpy
from phong_approx.blender import scene_data

mode, blend = sys.argv[1], sys.argv[2]
if mode == "guarded":
    scene_data.open_blend(blend)
else:
    bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False, use_scripts=False)
on = sum(1 for ob in bpy.data.objects for m in ob.modifiers if m.type == "FLUID" and m.show_render)
print(f"opened {on}", flush=True)
scene = bpy.context.scene
scene.frame_set(scene.frame_current + 1)
scene.frame_set(scene.frame_current - 1)
print("stepped", flush=True)
