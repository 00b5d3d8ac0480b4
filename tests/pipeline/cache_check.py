"""`python cache_check.py DIR`: ensure_scene_blend twice, then with a changed builder; prints JSON."""

import dataclasses
import json
import os
import sys
from pathlib import Path

from phong_pipeline.workers import scenes

cache = Path(sys.argv[1])
a = scenes.ensure_scene_blend("torus", cache)
g = scenes.ensure_scene_blend("grazing-plane", cache)
m0, mg = os.stat(a).st_mtime_ns, os.stat(g).st_mtime_ns
b = scenes.ensure_scene_blend("torus", cache)
same = a == b
unchanged = os.stat(b).st_mtime_ns == m0
old_key = scenes.scene_key("torus")

import bpy  # noqa: E402
from phong_approx.blender import materials  # noqa: E402

bpy.ops.wm.open_mainfile(filepath=str(a), load_ui=False)
meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
phong = sum(all(materials.is_phong_material(s.material) for s in o.material_slots) for o in meshes)
has_camera = bpy.context.scene.camera is not None

# a new version of the builder: a new key, a new file, the old one gone, other scenes untouched
scenes.SCENES["torus"] = dataclasses.replace(scenes.SCENES["torus"], version=2)
c = scenes.ensure_scene_blend("torus", cache)
print(json.dumps({
    "same_path": same, "unchanged_mtime": unchanged, "old_key": old_key, "new_key": scenes.scene_key("torus"),
    "old_path": str(a), "new_path": str(c), "old_removed": not a.exists(), "new_exists": c.exists(),
    "other_scene_untouched": g.exists() and os.stat(g).st_mtime_ns == mg,
    "has_camera": has_camera, "mesh_objects": len(meshes), "phong_materials": phong,
}))
