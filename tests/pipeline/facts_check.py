"""Extract a scene built here and save its scene data: `python facts_check.py OUT_DIR [--export-hidden]`.

The scene (no light: the automatic key light frames it): "Sharp", a smooth cube with one sharp edge
(its normals are corner-domain); "Plain", a flat cube (face-domain); "Adaptive", a cube with a
Subdivision Surface modifier asking for adaptive subdivision; "Subsurf", the same without it;
"Hidden", a cube not visible to camera rays (left out). ``--export-hidden``: the extraction's
HONOUR_VISIBLE_CAMERA off, so "Hidden" is exported (the tests' positive control). The scene data
goes to OUT_DIR (scene.json + arrays.npz).
"""

import sys

import bpy


def main(out, export_hidden):
    from phong_approx.blender import instances, scene_data

    bpy.ops.wm.read_factory_settings(use_empty=True)
    for name, x in (("Sharp", -3.0), ("Plain", -1.5), ("Adaptive", 0.0), ("Subsurf", 1.5), ("Hidden", 3.0)):
        bpy.ops.mesh.primitive_cube_add(size=1.0, location=(x, 0.0, 0.0))
        ob = bpy.context.object
        ob.name = name
        if name == "Sharp":
            bpy.ops.object.shade_smooth()
            ob.data.edges[0].use_edge_sharp = True
        if name in ("Adaptive", "Subsurf"):
            mod = ob.modifiers.new("Subdivision", "SUBSURF")
            mod.use_adaptive_subdivision = name == "Adaptive"
        if name == "Hidden":
            ob.visible_camera = False
    path = f"{out}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=path)
    instances.HONOUR_VISIBLE_CAMERA = not export_hidden
    data = scene_data.extract(path)
    scene_data.save(data, out)


if __name__ == "__main__":
    main(sys.argv[1], "--export-hidden" in sys.argv[2:])
