"""A .blend saved with the groups renders the same without the add-on.

usage: python scenario_reopen.py --zip ZIP --blend FILE --out DIR
Installs the zip, uninstalls it again (so the add-on is really gone), opens FILE, renders
<out>/reopen.exr, moves the light "Lamp" to (-2, 1, 5) and renders <out>/reopen_moved.exr;
facts in <out>/reopen.json.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import common  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--zip", required=True)
    ap.add_argument("--blend", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    common.reset()
    common.install_addon(a.zip)
    repo = next(r for r in bpy.context.preferences.extensions.repos if r.module == "user_default")
    repo_dir = repo.directory
    installed = os.path.isdir(os.path.join(repo_dir, "phong_approx"))
    bpy.ops.extensions.package_uninstall(repo_directory=repo_dir, pkg_id="phong_approx")
    facts = {
        "installed_before": installed,
        "installed_after": os.path.isdir(os.path.join(repo_dir, "phong_approx")),
        "addons": sorted(k for k in bpy.context.preferences.addons.keys() if "phong_approx" in k),
        "types": sorted(n for n in dir(bpy.types) if "phong_approx" in n.lower()),
    }
    bpy.ops.wm.open_mainfile(filepath=a.blend)
    scene = bpy.context.scene
    facts["groups"] = sorted(g.name for g in bpy.data.node_groups)
    common.render_to(scene, os.path.join(a.out, "reopen.exr"))
    scene.objects["Lamp"].location = (-2.0, 1.0, 5.0)
    common.render_to(scene, os.path.join(a.out, "reopen_moved.exr"))
    common.write_json(os.path.join(a.out, "reopen.json"), facts)


if __name__ == "__main__":
    main()
