"""Open a .blend with Python auto-run ENABLED in the preferences: `python autorun_check.py MODE OUT_DIR`.

Writes OUT_DIR/user.blend (make_user_blend.py: it holds a text block registered to run on load,
which writes OUT_DIR/user.blend.script-ran), sets ``use_scripts_auto_execute = True`` (as a user's
preferences may be), then opens the file: MODE ``guarded`` through ``scene_data.open_blend`` (what
the pipeline does), MODE ``plain`` with a plain ``open_mainfile`` (the positive control: the script
runs). Prints ``ran=True|False``.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main(mode, out):
    import bpy
    import make_user_blend
    from phong_approx.blender import scene_data

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    blend = out / "user.blend"
    make_user_blend.main(str(blend))
    marker = Path(str(blend) + ".script-ran")
    marker.unlink(missing_ok=True)
    bpy.context.preferences.filepaths.use_scripts_auto_execute = True
    if mode == "guarded":
        scene_data.open_blend(blend)
    elif mode == "plain":
        bpy.ops.wm.open_mainfile(filepath=str(blend))
    else:
        raise SystemExit(f"unknown mode {mode!r}")
    print(f"ran={marker.exists()}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
