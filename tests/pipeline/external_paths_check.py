"""`python external_paths_check.py BLEND`: the file's references outside its folder, blocked then
allowed (core.external.ALLOW_ENV); prints one JSON line: the warnings, the references' paths after
opening, and the text object's triangle count each way (its font read or not)."""

import json
import os
import sys

import bpy
from phong_approx.blender import scene_data
from phong_approx.core import external

blend = sys.argv[1]
report = {}
for mode in ("blocked", "allowed"):
    os.environ[external.ALLOW_ENV] = "1" if mode == "allowed" else "0"
    data = scene_data.extract(blend, source="external.blend")
    tris = {o["name"]: len(o.get("faces", o.get("triangles", []))) for o in data.get("objects", [])}
    report[mode] = {"warnings": [w for w in data["warnings"] if w.startswith("external file")],
                    "paths": {i.name: i.filepath for i in bpy.data.images},
                    "font": bpy.data.curves["Label"].font.filepath, "objects": sorted(tris)}
    report[mode]["label_size"] = len(bpy.context.evaluated_depsgraph_get().objects["Label"].to_mesh().vertices)
print(json.dumps(report))
