"""`phong-approx bench --peer`: the naive way of comparing, timed beside the pipeline.

The naive peer, as a user would script it without the pipeline: for every (scene, method),
one **fresh** bpy process (``python -m phong_pipeline.bench.peer``), ``jobs`` at a time, opens the
scene's .blend, selects its meshes, assigns the add-on's material with that method
(``bpy.ops.phong_approx.assign_material``) and renders Cycles under the pipeline's render contract
(:func:`phong_approx.blender.render_contract.apply_render_settings`, so that its image is
comparable) to an RGB EXR; then one ``idiff`` (OpenImageIO's command-line tool) of that image
against POV-Ray's beauty image. It runs no POV-Ray of its own, renders no specular pass, computes
no FLIP, writes no report: it gets the built-in scenes' .blend files and POV-Ray's beauty images
from the pipeline's run that it is timed against (whose cache and ``--out`` hold them), so their
cost is not counted for it.

:func:`run_peer` ``(run_out, scenes, methods, width, height, jobs, work)`` → ``{"wall_s", "renders",
"idiffs", "mean_errors"}``; any process that fails is a :class:`PeerError` naming the scene, the
method and the process' last words.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path


class PeerError(RuntimeError):
    """A peer render or idiff failed (the message names the scene, the method and why)."""


def scene_files(run_out: Path) -> dict:
    """Built-in scene name → (its .blend, POV-Ray's beauty.exr) from a finished run's cache and --out."""
    run_out = Path(run_out)
    blends = {}
    for m in (run_out / "cache" / "scenes").glob("*/*/manifest.json"):
        meta = json.loads(m.read_text())
        blends[meta["scene"]] = m.parent / "scene.blend"
    results = json.loads((run_out / "results.json").read_text())
    out = {}
    for s in results["scenes"]:
        if s["builtin"] and s["name"] in blends:
            out[s["name"]] = (blends[s["name"]], run_out / "renders" / s["slug"] / "povray" / "beauty.exr")
    return out


def _idiff() -> str:
    exe = Path(sys.executable).with_name("idiff")
    return str(exe) if exe.exists() else (shutil.which("idiff") or "idiff")


def _tail(text: str, n: int = 6) -> str:
    return "\n".join([ln for ln in text.splitlines() if ln.strip()][-n:])


def run_peer(run_out, scenes, methods, width: int, height: int, jobs: int, work) -> dict:
    """Time the naive peer (module doc) on ``scenes`` × ``methods`` at ``width`` × ``height``."""
    files = scene_files(run_out)
    missing = [s for s in scenes if s not in files]
    if missing:
        raise PeerError(f"the run in {run_out} has no .blend or POV-Ray image for {', '.join(missing)}")
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    todo = [(s, m) for s in scenes for m in methods]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    t0 = time.perf_counter()
    renders = _two_at_a_time(
        [([sys.executable, "-m", "phong_pipeline.bench.peer", str(files[s][0]), m, str(width), str(height),
           str(work / f"{s}-{m}.exr")], (s, m)) for s, m in todo], jobs, env)
    errors = []
    for (s, m), p in renders:
        if p.returncode != 0:
            raise PeerError(f"peer render of {s} with {m} failed (exit {p.returncode}):\n{_tail(p.stdout)}")
        diff = subprocess.run([_idiff(), str(work / f"{s}-{m}.exr"), str(files[s][1])], capture_output=True,
                              text=True)
        hit = re.search(r"Mean error\s*=\s*([0-9.eE+-]+)", diff.stdout)
        if diff.returncode not in (0, 1, 2) or not hit:  # 1, 2: warning/failure, i.e. the images differ
            raise PeerError(f"idiff of {s} with {m} failed (exit {diff.returncode}):\n"
                            f"{_tail(diff.stdout + diff.stderr)}")
        errors.append(float(hit.group(1)))
    return {"wall_s": time.perf_counter() - t0, "renders": len(renders), "idiffs": len(errors),
            "mean_errors": errors}


def _two_at_a_time(cmds, jobs: int, env) -> list:
    """Run ``(argv, tag)`` commands ``jobs`` at a time; ``[(tag, CompletedProcess)]`` in their order."""
    from concurrent.futures import ThreadPoolExecutor

    def one(argv):
        return subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        procs = list(pool.map(one, [argv for argv, _ in cmds]))
    return [(tag, p) for (_, tag), p in zip(cmds, procs, strict=True)]


def _render(blend: str, method: str, width: int, height: int, out: str) -> None:
    """In a fresh bpy process: open, assign the add-on's material, render (module doc)."""
    import bpy
    import phong_approx
    from phong_approx.blender import render_contract

    phong_approx.register()
    bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False, use_scripts=False)
    scene = bpy.context.scene
    meshes = [ob for ob in scene.objects if ob.type == "MESH"]
    for ob in scene.objects:
        ob.select_set(ob.type == "MESH")
    bpy.context.view_layer.objects.active = meshes[0]
    if "FINISHED" not in bpy.ops.phong_approx.assign_material(method=method):
        raise SystemExit(f"assign_material({method!r}) did not finish on {blend}")
    render_contract.apply_render_settings(scene, width, height)
    render_contract.rgb_exr_output(scene, out)
    bpy.ops.render.render(write_still=True)
    if not Path(out).is_file():
        raise SystemExit(f"Blender wrote no {out}")


if __name__ == "__main__":
    _b, _m, _w, _h, _o = sys.argv[1:6]
    _render(_b, _m, int(_w), int(_h), _o)
