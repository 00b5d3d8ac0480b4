"""Compare with POV-Ray, inside Blender: the comparison pipeline's beauty record for the open scene.

:class:`CompareRun` does it in steps, each short, so a modal operator can keep the UI responsive:

1. ``start()``: find POV-Ray (preference ``povray_path``, else PATH; missing → :class:`RuntimeError`
   naming POV-Ray and the preference), save a *copy* of the open file into a temp folder
   (``save_as_mainfile(copy=True)``: the open file, its path and its dirty flag stay as they were)
   and start the child (:mod:`compare_job`) that gathers the scene, writes the POV-Ray job and
   renders the method in Cycles under the pipeline's contract, on that copy, in another process;
   Where bubblewrap cannot confine POV-Ray (missing, not allowed to make namespaces, not Linux),
   ``start()`` refuses (:data:`UNCONFINED_REFUSAL`) unless the preference ``allow_unconfined_povray``;
2. ``step()`` polls: when the child is done, POV-Ray runs (:class:`phong_approx.core.povray_run.PovrayJob`,
   bubblewrap-confined, the preferences' time limit); when POV-Ray is done, the figures
   (:func:`phong_approx.core.compare_metrics.compare`, the pipeline's definitions) and the three
   images "Phong Approx: POV-Ray", "Phong Approx: Blender", "Phong Approx: Error" (reused on the next
   run), and the JSON in ``scene["phong_approx_compare"]``;
3. ``cancel()`` kills the running process; nothing is written into the file, the temp folder goes.

The figures are the pipeline's: the same file (a copy), the same gather, SDL, POV-Ray run, render
contract and definitions. ``flip_mean`` needs ``flip_evaluator``: None with a note without it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

from ..core import child_proc, compare_metrics, external, palette, povray_run
from . import prefs

IMAGE_POVRAY = "Phong Approx: POV-Ray"
IMAGE_BLENDER = "Phong Approx: Blender"
IMAGE_ERROR = "Phong Approx: Error"
IMAGES = (IMAGE_POVRAY, IMAGE_BLENDER, IMAGE_ERROR)
PROP = "phong_approx_compare"
JOB_SCRIPT = Path(__file__).resolve().with_name("compare_job.py")
CHILD_TIMEOUT_S = 3600.0


def frame_size(scene) -> tuple[int, int]:
    """The scene's output size: resolution × percentage (:func:`phong_approx.core.scene_desc.frame_size`);
    RuntimeError naming the scene when it is beyond the frame limits (16384 a side, 64 Mpx in all)."""
    from ..core import scene_desc

    r = scene.render
    try:
        return scene_desc.frame_size({"render": {"resolution_x": r.resolution_x, "resolution_y": r.resolution_y,
                                                 "resolution_percentage": r.resolution_percentage}})
    except scene_desc.FrameTooLarge as e:
        raise RuntimeError(f"scene {scene.name!r}: {e}") from None


UNCONFINED_PREF = "allow it in Preferences → Add-ons → Phong Approx → Allow Unconfined POV-Ray"
UNCONFINED_REFUSAL = (f"Compare with POV-Ray refused: {povray_run.UNCONFINED_WARNING}. Install bubblewrap "
                      f"(Linux), or {UNCONFINED_PREF}")


def unconfined_allowed(p) -> bool:
    """Whether Compare with POV-Ray may run now: POV-Ray would be confined (bubblewrap), or the
    preferences allow it unconfined."""
    return povray_run.sandbox_available() or bool(getattr(p, "allow_unconfined_povray", False))


def child_command(job_json: Path, script: Path = JOB_SCRIPT) -> list[str]:
    """Blender itself in background mode, or this Python when Blender is the bpy module."""
    binary = bpy.app.binary_path
    if binary and "python" not in Path(binary).name.lower():
        return [binary, "-b", "--factory-startup", "--python", str(script), "--", str(job_json)]
    return [sys.executable, child_proc.SAFE_PATH_FLAG, str(script), str(job_json)]


def start_child(tmp: Path, job: dict, script: Path = JOB_SCRIPT) -> subprocess.Popen:
    """Save a copy of the open file and start the child (``script``, :mod:`compare_job` by default) on it."""
    blend = tmp / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True, check_existing=False, compress=False)
    job = dict(job, blend=str(blend), out_dir=str(tmp), source=bpy.data.filepath or "<unsaved file>")
    (tmp / "job.json").write_text(json.dumps(job))
    # a fresh user folder: the child sees factory settings, not the user's add-ons or handlers
    # PYTHONSAFEPATH: nothing from a working or script folder shadows a module (child_proc)
    # the user's own open file: its textures, fonts and libraries wherever they are (core.external)
    env = child_proc.python_env(dict(os.environ, BLENDER_USER_RESOURCES=str(tmp / "user"), PYTHONNOUSERSITE="1",
                                     **{external.ALLOW_ENV: "1"}))
    log = open(tmp / "child.log", "wb")
    try:
        return subprocess.Popen(child_command(tmp / "job.json", script), stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, cwd=str(tmp))
    finally:
        log.close()


def read_pixels(path, non_color: bool) -> np.ndarray:
    """float32 (H, W, 3) of an image file through Blender's reader, top row first; leaves no image.

    ``non_color``: the file's values as stored (no colour-space conversion into the working space,
    which a file's colour management could change), as the pipeline's OpenImageIO reads them."""
    img = bpy.data.images.load(str(path), check_existing=False)
    try:
        if non_color:
            img.colorspace_settings.name = "Non-Color"
        w, h = img.size
        px = np.empty(w * h * img.channels, dtype=np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(h, w, img.channels)[::-1, :, :3].copy()
    finally:
        bpy.data.images.remove(img)


def set_image(name: str, rgb: np.ndarray) -> bpy.types.Image:
    """The float image ``name`` holding ``rgb`` (H, W, 3, top row first), reused when it exists."""
    h, w = rgb.shape[:2]
    img = bpy.data.images.get(name)
    if img is not None and (tuple(img.size) != (w, h) or not img.is_float or img.source != "GENERATED"):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, w, h, alpha=False, float_buffer=True)
    try:  # the values are linear, as the renders are
        img.colorspace_settings.name = "Linear Rec.709"
    except TypeError:
        pass
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = rgb
    img.pixels.foreach_set(rgba[::-1].ravel())
    img.update()
    return img


class CompareRun:
    """One Compare with POV-Ray (module doc). ``state``: "blender", "povray", "done", "cancelled", "failed"."""

    def __init__(self, context, method: str = ""):
        self.p = prefs.get(context)
        self.scene = context.scene
        self.method = method or self.p.default_method
        self.state = "new"
        self.message = ""
        self.result: dict | None = None
        self.warnings: list[str] = []
        self.tmp: Path | None = None
        self.child = None
        self.pov = None

    def start(self) -> None:
        from ..core import models

        if self.method not in models.METHODS:
            raise RuntimeError(f"method {self.method!r}: unknown (known: {', '.join(models.METHODS)})")
        try:
            self.exe = povray_run.find_povray(getattr(self.p, "povray_path", "") or "")
        except povray_run.PovrayMissing as e:
            raise RuntimeError(f"POV-Ray is needed to compare and was not found ({e}). Install POV-Ray 3.7 "
                               "or set its path in Preferences → Add-ons → Phong Approx → POV-Ray Path") from None
        if self.scene.camera is None:
            raise RuntimeError(f"scene {self.scene.name!r} has no camera: set one to compare its view")
        if not unconfined_allowed(self.p):
            raise RuntimeError(UNCONFINED_REFUSAL)
        w, h = frame_size(self.scene)
        self.tmp = Path(tempfile.mkdtemp(prefix="phong-approx-compare-"))
        self.t0 = time.perf_counter()
        self.child = start_child(self.tmp, {"scene": self.scene.name, "method": self.method,
                                             "width": w, "height": h, "export_only": False})
        self.state = "blender"

    def progress(self) -> str:
        return {"blender": f"Phong Approx: gathering and rendering {self.method} in Cycles…",
                "povray": "Phong Approx: POV-Ray rendering the exact Phong…"}.get(self.state, "")

    def step(self) -> bool:
        """Advance if the running process is done; True when the run is over (done or failed)."""
        if self.state == "blender":
            rc = self.child.poll()
            if rc is None:
                if time.perf_counter() - self.t0 > CHILD_TIMEOUT_S:
                    return self._fail("Blender's render took longer than an hour")
                return False
            answer = self.tmp / "child.json"
            if not answer.is_file():
                log = (self.tmp / "child.log").read_text(errors="replace").strip().splitlines()[-8:]
                return self._fail(f"the Blender child process died (status {rc}):\n" + "\n".join(log))
            self.child_res = json.loads(answer.read_text())
            if not self.child_res.get("ok"):
                return self._fail(self.child_res.get("message", "the Blender child process failed"))
            self.warnings = list(self.child_res.get("warnings", []))
            self.pov = povray_run.PovrayJob(self.tmp / "povray", timeout_s=float(getattr(self.p, "povray_timeout", 120.0)),
                                            pass_name="beauty", exe=self.exe,
                                            unconfined_ok=bool(getattr(self.p, "allow_unconfined_povray", False)),
                                            raise_with={"time": "Preferences → Phong Approx → POV-Ray Time Limit",
                                                        "sandbox": UNCONFINED_PREF})
            self.state = "povray"
            return False
        if self.state == "povray":
            r = self.pov.poll()
            if r is None:
                return False
            if not r["ok"]:
                return self._fail(r["message"].replace(str(self.tmp), "<temp>"))
            self._finish(r)
            return True
        return self.state in ("done", "failed", "cancelled")

    def run(self) -> dict:
        """All steps, waiting (background mode, scripts)."""
        self.start()
        while not self.step():
            if self.state == "povray":
                self.pov.result()
            elif self.state == "blender":
                try:
                    self.child.wait(timeout=0.5)
                except subprocess.TimeoutExpired:
                    pass
        if self.state != "done":
            raise RuntimeError(self.message)
        return self.result

    def cancel(self) -> None:
        if self.child is not None and self.child.poll() is None:
            self.child.kill()
            self.child.wait()
        if self.pov is not None:
            self.pov.kill()
        self.state = "cancelled"
        self.message = "Compare with POV-Ray cancelled (nothing changed)"
        self._cleanup()

    def _fail(self, message: str) -> bool:
        self.state, self.message = "failed", f"Compare with POV-Ray failed: {message}"
        self._cleanup()
        return True

    def _cleanup(self) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None

    def _finish(self, pov: dict) -> None:
        meta = json.loads((self.tmp / "povray" / "beauty.json").read_text())
        ref = read_pixels(pov["image"], non_color=True) * np.float32(meta["scale"])
        test = read_pixels(self.tmp / "blender.exr", non_color=True)  # the raw floats, as OpenImageIO reads them
        figs = compare_metrics.compare(ref, test)
        flip, note = compare_metrics.flip_mean(ref, test)
        w, h = int(self.child_res["width"]), int(self.child_res["height"])
        shown = [m.name for m in compare_metrics.METRICS if m.extension and not m.flip]
        if not pov.get("confined"):  # first: the operator reports it and the sidebar shows it
            self.warnings.insert(0, f"Phong Approx: {povray_run.UNCONFINED_WARNING}")
        self.result = {
            **{k: figs[k] for k in shown}, "flip_mean": flip, "flip_note": note,
            "method": self.method, "width": w, "height": h,
            "povray_s": float(pov["seconds"]), "blender_s": float(self.child_res.get("blender_s", 0.0)),
            "confined": bool(pov.get("confined")), "warnings": self.warnings,
        }
        gain = float(getattr(self.p, "heatmap_gain", 10.0))
        # the error image's scale, stated with the figures (sidebar) and on the image itself
        self.result.update(heatmap_gain=gain, heatmap_top=palette.value_at_top(gain) if gain > 0 else None, legend=palette.legend(gain))
        heat = palette.ramp(compare_metrics.abs_error(ref, test) * gain)
        # all images at once, at the end: a cancelled or failed run leaves none behind
        set_image(IMAGE_POVRAY, ref)
        set_image(IMAGE_BLENDER, test)
        err_img = set_image(IMAGE_ERROR, heat)
        err_img["phong_approx_gain"] = gain
        err_img["phong_approx_legend"] = self.result["legend"]
        self.scene[PROP] = json.dumps(self.result)
        self.state = "done"
        self.message = (f"Phong Approx {self.method} vs POV-Ray: mean {figs['mean_abs']:.3g}, "
                        f"max {figs['max_abs']:.3g}, p99 {figs['p99_abs']:.3g}, "
                        f"fail {100 * figs['fail_fraction']:.2f} %")
        self._cleanup()


def last_result(scene) -> dict | None:
    """The figures of the scene's last comparison, or None."""
    raw = scene.get(PROP)
    if not raw:
        return None
    try:
        return json.loads(raw)
    except (TypeError, ValueError):
        return None


def export_job(context, directory, method: str = "") -> dict:
    """Write the scene's runnable POV-Ray job (both passes, README.txt) into ``directory`` (in a child
    process on a copy of the file, like :class:`CompareRun`). Returns the child's answer."""
    method = method or prefs.get(context).default_method
    directory = Path(directory)
    w, h = frame_size(context.scene)
    tmp = Path(tempfile.mkdtemp(prefix="phong-approx-export-"))
    try:
        child = start_child(tmp, {"scene": context.scene.name, "method": method, "width": w,
                                   "height": h, "export_only": True})
        child.wait()
        answer = tmp / "child.json"
        if not answer.is_file():
            raise RuntimeError("POV-Ray export: the Blender child process died:\n" +
                               "\n".join((tmp / "child.log").read_text(errors="replace").splitlines()[-8:]))
        res = json.loads(answer.read_text())
        if not res.get("ok"):
            raise RuntimeError(f"POV-Ray export failed: {res.get('message')}")
        directory.mkdir(parents=True, exist_ok=True)
        src = tmp / "povray"
        for f in sorted(src.iterdir()):
            if f.is_file():
                shutil.copy2(f, directory / f.name)
        # the jobs' povray.conf names their folder: write it for the new one
        from ..core import export_pov, untrusted

        conf = directory / ".povray" / "3.7" / "povray.conf"
        conf.parent.mkdir(parents=True, exist_ok=True)
        conf.write_text(export_pov.POVRAY_CONF.format(folder=str(directory.resolve())))
        (directory / "README.txt").write_text(
            f"POV-Ray 3.7 job of scene {untrusted.display_name(context.scene.name)} by Phong Approx (method {method} in Blender): "
            f"run `povray beauty.ini` (or specular.ini) in this folder; it writes beauty.png, 16-bit linear, "
            f"to multiply by the scale in beauty.json.\n"
            "POV-Ray is not confined by .povray/3.7/povray.conf (POV-Ray 3.7 as Debian ships it ignores its file "
            "I/O restriction): run the job in a sandbox (bubblewrap, a container) if you do not trust the scene.\n")
        res["directory"] = str(directory)
        return res
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
