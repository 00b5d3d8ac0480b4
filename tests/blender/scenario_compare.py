"""Compare with POV-Ray and the POV-Ray export, from the installed zip, on a user's file.

usage: python scenario_compare.py --zip ZIP --out DIR
Makes <out>/user.blend (tests/pipeline/make_user_blend.py: a point and a sun light, a spot light,
Principled materials of several roughnesses (so several n), an object without material) at
128×72 × 50 %, gives one object a Phong Approx material (schlick), saves it; then installs the
zip, opens the file and runs: POV-Ray missing (bad povray_path), compare_povray twice (refit-3),
two cancelled runs (while Blender renders, while POV-Ray renders), and the export.
Facts in <out>/compare.json, the images' pixels in <out>/*.npy.
"""

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "pipeline"))

import bpy  # noqa: E402
import common  # noqa: E402
import make_user_blend  # noqa: E402
import numpy as np  # noqa: E402

IMAGES = ("Phong Approx: POV-Ray", "Phong Approx: Blender", "Phong Approx: Error")


def state():
    """What the user's file holds: every object's slots, every datablock's name, the settings."""
    sc = bpy.context.scene
    return {
        "slots": {o.name: [(s.link, s.material.name if s.material else None) for s in o.material_slots]
                  for o in bpy.data.objects},
        "mesh_materials": {m.name: [x.name if x else None for x in m.materials] for m in bpy.data.meshes},
        "ids": {k: sorted(i.name for i in getattr(bpy.data, k))
                for k in ("materials", "node_groups", "worlds", "scenes", "objects", "meshes", "lights",
                          "cameras", "texts")},
        "settings": [sc.render.engine, sc.render.resolution_x, sc.render.resolution_y,
                     sc.render.resolution_percentage, sc.view_settings.view_transform,
                     sc.world.name if sc.world else None, bpy.data.filepath, bpy.data.is_dirty],
        "pa_method": {m.name: m.get("phong_approx_method") for m in bpy.data.materials if "phong_approx_method" in m},
        "lights_visible_camera": {o.name: o.visible_camera for o in bpy.data.objects if o.type == "LIGHT"},
    }


def images():
    return sorted(i.name for i in bpy.data.images if i.name.startswith("Phong Approx"))


def pixels(name):
    img = bpy.data.images[name]
    w, h = img.size
    px = np.empty(w * h * img.channels, np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(h, w, img.channels)[::-1, :, :3]


def drawn(ops):
    lay = common.Layout()
    ops.draw_compare(lay, bpy.context)
    return lay.items


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--zip", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    out = Path(a.out)
    blend = out / "user.blend"
    make_user_blend.main(str(blend))
    common.install_addon(a.zip)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    sc = bpy.context.scene
    sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = 128, 72, 50
    for o in bpy.data.objects:
        o.select_set(o.name == "Flat cube")
    bpy.context.view_layer.objects.active = bpy.data.objects["Orange point"]
    assert bpy.ops.phong_approx.assign_material(method="schlick") == {"FINISHED"}
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    sc = bpy.context.scene
    from bl_ext.user_default.phong_approx.blender import compare, pov_ops

    facts = {"before": state(), "types": sorted(n for n in dir(bpy.types) if "phong_approx" in n.lower())}
    prefs = bpy.context.preferences.addons["bl_ext.user_default.phong_approx"].preferences

    facts["panel_before"] = drawn(pov_ops)
    menus = common.Layout()
    pov_ops.menu_render(menus, bpy.context)
    pov_ops.menu_export(menus, bpy.context)
    facts["menus"] = menus.items

    # POV-Ray missing
    prefs.povray_path = str(out / "no-such-povray")
    try:
        bpy.ops.phong_approx.compare_povray(method="refit-3")
        facts["missing"] = None
    except RuntimeError as e:
        facts["missing"] = str(e)
    facts["missing_images"] = images()
    prefs.povray_path = ""

    # the comparison, twice (the images are reused)
    t0 = time.perf_counter()
    assert bpy.ops.phong_approx.compare_povray(method="refit-3") == {"FINISHED"}
    facts["seconds"] = time.perf_counter() - t0
    facts["result"] = json.loads(sc["phong_approx_compare"])
    facts["after"] = state()
    facts["images"] = {n: list(bpy.data.images[n].size) for n in images()}
    facts["panel_after"] = drawn(pov_ops)
    err_img = bpy.data.images["Phong Approx: Error"]
    lay = common.Layout()
    pov_ops.draw_error_legend(lay, err_img)  # the Image Editor's sidebar, where the image is looked at
    facts["error_image"] = {"gain": err_img.get("phong_approx_gain"), "legend": err_img.get("phong_approx_legend"),
                            "panel": lay.items}
    for n, f in zip(IMAGES, ("povray", "blender", "error"), strict=True):
        np.save(out / f"{f}.npy", pixels(n))
    ptr = {n: bpy.data.images[n].as_pointer() for n in images()}
    assert bpy.ops.phong_approx.compare_povray() == {"FINISHED"}  # the preferences' method
    facts["second"] = {"images": images(), "same_datablocks": ptr == {n: bpy.data.images[n].as_pointer()
                                                                       for n in images()},
                       "result": json.loads(sc["phong_approx_compare"])}

    # POV-Ray without bubblewrap (a PATH without bwrap): refused, and the panel says so before the run;
    # allowed in the preferences, it runs unconfined and the result says so
    from bl_ext.user_default.phong_approx.core import povray_run

    bindir = out / "no-bwrap"
    bindir.mkdir()
    for tool in ("povray", "prlimit"):
        (bindir / tool).symlink_to(shutil.which(tool))
    path = os.environ["PATH"]
    os.environ["PATH"] = str(bindir)
    povray_run.sandbox_available.cache_clear()
    before = sc["phong_approx_compare"]
    try:
        refused = {"panel": drawn(pov_ops), "tmp": sorted(Path(tempfile.gettempdir()).glob("phong-approx-compare-*"))}
        try:  # the default preference: refused before anything runs
            bpy.ops.phong_approx.compare_povray(method="refit-3")
            refused["error"] = None
        except RuntimeError as e:
            refused["error"] = str(e)
        refused["result_kept"] = sc["phong_approx_compare"] == before
        refused["tmp"] = [str(t) for t in sorted(Path(tempfile.gettempdir()).glob("phong-approx-compare-*"))
                          if t not in refused["tmp"]]
        facts["refused"] = refused
        prefs.allow_unconfined_povray = True
        panel_allowed = drawn(pov_ops)
        assert bpy.ops.phong_approx.compare_povray(method="refit-3") == {"FINISHED"}
        res = json.loads(sc["phong_approx_compare"])
        facts["unconfined"] = {"confined": res["confined"], "warnings": res["warnings"], "panel": drawn(pov_ops),
                               "panel_before": panel_allowed}
    finally:
        os.environ["PATH"] = path
        prefs.allow_unconfined_povray = False
        povray_run.sandbox_available.cache_clear()
    facts["panel_confined"] = drawn(pov_ops)

    # cancelled runs leave no images (and no processes, no temp folder)
    for n in images():
        bpy.data.images.remove(bpy.data.images[n])
    del sc["phong_approx_compare"]
    cancels = {}
    for when in ("blender", "povray"):
        run = compare.CompareRun(bpy.context, "refit-3")
        run.start()
        tmp = run.tmp
        while run.state != when:
            run.step()
            time.sleep(0.01)
        proc = run.child if when == "blender" else run.pov.proc
        running = proc.poll() is None
        run.cancel()
        cancels[when] = {"running_at_cancel": running, "returncode": proc.poll(), "state": run.state,
                         "tmp_exists": tmp.exists(), "images": images(), "prop": "phong_approx_compare" in sc,
                         "message": run.message}
    facts["cancel"] = cancels

    # the export
    target = out / "export" / "shot.pov"
    assert bpy.ops.phong_approx.export_povray(filepath=str(target), method="refit-3") == {"FINISHED"}
    folder = out / "export" / "shot_povray"
    facts["export"] = sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())
    facts["final"] = state()
    (out / "compare.json").write_text(json.dumps(facts, indent=1))
    common.log("compare scenario done")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)
